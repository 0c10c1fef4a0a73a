use super::*;
use crate::image::test_images::grain;
use crate::models::segment_builtin::{BuiltinSegmenter, BuiltinSegmenterConfig};
use crate::models::segmenter::Segmenter;

const W: u32 = 160;
const H: u32 = 120;

fn object() -> Mask {
    Mask::from_fn(W, H, |x, y| (60..90).contains(&x) && (40..80).contains(&y))
}

/// The shadow falls to the right of the object, from its base up to half its height, sheared.
fn true_shadow() -> Mask {
    Mask::from_fn(W, H, |x, y| {
        (60..80).contains(&y) && x >= 90 && (x as i64) < 104 + (y as i64 - 60) / 3
    })
}

/// A sunlit beige floor with grain, a red box, its shadow (the floor at 45 %), and a dark spot
/// of the floor's own far from the box.
fn scene(with_shadow: bool) -> RgbImage {
    let (object, shadow) = (object(), true_shadow());
    RgbImage::from_fn(W, H, |x, y| {
        let g = 0.06 * grain(x, y);
        if object.get(x as i64, y as i64) {
            return ::image::Rgb([0.7 + g, 0.1, 0.1]);
        }
        let floor = [0.75 + g, 0.68 + g, 0.55 + g];
        let spot = (8..22).contains(&x) && (8..22).contains(&y);
        let dim = if (with_shadow && shadow.get(x as i64, y as i64)) || spot {
            0.45
        } else {
            1.0
        };
        ::image::Rgb(floor.map(|c| c * dim))
    })
}

#[test]
fn the_dark_region_beside_the_object_is_its_shadow() {
    let found = dark_region(&scene(true), &object(), &ShadowConfig::default()).expect("a shadow");
    let iou = found.iou(&true_shadow());
    assert!(iou > 0.85, "IoU with the true shadow {iou}");
    // Neither the object nor the floor's own dark spot far from it.
    assert_eq!(found.intersection(&object()).count(), 0);
    assert!(!found.get(15, 15));
}

#[test]
fn no_shadow_no_extension() {
    assert!(dark_region(&scene(false), &object(), &ShadowConfig::default()).is_none());
    // A dark floor all round is a floor, not a shadow.
    let dark_floor = RgbImage::from_fn(W, H, |x, y| {
        if object().get(x as i64, y as i64) {
            ::image::Rgb([0.7, 0.1, 0.1])
        } else if x < 80 {
            ::image::Rgb([0.2 + 0.05 * grain(x, y), 0.18, 0.15])
        } else {
            ::image::Rgb([0.75, 0.68, 0.55])
        }
    });
    assert!(dark_region(&dark_floor, &object(), &ShadowConfig::default()).is_none());
}

/// Through a segmenter (the built-in graph cut): the extension covers the shadow and stays
/// beside it.
#[test]
fn the_segmenter_prompted_on_the_dark_region_returns_the_shadow() {
    let image = scene(true);
    let segmenter = BuiltinSegmenter::new(BuiltinSegmenterConfig::default());
    let prepared = segmenter.prepare(&image).unwrap();
    let shadow = shadow_of(
        &image,
        &object(),
        prepared.as_ref(),
        &ShadowConfig::default(),
    )
    .unwrap()
    .expect("a shadow");
    let truth = true_shadow();
    let covered = shadow.intersection(&truth).count() as f64 / truth.count() as f64;
    let stray = shadow.difference(&truth.dilated(3)).count();
    assert!(covered > 0.85, "covers {covered} of the shadow");
    assert!(
        stray < truth.count() / 20,
        "{stray} pixels away from the shadow"
    );
    assert_eq!(shadow.intersection(&object()).count(), 0);
}

/// Wired into HoMM's first step: with `homm.shadow` on, the prompted object's source mask
/// (the box prompt, built-in segmenter) takes in its shadow and records its size; off, it
/// does not.
#[test]
fn the_source_mask_takes_in_the_shadow_when_enabled() {
    let image = scene(true);
    let segmenter = BuiltinSegmenter::new(BuiltinSegmenterConfig::default());
    let prepared = segmenter.prepare(&image).unwrap();
    let prompts = crate::homm::Prompts {
        view: "v.png".into(),
        objects: vec![crate::homm::ObjectPrompt {
            bbox: Some([58.0, 38.0, 92.0, 82.0]),
            polygon: Vec::new(),
            points: vec![[75.0, 60.0]],
        }],
        keep_points: Vec::new(),
    };
    let truth = true_shadow();
    let on = ShadowConfig {
        enabled: true,
        ..ShadowConfig::default()
    };
    let with = crate::homm::segment_source(prepared.as_ref(), &image, &prompts, &on).unwrap();
    let covered = with[0].mask.intersection(&truth).count() as f64 / truth.count() as f64;
    assert!(covered > 0.85, "the mask covers {covered} of the shadow");
    assert!(
        with[0].shadow_px > truth.count() / 2,
        "{}",
        with[0].shadow_px
    );
    let off = ShadowConfig::default();
    assert!(!off.enabled);
    let without = crate::homm::segment_source(prepared.as_ref(), &image, &prompts, &off).unwrap();
    assert_eq!(without[0].shadow_px, 0);
    let covered = without[0].mask.intersection(&truth).count() as f64 / truth.count() as f64;
    assert!(covered < 0.2, "without the extension it covers {covered}");
}
