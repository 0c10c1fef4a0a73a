//! Reading and writing images and masks, with errors that name the file.
//!
//! Reading takes images as cameras and tools write them: the EXIF orientation (phone photographs)
//! is applied, so pixels are upright as every viewer shows them; 8- and 16-bit, grey, grey+alpha,
//! RGB and RGBA PNG and JPEG (CMYK JPEG included: the decoder converts it to RGB) all come out as
//! RGB `f32`, an alpha channel composited on black ([`load_rgba`] keeps it for callers that use it
//! as a mask). Writes are encoded in memory and go through `fsutil::write_atomic`, so a crash or a
//! full disk never leaves a truncated PNG under its final name.

use std::path::{Path, PathBuf};

use ::image::metadata::Orientation;
use ::image::{DynamicImage, ImageDecoder, ImageReader};

use super::{Mask, RgbImage};
use crate::fsutil::{self, WriteError};

#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    #[error("cannot read image {path}: {source}")]
    Read {
        path: PathBuf,
        source: ::image::ImageError,
    },
    #[error("cannot list {path}: {source}")]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{path}: mask is {mask_w}×{mask_h}, its view is {view_w}×{view_h}; more than {} % apart \
         in an axis, so it is not resized (masks within that are)",
        MASK_SIZE_TOLERANCE * 100.0
    )]
    MaskSize {
        path: PathBuf,
        mask_w: u32,
        mask_h: u32,
        view_w: u32,
        view_h: u32,
    },
    #[error(
        "{dir}: no mask is named like a view, and the {masks} masks named {pattern} cannot be \
         paired with the {views} views by order (the counts differ); name each mask like its view"
    )]
    MaskCount {
        dir: PathBuf,
        pattern: String,
        masks: usize,
        views: usize,
    },
    #[error(
        "{path} is not a 16-bit depth PNG (it holds {found}); homer writes depth as 16-bit grey"
    )]
    NotDepth16 { path: PathBuf, found: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Largest relative difference per axis between a mask and its view that is resized rather than
/// refused: 2 % covers the few rows some datasets add (SPIn-NeRF: 576 for 567, 1.6 %) while any
/// real mismatch (another downscale factor, a crop, a rotated photo) stays an error.
pub const MASK_SIZE_TOLERANCE: f64 = 0.02;

/// How a mask's size relates to its view's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SizeFit {
    Same,
    /// Within [`MASK_SIZE_TOLERANCE`] per axis: resized (nearest) when loaded.
    Resize,
    TooFar,
}

/// Compares a mask's size `actual` with its view's `expected`.
pub fn size_fit(actual: (u32, u32), expected: (u32, u32)) -> SizeFit {
    if actual == expected {
        return SizeFit::Same;
    }
    let close = |a: u32, e: u32| f64::from(a.abs_diff(e)) <= MASK_SIZE_TOLERANCE * f64::from(e);
    if close(actual.0, expected.0) && close(actual.1, expected.1) {
        SizeFit::Resize
    } else {
        SizeFit::TooFar
    }
}

const IMAGE_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// Whether `path` has an extension homer reads images from (PNG, JPEG; any case).
pub fn is_image_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// An image file's size as loaded (after its EXIF orientation) and that orientation, read from
/// the header and metadata only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageInfo {
    pub size: (u32, u32),
    pub orientation: Orientation,
}

/// In words, for logs and `homer info`; `None` for an upright image.
pub fn orientation_name(orientation: Orientation) -> Option<&'static str> {
    Some(match orientation {
        Orientation::NoTransforms => return None,
        Orientation::Rotate90 => "rotated 90° clockwise",
        Orientation::Rotate180 => "rotated 180°",
        Orientation::Rotate270 => "rotated 90° counter-clockwise",
        Orientation::FlipHorizontal => "mirrored left-right",
        Orientation::FlipVertical => "mirrored top-bottom",
        Orientation::Rotate90FlipH => "rotated 90° clockwise and mirrored",
        Orientation::Rotate270FlipH => "rotated 90° counter-clockwise and mirrored",
    })
}

fn read_err(path: &Path) -> impl Fn(::image::ImageError) -> ImageIoError + '_ {
    move |source| ImageIoError::Read {
        path: path.to_path_buf(),
        source,
    }
}

/// The decoder of `path`, its format guessed from the content (a JPEG named `.png` still reads).
fn decoder(path: &Path) -> Result<impl ImageDecoder, ImageIoError> {
    let err = read_err(path);
    let reader = ImageReader::open(path)
        .and_then(ImageReader::with_guessed_format)
        .map_err(|e| err(e.into()))?;
    reader.into_decoder().map_err(err)
}

