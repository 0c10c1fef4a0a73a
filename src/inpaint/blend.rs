//! Seam-free pasting of a fill (warped pixels from another view, a network's output) into an
//! image.
//!
//! A fill copied from elsewhere rarely matches the surroundings exactly: exposure differs
//! between views and a homography is only approximately right off its plane, so a plain copy
//! shows the mask's outline. The membrane form of Poisson blending removes that: measure the
//! offset `base − fill` on a ring just outside the pasted region, spread it smoothly (harmonic
//! interpolation) over the region and add it to the fill. The result takes the fill's texture
//! and the base's colour at the border, with no visible edge, and costs one harmonic solve over
//! the region's bounding box.

use super::harmonic::{Cell, harmonic_fill};
use crate::image::{Mask, RgbImage};

/// Returns `base` with the pixels of `region` taken from `fill`, colour-corrected so that they
/// meet `base` without a seam. The correction is measured on pixels within `ring_px` of the
/// region where `ring_ok` holds (the base there is real and the fill there is defined); with no
/// such pixel the fill is copied as is. `base`, `fill` and both masks share one size.
pub fn seamless_paste(
    base: &RgbImage,
    fill: &RgbImage,
    region: &Mask,
    ring_ok: &Mask,
    ring_px: u32,
) -> RgbImage {
    let mut out = base.clone();
    let Some(bbox) = region.bounding_box() else {
        return out;
    };
    let (iw, ih) = (base.width() as usize, base.height() as usize);
    let pad = ring_px as usize + 1;
    let x0 = (bbox.x0 as usize).saturating_sub(pad);
    let y0 = (bbox.y0 as usize).saturating_sub(pad);
    let x1 = (bbox.x1 as usize + pad).min(iw - 1);
    let y1 = (bbox.y1 as usize + pad).min(ih - 1);
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);

    let near = region.dilated(ring_px);
    let mut offsets = vec![[0.0f32; 3]; w * h];
    let mut cells = vec![Cell::Ignore; w * h];
    let mut any_ring = false;
    for y in 0..h {
        for x in 0..w {
            let (gx, gy) = ((x + x0) as i64, (y + y0) as i64);
            let i = y * w + x;
            if region.get(gx, gy) {
                cells[i] = Cell::Solve;
            } else if near.get(gx, gy) && ring_ok.get(gx, gy) {
                let (b, f) = (
                    base.get_pixel(gx as u32, gy as u32),
                    fill.get_pixel(gx as u32, gy as u32),
                );
                offsets[i] = [b[0] - f[0], b[1] - f[1], b[2] - f[2]];
                cells[i] = Cell::Known;
                any_ring = true;
            }
        }
    }
    if any_ring {
        harmonic_fill(&mut offsets, &cells, w, h);
    }
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if cells[i] == Cell::Solve {
                let (gx, gy) = ((x + x0) as u32, (y + y0) as u32);
                let f = fill.get_pixel(gx, gy);
                let o = offsets[i];
                out.put_pixel(
                    gx,
                    gy,
                    ::image::Rgb([
                        (f[0] + o[0]).clamp(0.0, 1.0),
                        (f[1] + o[1]).clamp(0.0, 1.0),
                        (f[2] + o[2]).clamp(0.0, 1.0),
                    ]),
                );
            }
        }
    }
    out
}

/// Mean absolute colour step across the boundary of `region` (between 4-neighbours one inside,
/// one outside): the seam strength a viewer sees, for tests and reports.
pub fn seam_strength(image: &RgbImage, region: &Mask) -> f64 {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let (mut sum, mut n) = (0.0f64, 0usize);
    for y in 0..h {
        for x in 0..w {
            if !region.get(x, y) {
                continue;
            }
            for (nx, ny) in [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)] {
                if nx < 0 || ny < 0 || nx >= w || ny >= h || region.get(nx, ny) {
                    continue;
                }
                let (a, b) = (
                    image.get_pixel(x as u32, y as u32),
                    image.get_pixel(nx as u32, ny as u32),
                );
                sum += (0..3).map(|c| (a[c] - b[c]).abs() as f64).sum::<f64>() / 3.0;
                n += 1;
            }
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(w: u32, h: u32, gain: f32, bias: f32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            let t = ((x as f32 * 0.7).sin() * (y as f32 * 0.5).cos()) * 0.2 + 0.5;
            ::image::Rgb([
                t * gain + bias,
                (t * 0.8 + 0.1) * gain + bias,
                0.4 * gain + bias,
            ])
        })
    }

    /// A fill that is the right texture under a different exposure: a plain copy leaves a seam,
    /// the blended paste must not, and must keep the texture inside.
    #[test]
    fn removes_an_exposure_seam_and_keeps_the_texture() {
        let (w, h) = (80, 60);
        let base = texture(w, h, 1.0, 0.0);
        let fill = texture(w, h, 1.0, 0.15);
        let region = Mask::from_fn(w, h, |x, y| (20..60).contains(&x) && (15..45).contains(&y));
        let all = Mask::from_fn(w, h, |_, _| true);

        let plain = seamless_paste(&base, &fill, &region, &Mask::new(w, h), 3);
        let blended = seamless_paste(&base, &fill, &region, &all, 3);
        let reference = seam_strength(&base, &region);
        let plain_seam = seam_strength(&plain, &region);
        let blended_seam = seam_strength(&blended, &region);
        assert!(
            plain_seam > reference + 0.1,
            "plain {plain_seam} vs {reference}"
        );
        assert!(
            (blended_seam - reference).abs() < 0.01,
            "blended {blended_seam} vs {reference}"
        );
        // A constant offset is harmonic, so the correction must cancel it exactly inside.
        for (x, y, p) in blended.enumerate_pixels() {
            let q = base.get_pixel(x, y);
            for c in 0..3 {
                assert!((p[c] - q[c]).abs() < 2e-3, "({x},{y}) {p:?} vs {q:?}");
            }
        }
    }

    #[test]
    fn leaves_pixels_outside_the_region_alone() {
        let (w, h) = (30, 20);
        let base = texture(w, h, 1.0, 0.0);
        let fill = texture(w, h, 0.5, 0.3);
        let region = Mask::from_fn(w, h, |x, y| (10..20).contains(&x) && (5..15).contains(&y));
        let out = seamless_paste(&base, &fill, &region, &region.inverted(), 2);
        for (x, y, p) in out.enumerate_pixels() {
            if !region.get(x as i64, y as i64) {
                assert_eq!(p, base.get_pixel(x, y));
            }
        }
    }
}
