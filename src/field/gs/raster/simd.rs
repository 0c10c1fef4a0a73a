//! AVX2 versions of the rasteriser's per-tile pixel loops, eight pixels of a tile row at a
//! time; chosen at run time when the CPU has AVX2 and FMA, else the scalar loops in
//! `raster.rs` run.
//!
//! Why: the scalar loops spend most of a training step branching per (pixel, splat) and in
//! `expf`. Here a splat is first tested against the 8-pixel segment's box (one predictable
//! branch), then the eight exponents, the α rules and the compositing run as masked vector
//! arithmetic with a polynomial `exp`. The rules are exactly the scalar ones (skip positive
//! exponents and α < 1/255, clamp α at 0.99, stop a pixel before T < 1e−4; the backward
//! recovers T by division back to front), and forward and backward evaluate α with the same
//! instructions, so the backward's divisions undo the forward's products.

#![allow(unsafe_op_in_unsafe_fn)]

use std::arch::x86_64::*;

use super::{ALPHA_MAX, ALPHA_MIN, Grad2d, Projected, T_MIN, TileOut, TileRect};

const LANES: usize = 8;

/// Whether this CPU can run the kernels (checked once; the result is cached by std).
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

/// The splat data the loops read, copied per tile in list order.
#[derive(Clone, Copy)]
struct TileSplat {
    mx: f32,
    my: f32,
    a: f32,
    b: f32,
    c: f32,
    opacity: f32,
    min_power: f32,
    radius: f32,
    color: [f32; 3],
}

fn gather(projected: &[Projected], list: &[u32]) -> Vec<TileSplat> {
    list.iter()
        .map(|&gi| {
            let p = &projected[gi as usize];
            TileSplat {
                mx: p.mean2d[0],
                my: p.mean2d[1],
                a: p.conic[0],
                b: p.conic[1],
                c: p.conic[2],
                opacity: p.opacity,
                min_power: p.min_power,
                radius: p.radius,
                color: p.color,
            }
        })
        .collect()
}

/// Whether a splat's footprint can touch the segment of pixel centres `x_first..=x_last`
/// on row centre `y`; beyond `radius` every pixel's α is below 1/255 (see `project`).
#[inline(always)]
fn touches(s: &TileSplat, x_first: f32, x_last: f32, y: f32) -> bool {
    (y - s.my).abs() <= s.radius && s.mx + s.radius >= x_first && s.mx - s.radius <= x_last
}

/// e^x on eight lanes for x ≤ 0 (clamped to [−87, 0]): x = n·ln2 + r, |r| ≤ ln2/2, e^r by
/// its degree-6 Taylor polynomial (error < 1.2e−7 relative), 2^n through the exponent bits.
#[inline(always)]
unsafe fn exp8(x: __m256) -> __m256 {
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.0)), _mm256_setzero_ps());
    // 1.5·2²³ added rounds to an integer, which then sits in the low mantissa bits.
    let round = _mm256_set1_ps(12_582_912.0);
    let biased = _mm256_fmadd_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E), round);
    let n = _mm256_sub_ps(biased, round);
    // ln 2 in two parts (Cody–Waite) so n·ln2 is exact.
    let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(0.693_145_75), x);
    let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(1.428_606_8e-6), r);
    let mut p = _mm256_set1_ps(1.0 / 720.0);
    for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c));
    }
    let n_int = _mm256_sub_epi32(_mm256_castps_si256(biased), _mm256_castps_si256(round));
    let scale = _mm256_slli_epi32::<23>(_mm256_add_epi32(n_int, _mm256_set1_epi32(127)));
    _mm256_mul_ps(p, _mm256_castsi256_ps(scale))
}

#[inline(always)]
unsafe fn hsum(v: __m256) -> f32 {
    let pair = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let quad = _mm_add_ps(pair, _mm_movehl_ps(pair, pair));
    _mm_cvtss_f32(_mm_add_ss(quad, _mm_shuffle_ps::<1>(quad, quad)))
}