/// The orientation a decoder reports; an unreadable EXIF block counts as upright rather than
/// refusing an image whose pixels are fine.
fn orientation_of(decoder: &mut impl ImageDecoder, path: &Path) -> Orientation {
    decoder.orientation().unwrap_or_else(|e| {
        tracing::warn!(
            "{}: EXIF orientation unreadable ({e}); taken as upright",
            path.display()
        );
        Orientation::NoTransforms
    })
}

/// See [`ImageInfo`].
pub fn image_info(path: &Path) -> Result<ImageInfo, ImageIoError> {
    let mut decoder = decoder(path)?;
    let (w, h) = decoder.dimensions();
    let orientation = orientation_of(&mut decoder, path);
    let turned = matches!(
        orientation,
        Orientation::Rotate90
            | Orientation::Rotate270
            | Orientation::Rotate90FlipH
            | Orientation::Rotate270FlipH
    );
    Ok(ImageInfo {
        size: if turned { (h, w) } else { (w, h) },
        orientation,
    })
}

/// Decodes `path` with its EXIF orientation applied.
fn decode(path: &Path) -> Result<DynamicImage, ImageIoError> {
    let mut decoder = decoder(path)?;
    let orientation = orientation_of(&mut decoder, path);
    let mut img = DynamicImage::from_decoder(decoder).map_err(read_err(path))?;
    img.apply_orientation(orientation);
    Ok(img)
}

/// Loads any supported image as RGB `f32` in [0, 1], upright, alpha composited on black (a
/// transparent pixel is black, as in the renders a black background gives).
pub fn load_rgb(path: &Path) -> Result<RgbImage, ImageIoError> {
    Ok(load_rgba(path)?.0)
}

/// [`load_rgb`], and, when the file has an alpha channel, the mask of its transparent pixels
/// (alpha below one half): what a capture whose background was cut away leaves unknown.
pub fn load_rgba(path: &Path) -> Result<(RgbImage, Option<Mask>), ImageIoError> {
    let img = decode(path)?;
    if !img.color().has_alpha() {
        return Ok((img.to_rgb32f(), None));
    }
    let rgba = img.to_rgba32f();
    let rgb = RgbImage::from_fn(rgba.width(), rgba.height(), |x, y| {
        let [r, g, b, a] = rgba.get_pixel(x, y).0;
        ::image::Rgb([r * a, g * a, b * a])
    });
    let transparent = Mask::from_fn(rgba.width(), rgba.height(), |x, y| {
        rgba.get_pixel(x, y).0[3] < 0.5
    });
    Ok((rgb, Some(transparent)))
}

