//! `BuiltinMatcher`: a matcher that needs no weights, so HoMM always has one.
//!
//! Shi–Tomasi corners on a small image pyramid, kept spatially spread by a grid (a homography fit
//! is only as good as the area its matches cover), refined to sub-pixel by a parabola through the
//! corner response, described by 256-bit BRIEF tests on a smoothed patch — steered by the
//! intensity-centroid orientation as in ORB (`oriented`, on by default: DTU-like orbits rotate
//! the view between neighbours; forward-facing captures lose a few matches to it) — and matched
//! by mutual nearest neighbour in Hamming distance with Lowe's ratio test. Work happens on a copy
//! downscaled to `max_side`; coordinates are reported at the input resolution.

use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::matcher::{FeatureCache, Match, Matcher, MatcherError};
use crate::image::RgbImage;

/// Settings of the built-in matcher.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuiltinMatcherParams {
    /// Longest image side the detector works at (larger inputs are downscaled first).
    pub max_side: u32,
    /// Pyramid levels (each half the size of the previous one).
    pub levels: usize,
    /// Keypoints kept per image, over all levels.
    pub max_keypoints: usize,
    /// Side of the square grid cells, in working pixels, used to spread keypoints.
    pub grid_cell: u32,
    /// Lowe ratio: best distance must be below `ratio` × second best.
    pub ratio: f32,
    /// Largest accepted Hamming distance (of 256 bits).
    pub max_distance: u32,
    /// Steer the BRIEF tests by each keypoint's intensity-centroid orientation (as ORB does), so
    /// views rotated about the optical axis still match.
    pub oriented: bool,
}

impl Default for BuiltinMatcherParams {
    fn default() -> Self {
        Self {
            max_side: 640,
            levels: 2,
            max_keypoints: 2000,
            grid_cell: 24,
            ratio: 0.85,
            max_distance: 80,
            oriented: true,
        }
    }
}

/// Weight-free corner + BRIEF matcher.
#[derive(Debug)]
pub struct BuiltinMatcher {
    params: BuiltinMatcherParams,
    pattern: Vec<[(i32, i32); 2]>,
    cache: FeatureCache<Features>,
}

/// Radius of the BRIEF patch (31 × 31, as in ORB).
const PATCH_RADIUS: i32 = 15;
const DESCRIPTOR_BITS: usize = 256;
/// Smallest working image the detector accepts.
const MIN_SIDE: u32 = 2 * PATCH_RADIUS as u32 + 8;

type Descriptor = [u64; DESCRIPTOR_BITS / 64];

/// Detected keypoints of one image: positions in input pixels and their descriptors.
#[derive(Clone, Debug, Default)]
pub struct Features {
    pub points: Vec<[f32; 2]>,
    descriptors: Vec<Descriptor>,
}

impl Features {
    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

impl Default for BuiltinMatcher {
    fn default() -> Self {
        Self::new(BuiltinMatcherParams::default())
    }
}

impl BuiltinMatcher {
    pub fn new(params: BuiltinMatcherParams) -> Self {
        // A fixed seed: the test pattern is part of the descriptor's definition.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(0x5eed_b41e);
        let sigma = (2 * PATCH_RADIUS + 1) as f64 / 5.0;
        let mut draw = || loop {
            // Box–Muller; clip to the patch so every test stays inside it.
            let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
            let r = (-2.0 * u.ln()).sqrt() * sigma;
            let (x, y) = (
                (r * (std::f64::consts::TAU * v).cos()).round() as i32,
                (r * (std::f64::consts::TAU * v).sin()).round() as i32,
            );
            // Inside the disc, so rotated copies of the pattern stay inside the patch.
            if x * x + y * y <= PATCH_RADIUS * PATCH_RADIUS {
                return (x, y);
            }
        };
        let pattern = (0..DESCRIPTOR_BITS).map(|_| [draw(), draw()]).collect();
        Self {
            params,
            pattern,
            cache: FeatureCache::new(2),
        }
    }

    pub fn params(&self) -> &BuiltinMatcherParams {
        &self.params
    }

