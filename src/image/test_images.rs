//! Small helpers the image-processing tests share: a deterministic pixel grain for textured
//! test surfaces, and the error of a fill against the truth inside a mask.

use super::{Mask, RgbImage};

/// A pixel-scale grain in [0, 1), the same for a position every time.
pub fn grain(x: u32, y: u32) -> f32 {
    let mut h = x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h % 1000) as f32 / 1000.0
}

/// Mean absolute colour error (over channels and pixels) of `a` against `b` inside `mask`.
pub fn mean_abs_error_inside(a: &RgbImage, b: &RgbImage, mask: &Mask) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (x, y, p) in a.enumerate_pixels() {
        if mask.get(x as i64, y as i64) {
            let q = b.get_pixel(x, y);
            sum += (0..3).map(|c| (p[c] - q[c]).abs() as f64).sum::<f64>() / 3.0;
            n += 1;
        }
    }
    sum / n as f64
}