/// Loads a mask image (any channel layout, converted to luma; values above 127 are set), upright.
/// With `expected` (its view's size), a mask within [`MASK_SIZE_TOLERANCE`] of it is resized
/// (nearest: a mask stays binary) and a farther one is an error; `image::pairing` warns about the
/// resized ones once per folder.
pub fn load_mask(path: &Path, expected: Option<(u32, u32)>) -> Result<Mask, ImageIoError> {
    let mut gray = decode(path)?.to_luma8();
    if let Some((w, h)) = expected {
        match size_fit(gray.dimensions(), (w, h)) {
            SizeFit::Same => {}
            SizeFit::Resize => {
                tracing::debug!(
                    "{}: mask {}×{} resized to its view's {w}×{h}",
                    path.display(),
                    gray.width(),
                    gray.height()
                );
                gray =
                    ::image::imageops::resize(&gray, w, h, ::image::imageops::FilterType::Nearest);
            }
            SizeFit::TooFar => {
                return Err(ImageIoError::MaskSize {
                    path: path.to_path_buf(),
                    mask_w: gray.width(),
                    mask_h: gray.height(),
                    view_w: w,
                    view_h: h,
                });
            }
        }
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

pub(crate) fn save_dynamic(img: &::image::DynamicImage, path: &Path) -> Result<(), ImageIoError> {
    let format = ::image::ImageFormat::from_path(path).unwrap_or(::image::ImageFormat::Png);
    // Encoded in memory first: `save_with_format` writes through a `BufWriter` that it drops
    // without flushing, so a full disk at the last buffer went unreported and the truncated file
    // was renamed into place. `write_atomic` reports every write error and syncs before renaming.
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, format)
        .map_err(|source| WriteError::Encode {
            path: path.to_path_buf(),
            source,
        })?;
    fsutil::write_atomic(path, bytes.get_ref())?;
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
            err.contains("m.png") && err.contains("mask is 5×4, its view is 6×4"),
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

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn exif_orientation_is_applied_and_reported() {
        let dir = tempfile::tempdir().unwrap();
        // 16×8, left half white, right half black: turned 90° clockwise, white is on top.
        let img = ::image::RgbImage::from_fn(16, 8, |x, _| {
            ::image::Rgb(if x < 8 { [255; 3] } else { [0; 3] })
        });
        let p = dir.path().join("phone.jpg");
        std::fs::write(&p, super::super::test_files::jpeg_with_orientation(&img, 6)).unwrap();
        let info = image_info(&p).unwrap();
        assert_eq!(info.size, (8, 16));
        assert_eq!(info.orientation, Orientation::Rotate90);
        assert_eq!(
            orientation_name(info.orientation),
            Some("rotated 90° clockwise")
        );
        let upright = load_rgb(&p).unwrap();
        assert_eq!(upright.dimensions(), (8, 16));
        assert!(upright.get_pixel(4, 3).0[0] > 0.9, "top is white");
        assert!(upright.get_pixel(4, 12).0[0] < 0.1, "bottom is black");
        // Orientation 1 leaves it as stored.
        std::fs::write(&p, super::super::test_files::jpeg_with_orientation(&img, 1)).unwrap();
        assert_eq!(image_info(&p).unwrap().size, (16, 8));
        assert_eq!(orientation_name(image_info(&p).unwrap().orientation), None);
    }

    #[test]
    fn cmyk_jpeg_reads_as_rgb() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("print.jpg");
        // Adobe-inverted CMYK for a red: little cyan ink (230 stored), much magenta and yellow.
        std::fs::write(&p, super::super::test_files::cmyk_jpeg([230, 30, 20, 255])).unwrap();
        let img = load_rgb(&p).unwrap();
        assert_eq!(img.dimensions(), (8, 8));
        let [r, g, b] = img.get_pixel(3, 3).0;
        assert!(
            close(r, 230.0 / 255.0, 0.02)
                && close(g, 30.0 / 255.0, 0.02)
                && close(b, 20.0 / 255.0, 0.02),
            "{r} {g} {b}"
        );
    }

    #[test]
    fn sixteen_bit_grey_and_alpha_pngs_read_as_rgb() {
        let dir = tempfile::tempdir().unwrap();
        // 16-bit RGB keeps precision 8 bits cannot hold (1000/65535 is between 8-bit steps).
        let p16 = dir.path().join("deep.png");
        ::image::ImageBuffer::<::image::Rgb<u16>, _>::from_pixel(
            3,
            2,
            ::image::Rgb([1000, 30000, 65535]),
        )
        .save(&p16)
        .unwrap();
        let [r, g, b] = load_rgb(&p16).unwrap().get_pixel(1, 1).0;
        assert!(close(r, 1000.0 / 65535.0, 1e-6) && close(g, 30000.0 / 65535.0, 1e-6) && b == 1.0);
        // Grey: the level in all three channels.
        let pg = dir.path().join("grey.png");
        ::image::GrayImage::from_pixel(3, 2, ::image::Luma([100]))
            .save(&pg)
            .unwrap();
        assert!(
            load_rgb(&pg)
                .unwrap()
                .get_pixel(0, 0)
                .0
                .iter()
                .all(|&v| close(v, 100.0 / 255.0, 1e-6))
        );
        assert_eq!(load_rgba(&pg).unwrap().1, None);
        // Grey+alpha: composited on black; the transparent pixel is in the alpha mask.
        let pga = dir.path().join("grey_alpha.png");
        ::image::GrayAlphaImage::from_fn(2, 1, |x, _| {
            ::image::LumaA([200, if x == 0 { 255 } else { 0 }])
        })
        .save(&pga)
        .unwrap();
        let (img, alpha) = load_rgba(&pga).unwrap();
        assert!(close(img.get_pixel(0, 0).0[1], 200.0 / 255.0, 1e-6));
        assert_eq!(img.get_pixel(1, 0).0, [0.0; 3]);
        assert_eq!(alpha, Some(Mask::from_fn(2, 1, |x, _| x == 1)));
        // RGBA: half-transparent red is half red.
        let pa = dir.path().join("rgba.png");
        ::image::RgbaImage::from_pixel(2, 2, ::image::Rgba([255, 0, 0, 128]))
            .save(&pa)
            .unwrap();
        let [r, g, _] = load_rgb(&pa).unwrap().get_pixel(1, 1).0;
        assert!(close(r, 128.0 / 255.0, 1e-6) && g == 0.0, "{r}");
    }

    #[test]
    fn truncated_files_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let img = ::image::RgbImage::from_pixel(32, 32, ::image::Rgb([9, 99, 199]));
        for name in ["cut.png", "cut.jpg"] {
            let p = dir.path().join(name);
            img.save(&p).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
            let err = load_rgb(&p).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
    }
}