    /// Keypoints and descriptors of one image.
    pub fn detect_and_describe(&self, image: &RgbImage) -> Result<Features, MatcherError> {
        let full = Gray::from_rgb(image);
        let long_side = full.w.max(full.h) as f64;
        let scale = (self.params.max_side as f64 / long_side).min(1.0);
        let base = if scale < 1.0 {
            full.downscaled(scale)
        } else {
            full
        };
        if base.w < MIN_SIDE || base.h < MIN_SIDE {
            return Err(MatcherError::ImageTooSmall {
                width: image.width(),
                height: image.height(),
                min: MIN_SIDE,
            });
        }
        // The actual per-axis scale after rounding the working size.
        let (sx, sy) = (
            base.w as f64 / image.width() as f64,
            base.h as f64 / image.height() as f64,
        );
        let levels = self.params.levels.max(1);
        let area_weights: Vec<f64> = (0..levels).map(|l| 0.25f64.powi(l as i32)).collect();
        let total_weight: f64 = area_weights.iter().sum();
        let mut pyramid = vec![base];
        for _ in 1..levels {
            let next = pyramid[pyramid.len() - 1].halved();
            if next.w < MIN_SIDE || next.h < MIN_SIDE {
                break;
            }
            pyramid.push(next);
        }
        let per_level: Vec<Features> = pyramid
            .par_iter()
            .enumerate()
            .map(|(level, img)| {
                let budget = (self.params.max_keypoints as f64 * area_weights[level] / total_weight)
                    .round() as usize;
                let factor = (1u32 << level) as f64;
                let corners = detect_corners(img, budget, self.params.grid_cell >> level.min(3));
                let smooth = img.blurred(2.0);
                let mut features = Features::default();
                for (x, y) in corners {
                    features.descriptors.push(self.describe(&smooth, x, y));
                    // Level pixel index → continuous working coordinate → input coordinate.
                    features.points.push([
                        ((x + 0.5) * factor / sx) as f32,
                        ((y + 0.5) * factor / sy) as f32,
                    ]);
                }
                features
            })
            .collect();
        let mut out = Features::default();
        for f in per_level {
            out.points.extend(f.points);
            out.descriptors.extend(f.descriptors);
        }
        Ok(out)
    }

    fn describe(&self, smooth: &Gray, x: f64, y: f64) -> Descriptor {
        let (cx, cy) = (x.round() as i32, y.round() as i32);
        let (cos, sin) = if self.params.oriented {
            let angle = orientation(smooth, cx, cy);
            // Quantised to 12° steps like ORB, so nearby angles give identical tests.
            let step = std::f64::consts::TAU / ORIENTATION_BINS as f64;
            let angle = (angle / step).round() * step;
            (angle.cos(), angle.sin())
        } else {
            (1.0, 0.0)
        };
        let rotate = |(px, py): (i32, i32)| {
            let (px, py) = (px as f64, py as f64);
            (
                cx + (cos * px - sin * py).round() as i32,
                cy + (sin * px + cos * py).round() as i32,
            )
        };
        let mut d = [0u64; DESCRIPTOR_BITS / 64];
        for (bit, &[p1, p2]) in self.pattern.iter().enumerate() {
            let ((x1, y1), (x2, y2)) = (rotate(p1), rotate(p2));
            if smooth.at(x1, y1) < smooth.at(x2, y2) {
                d[bit / 64] |= 1 << (bit % 64);
            }
        }
        d
    }

    /// Mutual-nearest-neighbour matches between two feature sets.
    pub fn match_features(&self, a: &Features, b: &Features) -> Vec<Match> {
        if a.is_empty() || b.is_empty() {
            return Vec::new();
        }
        let forward = nearest_two(&a.descriptors, &b.descriptors);
        let backward = nearest_two(&b.descriptors, &a.descriptors);
        forward
            .iter()
            .enumerate()
            .filter_map(|(i, &(j, d1, d2))| {
                let mutual = backward[j].0 == i;
                let distinctive = (d1 as f32) < self.params.ratio * d2 as f32;
                (mutual && distinctive && d1 <= self.params.max_distance).then(|| Match {
                    a: a.points[i],
                    b: b.points[j],
                    score: 1.0 - d1 as f32 / DESCRIPTOR_BITS as f32,
                })
            })
            .collect()
    }
}

impl Matcher for BuiltinMatcher {
    fn name(&self) -> &str {
        "builtin-brief"
    }

    fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError> {
        let describe = |img: &RgbImage| self.detect_and_describe(img);
        let (fa, fb) = rayon::join(
            || self.cache.get_or_compute(a, describe),
            || self.cache.get_or_compute(b, describe),
        );
        Ok(self.match_features(&*fa?, &*fb?))
    }
}

/// Orientation quantisation of the steered descriptor.
const ORIENTATION_BINS: usize = 30;

/// Angle of the intensity centroid of the disc of radius `PATCH_RADIUS` around (cx, cy),
/// measured from the centre (Rosin's moment orientation, as in ORB).
fn orientation(img: &Gray, cx: i32, cy: i32) -> f64 {
    let (mut m10, mut m01) = (0.0f64, 0.0f64);
    let r = PATCH_RADIUS;
    for dy in -r..=r {
        let half = ((r * r - dy * dy) as f64).sqrt() as i32;
        for dx in -half..=half {
            let v = img.at(cx + dx, cy + dy) as f64;
            m10 += dx as f64 * v;
            m01 += dy as f64 * v;
        }
    }
    m01.atan2(m10)
}

/// For each query: (index of the nearest target, its distance, the second-nearest distance).
fn nearest_two(queries: &[Descriptor], targets: &[Descriptor]) -> Vec<(usize, u32, u32)> {
    queries
        .par_iter()
        .map(|q| {
            let (mut best, mut d1, mut d2) = (0usize, u32::MAX, u32::MAX);
            for (j, t) in targets.iter().enumerate() {
                let d: u32 = q.iter().zip(t).map(|(x, y)| (x ^ y).count_ones()).sum();
                if d < d1 {
                    (d2, d1, best) = (d1, d, j);
                } else if d < d2 {
                    d2 = d;
                }
            }
            (best, d1, d2)
        })
        .collect()
}

/// Shi–Tomasi corners: local maxima of the smaller structure-tensor eigenvalue, the strongest
/// few per grid cell, then the strongest `budget` overall, at sub-pixel positions.
fn detect_corners(img: &Gray, budget: usize, cell: u32) -> Vec<(f64, f64)> {
    let response = img.blurred(1.0).min_eigenvalue(1.5);
    let (w, h) = (img.w as i32, img.h as i32);
    let margin = PATCH_RADIUS + 3;
    let peak = response.data.iter().cloned().fold(0.0f32, f32::max);
    let floor = peak * 1e-3;
    let cell = cell.max(4) as i32;
    let (cols, rows) = ((w + cell - 1) / cell, (h + cell - 1) / cell);
    let mut buckets: Vec<Vec<(f32, i32, i32)>> = vec![Vec::new(); (cols * rows) as usize];
    for y in margin..h - margin {
        for x in margin..w - margin {
            let r = response.data[(y * w + x) as usize];
            if r <= floor {
                continue;
            }
            // 5×5 maximum; ties go to the first in raster order so each plateau gives one peak.
            let mut is_max = true;
            'window: for dy in -2..=2 {
                for dx in -2..=2 {
                    // In bounds: the margin is wider than the window.
                    let other = response.data[((y + dy) * w + x + dx) as usize];
                    if other > r || (other == r && (dy, dx) < (0, 0)) {
                        is_max = false;
                        break 'window;
                    }
                }
            }
            if is_max {
                buckets[((y / cell) * cols + x / cell) as usize].push((r, x, y));
            }
        }
    }
    let per_cell = (2 * budget).div_ceil(buckets.len().max(1)).max(1);
    let mut kept: Vec<(f32, i32, i32)> = Vec::new();
    for bucket in &mut buckets {
        bucket.sort_by(|p, q| q.0.total_cmp(&p.0));
        kept.extend(bucket.iter().take(per_cell));
    }
    kept.sort_by(|p, q| q.0.total_cmp(&p.0).then((p.2, p.1).cmp(&(q.2, q.1))));
    kept.truncate(budget);
    kept.iter()
        .map(|&(_, x, y)| {
            let offset = |m: f32, c: f32, p: f32| {
                let denom = m - 2.0 * c + p;
                if denom < 0.0 {
                    (0.5 * (m - p) / denom).clamp(-0.5, 0.5) as f64
                } else {
                    0.0
                }
            };
            let c = response.at(x, y);
            let ox = offset(response.at(x - 1, y), c, response.at(x + 1, y));
            let oy = offset(response.at(x, y - 1), c, response.at(x, y + 1));
            (x as f64 + ox, y as f64 + oy)
        })
        .collect()
}

