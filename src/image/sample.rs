//! Bilinear sampling of an image, written once for the warps (`geometry::warp`), the points'
//! colours and anything else that reads between pixels.

use super::RgbImage;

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