/// Pixel-centre x of a segment's first and last lane.
fn segment_span(x: usize, lanes: usize) -> (f32, f32) {
    (x as f32 + 0.5, (x + lanes - 1) as f32 + 0.5)
}

/// Lane offsets 0..8 as floats, plus 0.5 for pixel centres.
#[inline(always)]
unsafe fn lane_centres(x: usize) -> __m256 {
    _mm256_add_ps(
        _mm256_set1_ps(x as f32 + 0.5),
        _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0),
    )
}

/// Exponent of the Gaussian falloff at the lanes' pixel centres.
#[inline(always)]
unsafe fn falloff(s: &TileSplat, px: __m256, y: f32) -> (__m256, __m256, __m256) {
    let dx = _mm256_sub_ps(px, _mm256_set1_ps(s.mx));
    let dy = _mm256_set1_ps(y - s.my);
    // −½(a dx² + c dy²) − b dx dy
    let quad = _mm256_fmadd_ps(
        _mm256_set1_ps(s.a),
        _mm256_mul_ps(dx, dx),
        _mm256_mul_ps(_mm256_set1_ps(s.c), _mm256_mul_ps(dy, dy)),
    );
    let power = _mm256_fnmadd_ps(
        _mm256_set1_ps(s.b),
        _mm256_mul_ps(dx, dy),
        _mm256_mul_ps(_mm256_set1_ps(-0.5), quad),
    );
    (power, dx, dy)
}

/// Lanes where the splat counts: exponent in [min_power, 0] and α ≥ 1/255.
#[inline(always)]
unsafe fn counted(s: &TileSplat, power: __m256, alpha: __m256) -> __m256 {
    let in_range = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_LE_OQ>(power, _mm256_setzero_ps()),
        _mm256_cmp_ps::<_CMP_GE_OQ>(power, _mm256_set1_ps(s.min_power)),
    );
    _mm256_and_ps(
        in_range,
        _mm256_cmp_ps::<_CMP_GE_OQ>(alpha, _mm256_set1_ps(ALPHA_MIN)),
    )
}

/// # Safety
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn forward_tile(
    projected: &[Projected],
    list: &[u32],
    rect: TileRect,
) -> TileOut {
    let splats = gather(projected, list);
    let pixels = rect.width * rect.height;
    let mut out = TileOut {
        color: vec![[0.0; 3]; pixels],
        t: vec![1.0; pixels],
        n: vec![0; pixels],
    };
    for ly in 0..rect.height {
        let y = (rect.y0 + ly) as f32 + 0.5;
        for sx in (0..rect.width).step_by(LANES) {
            let lanes = LANES.min(rect.width - sx);
            let px = lane_centres(rect.x0 + sx);
            let (x_first, x_last) = segment_span(rect.x0 + sx, lanes);
            let mut t = _mm256_set1_ps(1.0);
            let mut acc = [_mm256_setzero_ps(); 3];
            // All-ones in lanes still compositing; lanes past the image edge start finished.
            let mut live = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
                _mm256_set1_epi32(lanes as i32),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            ));
            let mut stopped_at = _mm256_set1_epi32(splats.len() as i32);
            for (k, s) in splats.iter().enumerate() {
                if !touches(s, x_first, x_last, y) {
                    continue;
                }
                let (power, _, _) = falloff(s, px, y);
                let alpha = _mm256_min_ps(
                    _mm256_mul_ps(_mm256_set1_ps(s.opacity), exp8(power)),
                    _mm256_set1_ps(ALPHA_MAX),
                );
                let hit = _mm256_and_ps(live, counted(s, power, alpha));
                if _mm256_movemask_ps(hit) == 0 {
                    continue;
                }
                let next_t = _mm256_mul_ps(t, _mm256_sub_ps(_mm256_set1_ps(1.0), alpha));
                let stop = _mm256_and_ps(
                    hit,
                    _mm256_cmp_ps::<_CMP_LT_OQ>(next_t, _mm256_set1_ps(T_MIN)),
                );
                let blend = _mm256_andnot_ps(stop, hit);
                let weight = _mm256_and_ps(blend, _mm256_mul_ps(alpha, t));
                for (ch, a) in acc.iter_mut().enumerate() {
                    *a = _mm256_fmadd_ps(weight, _mm256_set1_ps(s.color[ch]), *a);
                }
                t = _mm256_blendv_ps(t, next_t, blend);
                stopped_at = _mm256_castps_si256(_mm256_blendv_ps(
                    _mm256_castsi256_ps(stopped_at),
                    _mm256_castsi256_ps(_mm256_set1_epi32(k as i32)),
                    stop,
                ));
                live = _mm256_andnot_ps(stop, live);
                if _mm256_movemask_ps(live) == 0 {
                    break;
                }
            }
            let mut t_arr = [0.0f32; LANES];
            let mut n_arr = [0i32; LANES];
            let mut c_arr = [[0.0f32; LANES]; 3];
            _mm256_storeu_ps(t_arr.as_mut_ptr(), t);
            _mm256_storeu_si256(n_arr.as_mut_ptr().cast(), stopped_at);
            for ch in 0..3 {
                _mm256_storeu_ps(c_arr[ch].as_mut_ptr(), acc[ch]);
            }
            for lane in 0..lanes {
                let slot = ly * rect.width + sx + lane;
                out.t[slot] = t_arr[lane];
                out.n[slot] = n_arr[lane] as u32;
                out.color[slot] = [c_arr[0][lane], c_arr[1][lane], c_arr[2][lane]];
            }
        }
    }
    out
}

