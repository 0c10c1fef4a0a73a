//! Reading and writing images and masks, with errors that name the file.
//!
//! Writes go through `fsutil::write_atomic_with`, so a crash never leaves a truncated PNG under
//! its final name.

use std::path::{Path, PathBuf};

use super::{Mask, RgbImage};
use crate::fsutil::{self, WriteError};

#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    #[error("cannot read image {path}: {source}")]
    Read {
        path: PathBuf,
        source: ::image::ImageError,
    },
    #[error("{path}: image is {actual_w}×{actual_h}, expected {expected_w}×{expected_h}")]
    SizeMismatch {
        path: PathBuf,
        expected_w: u32,
        expected_h: u32,
        actual_w: u32,
        actual_h: u32,
    },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Loads any supported image as RGB `f32` in [0, 1].
pub fn load_rgb(path: &Path) -> Result<RgbImage, ImageIoError> {
    let img = ::image::open(path).map_err(|source| ImageIoError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(img.to_rgb32f())
}

/// Loads a mask image (any channel layout, converted to luma; values above 127 are set) and
/// checks its size when `expected` is given.
pub fn load_mask(path: &Path, expected: Option<(u32, u32)>) -> Result<Mask, ImageIoError> {
    let img = ::image::open(path).map_err(|source| ImageIoError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let gray = img.to_luma8();
    if let Some((w, h)) = expected
        && gray.dimensions() != (w, h)
    {
        return Err(ImageIoError::SizeMismatch {
            path: path.to_path_buf(),
            expected_w: w,
            expected_h: h,
            actual_w: gray.width(),
            actual_h: gray.height(),
        });
    }
    Ok(Mask::from_gray(&gray))
}

/// Converts to 8-bit with rounding and clamping.
pub fn to_rgb8(img: &RgbImage) -> ::image::RgbImage {
    let raw = img
        .as_raw()
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    ::image::RgbImage::from_raw(img.width(), img.height(), raw)
        .expect("buffer length matches its size")
}

/// Saves an RGB image as 8-bit PNG (or whatever the extension says), atomically.
pub fn save_rgb(img: &RgbImage, path: &Path) -> Result<(), ImageIoError> {
    save_dynamic(&::image::DynamicImage::ImageRgb8(to_rgb8(img)), path)
}

/// Saves a mask as a 0/255 PNG, atomically.
pub fn save_mask(mask: &Mask, path: &Path) -> Result<(), ImageIoError> {
    save_dynamic(&::image::DynamicImage::ImageLuma8(mask.to_gray()), path)
}

fn save_dynamic(img: &::image::DynamicImage, path: &Path) -> Result<(), ImageIoError> {
    let format = ::image::ImageFormat::from_path(path).unwrap_or(::image::ImageFormat::Png);
    fsutil::write_atomic_with(path, |tmp| {
        img.save_with_format(tmp, format)
            .map_err(|source| WriteError::Encode {
                path: path.to_path_buf(),
                source,
            })
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_and_mask_round_trip_through_png() {
        let dir = tempfile::tempdir().unwrap();
        let img = RgbImage::from_fn(5, 4, |x, y| {
            ::image::Rgb([x as f32 / 4.0, y as f32 / 3.0, 0.5])
        });
        let p = dir.path().join("a.png");
        save_rgb(&img, &p).unwrap();
        let back = load_rgb(&p).unwrap();
        for (a, b) in img.as_raw().iter().zip(back.as_raw()) {
            assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6);
        }
        let m = Mask::from_fn(5, 4, |x, y| x > y);
        let mp = dir.path().join("m.png");
        save_mask(&m, &mp).unwrap();
        assert_eq!(load_mask(&mp, Some((5, 4))).unwrap(), m);
        let err = load_mask(&mp, Some((6, 4))).unwrap_err().to_string();
        assert!(
            err.contains("m.png") && err.contains("expected 6×4"),
            "{err}"
        );
    }

    #[test]
    fn unreadable_image_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("broken.png");
        std::fs::write(&p, b"not a png").unwrap();
        let err = load_rgb(&p).unwrap_err().to_string();
        assert!(err.contains("broken.png"), "{err}");
    }
}