/// A single-channel working image.
#[derive(Clone, Debug)]
struct Gray {
    w: u32,
    h: u32,
    data: Vec<f32>,
}

impl Gray {
    fn from_rgb(img: &RgbImage) -> Self {
        let data = img
            .pixels()
            .map(|p| 0.299 * p.0[0] + 0.587 * p.0[1] + 0.114 * p.0[2])
            .collect();
        Self {
            w: img.width(),
            h: img.height(),
            data,
        }
    }

    /// Reads with the border replicated.
    fn at(&self, x: i32, y: i32) -> f32 {
        let x = x.clamp(0, self.w as i32 - 1) as usize;
        let y = y.clamp(0, self.h as i32 - 1) as usize;
        self.data[y * self.w as usize + x]
    }

    /// Area-average downscaling by `scale` < 1: each output pixel averages the input pixels whose
    /// centres fall inside its footprint, which avoids aliasing the fine texture corners live on.
    fn downscaled(&self, scale: f64) -> Self {
        let w = ((self.w as f64 * scale).round() as u32).max(1);
        let h = ((self.h as f64 * scale).round() as u32).max(1);
        let (fx, fy) = (self.w as f64 / w as f64, self.h as f64 / h as f64);
        let span = |i: u32, f: f64, limit: u32| {
            let start = ((i as f64 * f).floor() as u32).min(limit - 1);
            let end = (((i + 1) as f64 * f).floor() as u32).clamp(start + 1, limit);
            start..end
        };
        let mut data = vec![0.0; (w * h) as usize];
        data.par_chunks_mut(w as usize)
            .enumerate()
            .for_each(|(y, row)| {
                let ys = span(y as u32, fy, self.h);
                for (x, out) in row.iter_mut().enumerate() {
                    let xs = span(x as u32, fx, self.w);
                    let mut sum = 0.0;
                    for yy in ys.clone() {
                        let line = &self.data[(yy * self.w) as usize..];
                        for xx in xs.clone() {
                            sum += line[xx as usize];
                        }
                    }
                    *out = sum / (ys.len() * xs.len()) as f32;
                }
            });
        Self { w, h, data }
    }

    fn halved(&self) -> Self {
        let (w, h) = ((self.w / 2).max(1), (self.h / 2).max(1));
        let mut data = Vec::with_capacity((w * h) as usize);
        for y in 0..h as i32 {
            for x in 0..w as i32 {
                let (x2, y2) = (2 * x, 2 * y);
                data.push(
                    0.25 * (self.at(x2, y2)
                        + self.at(x2 + 1, y2)
                        + self.at(x2, y2 + 1)
                        + self.at(x2 + 1, y2 + 1)),
                );
            }
        }
        Self { w, h, data }
    }