/// What the backward reads per pixel, for the whole image.
pub(super) struct BackwardInputs<'a> {
    pub width: usize,
    pub final_t: &'a [f32],
    pub n_walked: &'a [u32],
    pub d_image: &'a [f32],
    pub background: [f32; 3],
}

/// Screen-space gradients of every entry of the tile's list.
///
/// # Safety
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn backward_tile(
    projected: &[Projected],
    list: &[u32],
    rect: TileRect,
    inputs: &BackwardInputs,
) -> Vec<Grad2d> {
    let mut grads = vec![[0.0f32; 9]; list.len()];
    let splats = gather(projected, list);
    let one = _mm256_set1_ps(1.0);
    for ly in 0..rect.height {
        let py = rect.y0 + ly;
        let y = py as f32 + 0.5;
        for sx in (0..rect.width).step_by(LANES) {
            let lanes = LANES.min(rect.width - sx);
            let px = lane_centres(rect.x0 + sx);
            let (x_first, x_last) = segment_span(rect.x0 + sx, lanes);
            let mut n_arr = [0i32; LANES];
            let mut t_arr = [1.0f32; LANES];
            let mut dc_arr = [[0.0f32; LANES]; 3];
            for lane in 0..lanes {
                let pix = py * inputs.width + rect.x0 + sx + lane;
                let g = &inputs.d_image[pix * 3..pix * 3 + 3];
                // A pixel without colour gradient contributes nothing: walk none of its list.
                n_arr[lane] = if g == [0.0; 3] {
                    0
                } else {
                    inputs.n_walked[pix] as i32
                };
                t_arr[lane] = inputs.final_t[pix];
                for ch in 0..3 {
                    dc_arr[ch][lane] = g[ch];
                }
            }
            let longest = n_arr.iter().copied().max().unwrap_or(0).max(0) as usize;
            if longest == 0 {
                continue;
            }
            let n_walked = _mm256_loadu_si256(n_arr.as_ptr().cast());
            let mut t_after = _mm256_loadu_ps(t_arr.as_ptr());
            let dc = dc_arr.map(|c| _mm256_loadu_ps(c.as_ptr()));
            let mut behind = inputs.background.map(|b| _mm256_set1_ps(b));
            for k in (0..longest).rev() {
                let s = &splats[k];
                if !touches(s, x_first, x_last, y) {
                    continue;
                }
                let (power, dx, dy) = falloff(s, px, y);
                let gauss = exp8(power);
                let raw_alpha = _mm256_mul_ps(_mm256_set1_ps(s.opacity), gauss);
                let alpha = _mm256_min_ps(raw_alpha, _mm256_set1_ps(ALPHA_MAX));
                let walked =
                    _mm256_castsi256_ps(_mm256_cmpgt_epi32(n_walked, _mm256_set1_epi32(k as i32)));
                let hit = _mm256_and_ps(walked, counted(s, power, alpha));
                if _mm256_movemask_ps(hit) == 0 {
                    continue;
                }
                let t_before = _mm256_div_ps(t_after, _mm256_sub_ps(one, alpha));
                let weight = _mm256_mul_ps(alpha, t_before);
                let g = &mut grads[k];
                let mut d_alpha = _mm256_setzero_ps();
                for ch in 0..3 {
                    g[5 + ch] += hsum(_mm256_and_ps(hit, _mm256_mul_ps(weight, dc[ch])));
                    let color = _mm256_set1_ps(s.color[ch]);
                    d_alpha = _mm256_fmadd_ps(_mm256_sub_ps(color, behind[ch]), dc[ch], d_alpha);
                    let blended = _mm256_fmadd_ps(
                        alpha,
                        color,
                        _mm256_mul_ps(_mm256_sub_ps(one, alpha), behind[ch]),
                    );
                    behind[ch] = _mm256_blendv_ps(behind[ch], blended, hit);
                }
                let d_alpha = _mm256_mul_ps(d_alpha, t_before);
                t_after = _mm256_blendv_ps(t_after, t_before, hit);
                // A clamped α passes no gradient to opacity or shape.
                let shaped = _mm256_and_ps(
                    hit,
                    _mm256_cmp_ps::<_CMP_LT_OQ>(raw_alpha, _mm256_set1_ps(ALPHA_MAX)),
                );
                if _mm256_movemask_ps(shaped) == 0 {
                    continue;
                }
                g[8] += hsum(_mm256_and_ps(shaped, _mm256_mul_ps(gauss, d_alpha)));
                let d_power = _mm256_and_ps(shaped, _mm256_mul_ps(alpha, d_alpha));
                // power = −½(a dx² + c dy²) − b dx dy, dx = px − mean_x
                let (a, b, c) = (
                    _mm256_set1_ps(s.a),
                    _mm256_set1_ps(s.b),
                    _mm256_set1_ps(s.c),
                );
                let gx = _mm256_fmadd_ps(a, dx, _mm256_mul_ps(b, dy));
                let gy = _mm256_fmadd_ps(b, dx, _mm256_mul_ps(c, dy));
                g[0] += hsum(_mm256_mul_ps(d_power, gx));
                g[1] += hsum(_mm256_mul_ps(d_power, gy));
                let half = _mm256_set1_ps(-0.5);
                g[2] += hsum(_mm256_mul_ps(
                    d_power,
                    _mm256_mul_ps(half, _mm256_mul_ps(dx, dx)),
                ));
                g[3] -= hsum(_mm256_mul_ps(d_power, _mm256_mul_ps(dx, dy)));
                g[4] += hsum(_mm256_mul_ps(
                    d_power,
                    _mm256_mul_ps(half, _mm256_mul_ps(dy, dy)),
                ));
            }
        }
    }
    grads
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp8_is_within_a_few_ulp_on_the_exponents_used() {
        if !available() {
            return;
        }
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x <= 0.0 {
            let xs: [f32; 8] = std::array::from_fn(|i| x - i as f32 * 1e-4);
            let mut got = [0.0f32; 8];
            // SAFETY: AVX2 and FMA checked above.
            unsafe {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn run(xs: &[f32; 8], out: &mut [f32; 8]) {
                    _mm256_storeu_ps(out.as_mut_ptr(), exp8(_mm256_loadu_ps(xs.as_ptr())));
                }
                run(&xs, &mut got);
            }
            for (g, x) in got.iter().zip(xs) {
                let want = (x.max(-87.0) as f64).exp();
                worst = worst.max(((*g as f64 - want) / want).abs());
            }
            x += 0.0137;
        }
        assert!(worst < 4e-7, "worst relative error {worst}");
    }
}
