//! Sampling an image between pixels, written once for the warps (`geometry::warp`), the points'
//! colours and anything else that reads between pixels: bilinear everywhere, and a clamped
//! bicubic where a warped image is itself a result that training learns (the carried fills),
//! since bilinear resampling at fractional offsets halves the finest texture.

use serde::{Deserialize, Serialize};

use super::RgbImage;

/// How a warp reads colour between pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// The four nearest pixels, weighted by distance: smooth, never overshoots.
    Bilinear,
    /// Catmull–Rom on the sixteen nearest pixels, clamped to the four nearest's range per channel
    /// so edges gain no halo: keeps texture a bilinear sample blurs.
    Bicubic,
}

impl Interpolation {
    /// The colour at pixel-index coordinates (pixel (i, j)'s value sits at (i, j)), clamping at
    /// the borders.
    pub fn sample(self, img: &RgbImage, fx: f64, fy: f64) -> [f32; 3] {
        match self {
            Interpolation::Bilinear => sample_bilinear(img, fx, fy),
            Interpolation::Bicubic => sample_bicubic(img, fx, fy),
        }
    }
}

/// Catmull–Rom weights of the taps at offsets −1, 0, 1, 2 for a sample `t` ∈ [0, 1) past tap 0.
fn catmull_rom_weights(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// Clamped Catmull–Rom sample at pixel-index coordinates (see [`Interpolation::Bicubic`]).
pub fn sample_bicubic(img: &RgbImage, fx: f64, fy: f64) -> [f32; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (x0, y0) = (fx.floor(), fy.floor());
    let wx = catmull_rom_weights((fx - x0) as f32);
    let wy = catmull_rom_weights((fy - y0) as f32);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let clamp = |v: i64, hi: i64| v.clamp(0, hi - 1) as u32;
    let mut out = [0.0f32; 3];
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for (j, wyj) in wy.iter().enumerate() {
        let y = clamp(y0 + j as i64 - 1, h);
        for (i, wxi) in wx.iter().enumerate() {
            let p = img.get_pixel(clamp(x0 + i as i64 - 1, w), y).0;
            let weight = wxi * wyj;
            let nearest = (1..=2).contains(&i) && (1..=2).contains(&j);
            for c in 0..3 {
                out[c] += weight * p[c];
                if nearest {
                    lo[c] = lo[c].min(p[c]);
                    hi[c] = hi[c].max(p[c]);
                }
            }
        }
    }
    for c in 0..3 {
        out[c] = out[c].clamp(lo[c], hi[c]);
    }
    out
}

/// Bilinear sample at pixel-index coordinates (pixel (i, j)'s value sits at (i, j)), clamping at
/// the borders so the half pixel around the edge repeats the edge value.
pub fn sample_bilinear(img: &RgbImage, fx: f64, fy: f64) -> [f32; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let x0 = fx.floor();
    let y0 = fy.floor();
    let (tx, ty) = ((fx - x0) as f32, (fy - y0) as f32);
    let clamp = |v: i64, hi: i64| v.clamp(0, hi - 1) as u32;
    let (xa, xb) = (clamp(x0 as i64, w), clamp(x0 as i64 + 1, w));
    let (ya, yb) = (clamp(y0 as i64, h), clamp(y0 as i64 + 1, h));
    let p00 = img.get_pixel(xa, ya).0;
    let p10 = img.get_pixel(xb, ya).0;
    let p01 = img.get_pixel(xa, yb).0;
    let p11 = img.get_pixel(xb, yb).0;
    let mut out = [0.0f32; 3];
    for c in 0..3 {
        let top = p00[c] + (p10[c] - p00[c]) * tx;
        let bottom = p01[c] + (p11[c] - p01[c]) * tx;
        out[c] = top + (bottom - top) * ty;
    }
    out
}

/// The four grid cells and weights of a bilinear sample of a row-major `width`×`height` grid at
/// continuous pixel coordinates (pixel centres at integer + 0.5); `None` where a neighbour
/// would leave the grid. For scalar grids (luminance, depth) whose callers decide what a
/// missing or invalid cell means.
pub fn bilinear_taps(width: usize, height: usize, x: f64, y: f64) -> Option<[(usize, f32); 4]> {
    let (x, y) = (x - 0.5, y - 0.5);
    if x < 0.0 || y < 0.0 {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    if x0 + 1 >= width || y0 + 1 >= height {
        return None;
    }
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let i = y0 * width + x0;
    Some([
        (i, (1.0 - fx) * (1.0 - fy)),
        (i + 1, fx * (1.0 - fy)),
        (i + width, (1.0 - fx) * fy),
        (i + width + 1, fx * fy),
    ])
}

/// Bilinear colour at continuous pixel coordinates (pixel centres at integer + 0.5, COLMAP's
/// convention), clamped to the image.
pub fn sample_at(img: &RgbImage, p: [f64; 2]) -> [f32; 3] {
    sample_bilinear(img, p[0] - 0.5, p[1] - 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image_from(w: u32, h: u32, f: impl Fn(u32, u32) -> f32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            let v = f(x, y);
            ::image::Rgb([v, 0.5 * v, 1.0 - v])
        })
    }

    #[test]
    fn bicubic_is_exact_on_pixels_and_on_linear_ramps() {
        let noise = image_from(9, 7, |x, y| ((x * 7 + y * 13) % 11) as f32 / 10.0);
        for (x, y) in [(0, 0), (4, 3), (8, 6)] {
            let p = noise.get_pixel(x, y).0;
            assert_eq!(sample_bicubic(&noise, x as f64, y as f64), p);
        }
        let ramp = image_from(9, 7, |x, y| 0.05 * x as f32 + 0.03 * y as f32);
        for (fx, fy) in [(3.25, 2.5), (4.7, 3.1), (1.5, 4.9)] {
            let got = sample_bicubic(&ramp, fx, fy);
            let want = 0.05 * fx as f32 + 0.03 * fy as f32;
            assert!((got[0] - want).abs() < 1e-5, "{got:?} against {want}");
            assert!((got[1] - 0.5 * want).abs() < 1e-5);
        }
    }

    #[test]
    fn bicubic_keeps_texture_bilinear_blurs_without_overshooting_edges() {
        // Alternating columns: a fractional shift averages them towards grey bilinearly.
        let stripes = image_from(16, 8, |x, _| if x % 2 == 0 { 0.2 } else { 0.8 });
        let contrast = |interp: Interpolation| {
            let row: Vec<f32> = (2..12)
                .map(|x| interp.sample(&stripes, x as f64 + 0.25, 4.0)[0])
                .collect();
            let hi = row.iter().cloned().fold(f32::MIN, f32::max);
            let lo = row.iter().cloned().fold(f32::MAX, f32::min);
            (lo, hi)
        };
        let (bl_lo, bl_hi) = contrast(Interpolation::Bilinear);
        let (bc_lo, bc_hi) = contrast(Interpolation::Bicubic);
        assert!(
            bc_hi - bc_lo > bl_hi - bl_lo + 0.05,
            "bicubic {bc_lo}–{bc_hi}, bilinear {bl_lo}–{bl_hi}"
        );
        // A step edge: Catmull–Rom alone rings past both sides; the clamp keeps it inside.
        let step = image_from(12, 4, |x, _| if x < 6 { 0.0 } else { 1.0 });
        for i in 0..40 {
            let v = Interpolation::Bicubic.sample(&step, 3.0 + i as f64 * 0.15, 2.0)[0];
            assert!((0.0..=1.0).contains(&v), "{v} at step {i}");
        }
    }
}