    /// Separable Gaussian blur.
    fn blurred(&self, sigma: f64) -> Self {
        let radius = (3.0 * sigma).ceil() as i32;
        let mut kernel: Vec<f32> = (-radius..=radius)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let sum: f32 = kernel.iter().sum();
        kernel.iter_mut().for_each(|k| *k /= sum);
        let (w, h, r) = (self.w as usize, self.h as usize, radius as usize);
        // Horizontal pass on an edge-replicated copy of each row, so the inner loop has no
        // bounds logic; vertical pass as weighted sums of whole rows, which vectorises.
        let mut horizontal = vec![0.0f32; self.data.len()];
        horizontal
            .par_chunks_mut(w)
            .zip(self.data.par_chunks(w))
            .for_each(|(out, row)| {
                let mut padded = Vec::with_capacity(w + 2 * r);
                padded.extend(std::iter::repeat_n(row[0], r));
                padded.extend_from_slice(row);
                padded.extend(std::iter::repeat_n(row[w - 1], r));
                for (x, o) in out.iter_mut().enumerate() {
                    *o = padded[x..x + 2 * r + 1]
                        .iter()
                        .zip(&kernel)
                        .map(|(v, k)| v * k)
                        .sum();
                }
            });
        let mut data = vec![0.0f32; self.data.len()];
        data.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
            for (k, wt) in kernel.iter().enumerate() {
                let yy = (y as i64 + k as i64 - radius as i64).clamp(0, h as i64 - 1) as usize;
                let src = &horizontal[yy * w..(yy + 1) * w];
                for (o, v) in out.iter_mut().zip(src) {
                    *o += wt * v;
                }
            }
        });
        Self {
            w: self.w,
            h: self.h,
            data,
        }
    }

    /// The smaller eigenvalue of the gradient structure tensor smoothed at `sigma`.
    fn min_eigenvalue(&self, sigma: f64) -> Self {
        let mut gxx = Vec::with_capacity(self.data.len());
        let mut gyy = Vec::with_capacity(self.data.len());
        let mut gxy = Vec::with_capacity(self.data.len());
        let (wu, hu) = (self.w as usize, self.h as usize);
        for y in 0..hu {
            let (up, down) = (y.saturating_sub(1), (y + 1).min(hu - 1));
            for x in 0..wu {
                let (left, right) = (x.saturating_sub(1), (x + 1).min(wu - 1));
                let gx = 0.5 * (self.data[y * wu + right] - self.data[y * wu + left]);
                let gy = 0.5 * (self.data[down * wu + x] - self.data[up * wu + x]);
                gxx.push(gx * gx);
                gyy.push(gy * gy);
                gxy.push(gx * gy);
            }
        }
        let wrap = |data| {
            Gray {
                w: self.w,
                h: self.h,
                data,
            }
            .blurred(sigma)
        };
        let (a, c, b) = (wrap(gxx), wrap(gyy), wrap(gxy));
        let data = a
            .data
            .iter()
            .zip(&c.data)
            .zip(&b.data)
            .map(|((&a, &c), &b)| 0.5 * (a + c) - (0.25 * (a - c) * (a - c) + b * b).sqrt())
            .collect();
        Self {
            w: self.w,
            h: self.h,
            data,
        }
    }
}

/// Test and benchmark inputs, shared so the matcher tests, the benchmark and other modules' tests
/// use the same pictures.
#[doc(hidden)]
pub mod testing {
    use rand::{Rng, SeedableRng};

    use crate::image::RgbImage;

