use super::*;

/// A textured-free test card: a disk of one colour on a two-tone background, with noise.
fn disk_scene(w: u32, h: u32, cx: f32, cy: f32, r: f32) -> (RgbImage, Mask) {
    let mut state = 12345u32;
    let mut noise = move || {
        state = state.wrapping_mul(1664525).wrapping_add(1013904223);
        (state >> 8) as f32 / (1u32 << 24) as f32 * 0.08 - 0.04
    };
    let truth = Mask::from_fn(w, h, |x, y| {
        (x as f32 + 0.5 - cx).hypot(y as f32 + 0.5 - cy) <= r
    });
    let img = RgbImage::from_fn(w, h, |x, y| {
        let base = if truth.get(x as i64, y as i64) {
            [0.8, 0.3, 0.2]
        } else if x < w / 2 {
            [0.2, 0.5, 0.7]
        } else {
            [0.4, 0.6, 0.3]
        };
        image::Rgb(base.map(|v: f32| (v + noise()).clamp(0.0, 1.0)))
    });
    (img, truth)
}

#[test]
fn box_prompt_recovers_disk() {
    let (img, truth) = disk_scene(160, 120, 70.0, 60.0, 25.0);
    let seg = BuiltinSegmenter::default();
    let prompt = SegmentPrompt {
        bbox: Some([40.0, 30.0, 100.0, 90.0]),
        ..Default::default()
    };
    let m = seg.segment(&img, &prompt).unwrap();
    assert!(m.iou(&truth) > 0.9, "iou {}", m.iou(&truth));
}

#[test]
fn shifted_coarse_mask_snaps_back_to_the_object() {
    let (img, truth) = disk_scene(200, 150, 100.0, 75.0, 30.0);
    // The coarse mask is off by 8 px and a bit too large, as a warp under parallax would be.
    let coarse = Mask::from_fn(200, 150, |x, y| {
        (x as f32 - 108.0).hypot(y as f32 - 70.0) <= 33.0
    });
    let before = coarse.iou(&truth);
    let seg = BuiltinSegmenter::default();
    let prompt = SegmentPrompt {
        positive: vec![[100.0, 75.0]],
        coarse: Some(coarse),
        ..Default::default()
    };
    let m = seg.segment(&img, &prompt).unwrap();
    assert!(
        m.iou(&truth) > 0.92 && m.iou(&truth) > before + 0.1,
        "{} vs {before}",
        m.iou(&truth)
    );
}

#[test]
fn downscaled_working_resolution_still_segments() {
    let (img, truth) = disk_scene(400, 300, 200.0, 150.0, 60.0);
    let seg = BuiltinSegmenter::new(BuiltinSegmenterConfig {
        work_pixels: 20_000,
        ..Default::default()
    });
    let prompt = SegmentPrompt {
        positive: vec![[200.0, 150.0]],
        bbox: Some([130.0, 80.0, 270.0, 220.0]),
        ..Default::default()
    };
    let m = seg.segment(&img, &prompt).unwrap();
    assert_eq!(m.dimensions(), (400, 300));
    assert!(m.iou(&truth) > 0.9, "iou {}", m.iou(&truth));
}

#[test]
fn empty_prompt_gives_empty_mask_and_bad_sizes_are_errors() {
    let (img, _) = disk_scene(64, 48, 30.0, 20.0, 10.0);
    let seg = BuiltinSegmenter::default();
    assert!(
        seg.segment(&img, &SegmentPrompt::default())
            .unwrap()
            .is_empty()
    );
    let bad = SegmentPrompt {
        coarse: Some(Mask::new(10, 10)),
        ..Default::default()
    };
    assert!(matches!(
        seg.segment(&img, &bad),
        Err(SegmentError::CoarseSize { .. })
    ));
    crate::models::segmenter::check_prompt(&img, &SegmentPrompt::default()).unwrap();
}

#[test]
fn negative_point_removes_a_touching_region() {
    // Two touching disks of different colours; the box covers both, negative points on the
    // right one must keep it out although it is inside the box.
    let (w, h) = (160u32, 100u32);
    let left = Mask::from_fn(w, h, |x, y| {
        (x as f32 - 60.0).hypot(y as f32 - 50.0) <= 20.0
    });
    let right = Mask::from_fn(w, h, |x, y| {
        (x as f32 - 98.0).hypot(y as f32 - 50.0) <= 20.0
    });
    let img = RgbImage::from_fn(w, h, |x, y| {
        if left.get(x as i64, y as i64) {
            image::Rgb([0.9, 0.2, 0.2])
        } else if right.get(x as i64, y as i64) {
            image::Rgb([0.3, 0.8, 0.3])
        } else {
            image::Rgb([0.2, 0.3, 0.6])
        }
    });
    let seg = BuiltinSegmenter::default();
    let with_neg = SegmentPrompt {
        positive: vec![[60.0, 50.0]],
        negative: vec![[100.0, 50.0], [108.0, 50.0], [98.0, 40.0], [98.0, 60.0]],
        bbox: Some([30.0, 20.0, 130.0, 80.0]),
        ..Default::default()
    };
    let m = seg.segment(&img, &with_neg).unwrap();
    assert!(m.get(60, 50) && !m.get(100, 50));
    assert!(m.intersection(&right).count() < right.count() / 2);
}
