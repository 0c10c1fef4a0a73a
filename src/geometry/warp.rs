//! Warping images and masks by inverse mapping: through a homography, or any per-pixel map.
//!
//! Every destination pixel centre (x + 0.5, y + 0.5) is mapped back through H⁻¹ into the source
//! and sampled there (bilinear for colour unless the caller asks for bicubic, nearest for
//! masks), so the output has no holes and each pixel is computed once. The only place warps
//! are implemented: HoMM's coarse masks and the warping-based inpainting both call these.

use rayon::prelude::*;

use super::Homography;
use crate::image::sample::Interpolation;
use crate::image::{Mask, RgbImage};

/// Warps `src` into a `width × height` image through `h_src_to_dst`. Returns the warped image and
/// the mask of destination pixels whose preimage lies inside `src` (the others are black). A
/// singular homography gives an all-invalid result.
pub fn warp_rgb(
    src: &RgbImage,
    h_src_to_dst: &Homography,
    width: u32,
    height: u32,
) -> (RgbImage, Mask) {
    warp_rgb_interpolated(src, h_src_to_dst, width, height, Interpolation::Bilinear)
}

/// [`warp_rgb`] sampling with `interpolation`.
pub fn warp_rgb_interpolated(
    src: &RgbImage,
    h_src_to_dst: &Homography,
    width: u32,
    height: u32,
    interpolation: Interpolation,
) -> (RgbImage, Mask) {
    let Some(inverse) = h_src_to_dst.inverse() else {
        return (RgbImage::new(width, height), Mask::new(width, height));
    };
    warp_rgb_by(src, width, height, interpolation, |x, y| {
        inverse.apply(x as f64 + 0.5, y as f64 + 0.5)
    })
}

/// Warps a mask by nearest-neighbour lookup: a destination pixel is set when the source pixel
/// containing its preimage is set (outside the source counts as unset).
pub fn warp_mask(src: &Mask, h_src_to_dst: &Homography, width: u32, height: u32) -> Mask {
    let Some(inverse) = h_src_to_dst.inverse() else {
        return Mask::new(width, height);
    };
    warp_mask_by(src, width, height, |x, y| {
        inverse.apply(x as f64 + 0.5, y as f64 + 0.5)
    })
}

/// The general warp both of the above are: `preimage(x, y)` gives destination pixel (x, y)'s
/// centre's position in `src` in continuous coordinates (pixel centres at i + 0.5), or `None`.
/// The depth-based fill (`inpaint::depth`) maps pixels through a depth and two cameras instead
/// of a homography, and samples through here too, with the `interpolation` it is asked for.
pub fn warp_rgb_by<F>(
    src: &RgbImage,
    width: u32,
    height: u32,
    interpolation: Interpolation,
    preimage: F,
) -> (RgbImage, Mask)
where
    F: Fn(usize, usize) -> Option<(f64, f64)> + Sync,
{
    let mut out = RgbImage::new(width, height);
    let mut valid = vec![false; width as usize * height as usize];
    let (sw, sh) = (src.width(), src.height());
    if sw == 0 || sh == 0 || width == 0 {
        return (out, Mask::new(width, height));
    }
    let row_len = width as usize * 3;
    out.as_mut()
        .par_chunks_mut(row_len)
        .zip(valid.par_chunks_mut(width as usize))
        .enumerate()
        .for_each(|(y, (row, valid_row))| {
            for x in 0..width as usize {
                let Some((sx, sy)) = inside(preimage(x, y), sw, sh) else {
                    continue;
                };
                let rgb = interpolation.sample(src, sx - 0.5, sy - 0.5);
                row[3 * x..3 * x + 3].copy_from_slice(&rgb);
                valid_row[x] = true;
            }
        });
    let valid = Mask::from_vec(width, height, valid).unwrap_or_else(|| Mask::new(width, height));
    (out, valid)
}

/// [`warp_mask`] through an arbitrary preimage map (see [`warp_rgb_by`]).
pub fn warp_mask_by<F>(src: &Mask, width: u32, height: u32, preimage: F) -> Mask
where
    F: Fn(usize, usize) -> Option<(f64, f64)> + Sync,
{
    let (sw, sh) = src.dimensions();
    let mut data = vec![false; width as usize * height as usize];
    if width > 0 {
        data.par_chunks_mut(width as usize)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, out) in row.iter_mut().enumerate() {
                    if let Some((sx, sy)) = inside(preimage(x, y), sw, sh) {
                        // Pixel i covers [i, i + 1): its index is the floor.
                        *out = src.get(sx.floor() as i64, sy.floor() as i64);
                    }
                }
            });
    }
    Mask::from_vec(width, height, data).unwrap_or_else(|| Mask::new(width, height))
}

