//! What the server sends the page besides JSON: masks as run lengths (compact, exact, drawn by
//! the page at full resolution), views and mask thumbnails as JPEG (small; they are only looked
//! at), full-resolution masks as PNG (exact, for downloads and tests).

use std::io::Cursor;

use ::image::codecs::jpeg::JpegEncoder;
use ::image::imageops::FilterType;
use ::image::{ExtendedColorType, ImageEncoder};

use crate::image::{Mask, RgbImage};

/// Row-major run lengths of `mask`, alternating unset/set and starting with unset (so a mask
/// whose first pixel is set starts with a 0). The runs add up to width × height.
pub fn rle_encode(mask: &Mask) -> Vec<u32> {
    let mut runs = Vec::new();
    let mut current = false;
    let mut length = 0u32;
    for &v in mask.as_slice() {
        if v == current {
            length += 1;
        } else {
            runs.push(length);
            current = v;
            length = 1;
        }
    }
    runs.push(length);
    runs
}

/// The mask [`rle_encode`] encoded; `None` when the runs do not add up to `width × height`.
pub fn rle_decode(width: u32, height: u32, runs: &[u32]) -> Option<Mask> {
    let total = width as usize * height as usize;
    let mut data = Vec::with_capacity(total);
    let mut value = false;
    for &r in runs {
        if data.len() + r as usize > total {
            return None;
        }
        data.extend(std::iter::repeat_n(value, r as usize));
        value = !value;
    }
    Mask::from_vec(width, height, data)
}

/// 8-bit copy of `image`, scaled so its longer side is at most `max_side` (never enlarged).
pub fn thumbnail(image: &RgbImage, max_side: u32) -> ::image::RgbImage {
    let rgb8 = crate::image::io::to_rgb8(image);
    let (w, h) = rgb8.dimensions();
    let scale = (max_side as f64 / w.max(h) as f64).min(1.0);
    if scale >= 1.0 {
        return rgb8;
    }
    let (tw, th) = (
        ((w as f64 * scale).round() as u32).max(1),
        ((h as f64 * scale).round() as u32).max(1),
    );
    ::image::imageops::resize(&rgb8, tw, th, FilterType::Triangle)
}

/// `image` with `mask` tinted red over it and outlined, scaled to at most `max_side`.
pub fn mask_thumbnail(image: &RgbImage, mask: &Mask, max_side: u32) -> ::image::RgbImage {
    let mut thumb = thumbnail(image, max_side);
    let (tw, th) = thumb.dimensions();
    let (w, h) = mask.dimensions();
    // Nearest sample of the mask at each thumbnail pixel's centre.
    let at = |x: u32, y: u32| {
        let mx = ((x as f64 + 0.5) * w as f64 / tw as f64) as i64;
        let my = ((y as f64 + 0.5) * h as f64 / th as f64) as i64;
        mask.get(mx, my)
    };
    for y in 0..th {
        for x in 0..tw {
            if !at(x, y) {
                continue;
            }
            let edge = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|&(dx, dy)| {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    nx < 0
                        || ny < 0
                        || nx >= tw as i64
                        || ny >= th as i64
                        || !at(nx as u32, ny as u32)
                });
            let p = thumb.get_pixel_mut(x, y);
            if edge {
                p.0 = [255, 40, 40];
            } else {
                p.0 = [
                    ((p.0[0] as u16 + 255) / 2) as u8,
                    (p.0[1] as u16 / 2) as u8,
                    (p.0[2] as u16 / 2) as u8,
                ];
            }
        }
    }
    thumb
}

/// JPEG bytes of an 8-bit RGB image.
pub fn jpeg(image: &::image::RgbImage, quality: u8) -> Result<Vec<u8>, ::image::ImageError> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, quality).write_image(
        image.as_raw(),
        image.width(),
        image.height(),
        ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

/// PNG bytes of a mask (0 / 255), the format `homer masks` writes.
pub fn mask_png(mask: &Mask) -> Result<Vec<u8>, ::image::ImageError> {
    let gray = mask.to_gray();
    let mut out = Cursor::new(Vec::new());
    gray.write_to(&mut out, ::image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_lengths_round_trip_and_reject_bad_totals() {
        for (w, h, f) in [
            (
                7u32,
                5u32,
                (|x: u32, y: u32| (x + y).is_multiple_of(3)) as fn(u32, u32) -> bool,
            ),
            (4, 4, |_, _| true),
            (4, 4, |_, _| false),
            (5, 3, |x, _| x >= 2),
        ] {
            let m = Mask::from_fn(w, h, f);
            let runs = rle_encode(&m);
            assert_eq!(
                runs.iter().map(|&r| r as usize).sum::<usize>(),
                (w * h) as usize
            );
            assert_eq!(rle_decode(w, h, &runs).unwrap(), m);
        }
        // A set first pixel: the first (unset) run is empty.
        assert_eq!(
            rle_encode(&Mask::from_fn(3, 1, |x, _| x == 0)),
            vec![0, 1, 2]
        );
        assert!(rle_decode(3, 1, &[1, 1]).is_none());
        assert!(rle_decode(3, 1, &[2, 5]).is_none());
    }

    #[test]
    fn thumbnails_keep_the_aspect_and_mark_the_mask() {
        let img = RgbImage::from_pixel(400, 200, ::image::Rgb([0.0, 0.0, 1.0]));
        let t = thumbnail(&img, 100);
        assert_eq!(t.dimensions(), (100, 50));
        let m = Mask::from_fn(400, 200, |x, y| {
            (100..300).contains(&x) && (50..150).contains(&y)
        });
        let mt = mask_thumbnail(&img, &m, 100);
        // Inside: tinted towards red; outside: untouched blue.
        let inside = mt.get_pixel(50, 25).0;
        assert!(inside[0] > 100 && inside[2] < 200, "{inside:?}");
        assert_eq!(mt.get_pixel(5, 5).0, [0, 0, 255]);
        assert!(jpeg(&mt, 80).unwrap().starts_with(&[0xFF, 0xD8]));
        let png = mask_png(&m).unwrap();
        let back = ::image::load_from_memory(&png).unwrap().to_luma8();
        assert_eq!(Mask::from_gray(&back), m);
    }
}
