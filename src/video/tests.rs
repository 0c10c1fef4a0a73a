use super::probe::{decode, mean_abs_diff, probe};
use super::*;

/// A moving gradient with a bright square, so frames differ and colours can be compared.
fn frame(w: u32, h: u32, t: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let inside = (x + 40).abs_diff(4 * t + 20) < 10 && y.abs_diff(h / 2) < 10;
        if inside {
            ::image::Rgb([0.95, 0.9, 0.1])
        } else {
            ::image::Rgb([x as f32 / w as f32, y as f32 / h as f32, 0.4])
        }
    })
}

#[test]
fn an_odd_sized_video_is_padded_and_reads_back_in_ffmpeg() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub").join("v.mp4");
    let frames: Vec<RgbImage> = (0..17).map(|t| frame(161, 91, t)).collect();
    let info = write_video(&path, &frames, 24.0).unwrap();
    assert_eq!((info.frames, info.width, info.height), (17, 162, 92));
    assert_eq!(info.bytes, std::fs::metadata(&path).unwrap().len());
    // Nothing but the video is left in its folder.
    let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["v.mp4"]);
    let Some(p) = probe(&path) else { return };
    assert_eq!(p.codec, "h264");
    assert!(p.format.contains("mp4"), "{}", p.format);
    assert_eq!((p.width, p.height, p.frames), (162, 92, 17));
    assert!((p.fps - 24.0).abs() < 1e-6, "fps {}", p.fps);
    let Some(decoded) = decode(&path) else { return };
    assert_eq!(decoded.len(), 17);
    for (t, d) in decoded.iter().enumerate() {
        let src = to_rgb8(&frames[t]);
        let err = mean_abs_diff(d, &src);
        assert!(err < 6.0, "frame {t}: mean error {err:.2} of 255");
        // The padded column repeats the last one.
        let (a, b) = (d.get_pixel(161, 40).0, d.get_pixel(160, 40).0);
        assert!(
            a.iter().zip(b).all(|(x, y)| x.abs_diff(y) < 24),
            "{a:?} vs {b:?}"
        );
    }
    // Frames are in order: the square moved right between the first and the last.
    let bright = |img: &::image::RgbImage| {
        let xs: Vec<u32> = (0..img.width())
            .filter(|&x| img.get_pixel(x, 45).0[2] < 60 && img.get_pixel(x, 45).0[0] > 200)
            .collect();
        xs.iter().sum::<u32>() as f64 / xs.len().max(1) as f64
    };
    assert!(bright(&decoded[16]) > bright(&decoded[0]) + 40.0);
}

#[test]
fn bad_rates_sizes_and_paths_are_clear_errors_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.mp4");
    for fps in [0.0, -3.0, f64::NAN, 1000.0] {
        let err = VideoWriter::create(&path, fps).err().unwrap().to_string();
        assert!(err.contains("v.mp4") && err.contains("frame rate"), "{err}");
    }
    let mut w = VideoWriter::create(&path, 30.0).unwrap();
    w.push(&frame(32, 32, 0)).unwrap();
    let err = w.push(&frame(34, 32, 1)).unwrap_err().to_string();
    assert!(err.contains("34×32") && err.contains("32×32"), "{err}");
    drop(w);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    let err = VideoWriter::create(&path, 30.0)
        .unwrap()
        .finish()
        .unwrap_err()
        .to_string();
    assert!(err.contains("no frames"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // A path under a file cannot be created: the error names it before any frame is encoded.
    std::fs::write(dir.path().join("file"), b"x").unwrap();
    let bad = dir.path().join("file").join("v.mp4");
    let err = VideoWriter::create(&bad, 30.0).err().unwrap().to_string();
    assert!(err.contains(&bad.display().to_string()), "{err}");
}

#[test]
fn side_by_side_puts_left_then_right() {
    let a = RgbImage::from_pixel(3, 2, ::image::Rgb([1.0, 0.0, 0.0]));
    let b = RgbImage::from_pixel(4, 2, ::image::Rgb([0.0, 0.0, 1.0]));
    let s = side_by_side(&a, &b);
    assert_eq!(s.dimensions(), (7, 2));
    assert_eq!(s.get_pixel(2, 1).0, [1.0, 0.0, 0.0]);
    assert_eq!(s.get_pixel(3, 0).0, [0.0, 0.0, 1.0]);
}

#[test]
fn a_tiny_frame_is_padded_to_what_the_encoder_takes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.mp4");
    let info = write_video(&path, &[frame(5, 3, 0), frame(5, 3, 1)], 30.0).unwrap();
    assert_eq!((info.width, info.height, info.frames), (16, 16, 2));
    if let Some(p) = probe(&path) {
        assert_eq!((p.width, p.height, p.frames), (16, 16, 2));
    }
}