/// A preimage when it lies inside the `sw × sh` source.
fn inside(point: Option<(f64, f64)>, sw: u32, sh: u32) -> Option<(f64, f64)> {
    let (sx, sy) = point?;
    (sx >= 0.0 && sy >= 0.0 && sx < sw as f64 && sy < sh as f64).then_some((sx, sy))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn example() -> Homography {
        Homography::from_matrix(Matrix3::new(
            0.95, 0.06, 6.0, -0.04, 1.03, -3.0, 4e-4, -2e-4, 1.0,
        ))
        .unwrap()
    }

    /// A colour that is an affine function of the continuous position: bilinear interpolation
    /// reproduces it exactly away from the clamped border.
    fn affine_colour(x: f64, y: f64) -> [f32; 3] {
        [
            (0.002 * x + 0.001 * y) as f32,
            (0.5 - 0.003 * y) as f32,
            (0.1 + 0.001 * x - 0.002 * y) as f32,
        ]
    }

    #[test]
    fn warp_rgb_agrees_with_direct_evaluation() {
        let (w, h) = (120u32, 90u32);
        let src = RgbImage::from_fn(w, h, |x, y| {
            ::image::Rgb(affine_colour(x as f64 + 0.5, y as f64 + 0.5))
        });
        let hom = example();
        let (out, valid) = warp_rgb(&src, &hom, 110, 100);
        let inv = hom.inverse().unwrap();
        let mut checked = 0;
        for y in 0..100u32 {
            for x in 0..110u32 {
                let (sx, sy) = inv.apply(x as f64 + 0.5, y as f64 + 0.5).unwrap();
                let inside = sx >= 0.0 && sy >= 0.0 && sx < w as f64 && sy < h as f64;
                assert_eq!(valid.get(x as i64, y as i64), inside, "validity at {x},{y}");
                if !inside {
                    assert_eq!(out.get_pixel(x, y).0, [0.0; 3]);
                    continue;
                }
                // Interior only: the clamped border repeats edge values instead of extrapolating.
                if sx > 0.5 && sy > 0.5 && sx < w as f64 - 0.5 && sy < h as f64 - 0.5 {
                    let expected = affine_colour(sx, sy);
                    let got = out.get_pixel(x, y).0;
                    for c in 0..3 {
                        assert!(
                            (got[c] - expected[c]).abs() < 1e-5,
                            "{x},{y}: {got:?} vs {expected:?}"
                        );
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 5000);
    }

    #[test]
    fn integer_translation_shifts_pixels_exactly() {
        let src = RgbImage::from_fn(40, 30, |x, y| {
            ::image::Rgb([x as f32 / 40.0, y as f32 / 30.0, ((x * y) % 7) as f32 / 7.0])
        });
        let (out, valid) = warp_rgb(&src, &Homography::translation(5.0, -3.0), 40, 30);
        for y in 0..30u32 {
            for x in 0..40u32 {
                let (sx, sy) = (x as i64 - 5, y as i64 + 3);
                let inside = sx >= 0 && sy < 30;
                assert_eq!(valid.get(x as i64, y as i64), inside);
                if inside {
                    let (got, want) =
                        (out.get_pixel(x, y).0, src.get_pixel(sx as u32, sy as u32).0);
                    // The inverse is computed numerically, so allow rounding-level weights.
                    assert!(
                        got.iter().zip(&want).all(|(g, w)| (g - w).abs() < 1e-6),
                        "{got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn warp_mask_identity_and_direct_evaluation() {
        let mask = Mask::from_fn(64, 48, |x, y| {
            (x as i32 - 30).pow(2) + (y as i32 - 20).pow(2) < 200 || (x + y) % 9 == 0
        });
        assert_eq!(warp_mask(&mask, &Homography::identity(), 64, 48), mask);
        let hom = example();
        let warped = warp_mask(&mask, &hom, 70, 50);
        let inv = hom.inverse().unwrap();
        for y in 0..50u32 {
            for x in 0..70u32 {
                let (sx, sy) = inv.apply(x as f64 + 0.5, y as f64 + 0.5).unwrap();
                let expected =
                    sx >= 0.0 && sy >= 0.0 && mask.get(sx.floor() as i64, sy.floor() as i64);
                assert_eq!(warped.get(x as i64, y as i64), expected, "{x},{y}");
            }
        }
    }

    #[test]
    fn singular_homography_gives_nothing() {
        let flat =
            Homography::from_matrix(Matrix3::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
                .unwrap();
        let src = RgbImage::new(8, 8);
        let (_, valid) = warp_rgb(&src, &flat, 8, 8);
        assert!(valid.is_empty());
        assert!(warp_mask(&Mask::from_fn(8, 8, |_, _| true), &flat, 8, 8).is_empty());
    }
}