    /// A richly textured test image: overlapping random rectangles and discs on a noisy ramp.
    pub fn textured(w: u32, h: u32, seed: u64) -> RgbImage {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut img = RgbImage::from_fn(w, h, |x, y| {
            let v = 0.3 + 0.2 * (x as f32 / w as f32) + 0.1 * (y as f32 / h as f32);
            ::image::Rgb([v, v * 0.9, v * 1.1])
        });
        for _ in 0..(w * h / 900) {
            let colour = [
                rng.random::<f32>(),
                rng.random::<f32>(),
                rng.random::<f32>(),
            ];
            let (cx, cy) = (rng.random_range(0..w) as i64, rng.random_range(0..h) as i64);
            let (rx, ry) = (
                rng.random_range(3..25) as i64,
                rng.random_range(3..25) as i64,
            );
            let disc = rng.random_bool(0.4);
            for y in (cy - ry).max(0)..(cy + ry).min(h as i64) {
                for x in (cx - rx).max(0)..(cx + rx).min(w as i64) {
                    let (dx, dy) = ((x - cx) as f64 / rx as f64, (y - cy) as f64 / ry as f64);
                    if !disc || dx * dx + dy * dy <= 1.0 {
                        img.put_pixel(x as u32, y as u32, ::image::Rgb(colour));
                    }
                }
            }
        }
        img
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::testing::textured;
    use super::*;
    use crate::geometry::warp::warp_rgb;
    use crate::geometry::{Homography, RansacParams, estimate_homography};
    use nalgebra::Matrix3;

    pub(crate) fn test_homography() -> Homography {
        Homography::from_matrix(Matrix3::new(
            0.97, 0.03, 14.0, -0.02, 0.99, 6.0, 6e-5, -3e-5, 1.0,
        ))
        .unwrap()
    }

    #[test]
    fn matches_fit_a_known_homography() {
        let a = textured(800, 450, 3);
        let h = test_homography();
        let (b, _) = warp_rgb(&a, &h, 800, 450);
        let matcher = BuiltinMatcher::default();
        let matches = matcher.match_pair(&a, &b).unwrap();
        assert!(matches.len() >= 200, "only {} matches", matches.len());
        let good = matches
            .iter()
            .filter(|m| {
                let (u, v) = h.apply(m.a[0] as f64, m.a[1] as f64).unwrap();
                (u - m.b[0] as f64).hypot(v - m.b[1] as f64) <= 2.0
            })
            .count();
        assert!(
            good as f64 >= 0.9 * matches.len() as f64,
            "{good} of {} within 2 px",
            matches.len()
        );
        let fit = estimate_homography(&matches, &RansacParams::default()).unwrap();
        for (x, y) in [
            (0.0, 0.0),
            (800.0, 0.0),
            (0.0, 450.0),
            (800.0, 450.0),
            (400.0, 225.0),
        ] {
            let (u, v) = fit.h.apply(x, y).unwrap();
            let (p, q) = h.apply(x, y).unwrap();
            assert!(
                (u - p).hypot(v - q) < 1.0,
                "corner ({x}, {y}) off by {}",
                (u - p).hypot(v - q)
            );
        }
    }

    #[test]
    fn oriented_descriptors_survive_in_plane_rotation() {
        let (w, h) = (640u32, 400u32);
        let a = textured(w, h, 11);
        // 25° about the image centre.
        let (c, s) = (25f64.to_radians().cos(), 25f64.to_radians().sin());
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let rot = Homography::from_matrix(Matrix3::new(
            c,
            -s,
            cx - c * cx + s * cy,
            s,
            c,
            cy - s * cx - c * cy,
            0.0,
            0.0,
            1.0,
        ))
        .unwrap();
        let (b, _) = warp_rgb(&a, &rot, w, h);
        let matches = BuiltinMatcher::default().match_pair(&a, &b).unwrap();
        let fit = estimate_homography(&matches, &RansacParams::default()).unwrap();
        assert!(
            fit.num_inliers >= 50,
            "{} inliers of {}",
            fit.num_inliers,
            matches.len()
        );
        for (x, y) in [
            (100.0, 100.0),
            (540.0, 100.0),
            (100.0, 300.0),
            (540.0, 300.0),
        ] {
            let (u, v) = fit.h.apply(x, y).unwrap();
            let (p, q) = rot.apply(x, y).unwrap();
            assert!(
                (u - p).hypot(v - q) < 1.0,
                "({x}, {y}) off by {}",
                (u - p).hypot(v - q)
            );
        }
    }

    #[test]
    fn keypoints_are_spread_over_the_image() {
        let a = textured(640, 360, 9);
        let f = BuiltinMatcher::default().detect_and_describe(&a).unwrap();
        assert!(f.len() > 500);
        // Every quarter of the image holds a fair share.
        let mut quadrants = [0usize; 4];
        for p in &f.points {
            assert!(p[0] >= 0.0 && p[1] >= 0.0 && p[0] < 640.0 && p[1] < 360.0);
            quadrants[(p[0] >= 320.0) as usize + 2 * (p[1] >= 180.0) as usize] += 1;
        }
        assert!(quadrants.iter().all(|&q| q * 8 > f.len()), "{quadrants:?}");
    }

    #[test]
    fn tiny_or_flat_images() {
        let m = BuiltinMatcher::default();
        assert!(matches!(
            m.match_pair(&RgbImage::new(20, 20), &RgbImage::new(20, 20)),
            Err(MatcherError::ImageTooSmall { .. })
        ));
        let flat = RgbImage::from_pixel(100, 80, ::image::Rgb([0.5, 0.5, 0.5]));
        assert!(m.match_pair(&flat, &flat).unwrap().is_empty());
    }
}
