//! Shape-context distance between two masks (Belongie et al.), the shape term of HoMM's anchor
//! circle cost `α(1 − IoU) + β · SC`.
//!
//! Each mask is reduced to a fixed number of boundary points; each point gets a log-polar
//! histogram of where the other points lie (radii divided by the mean pairwise distance, which
//! makes the descriptor translation- and scale-invariant); the χ² costs between the two sets'
//! histograms are matched one-to-one by the Hungarian solver and the distance is the mean matched
//! cost. With normalised histograms χ² lies in [0, 1], so the distance does too.

use serde::{Deserialize, Serialize};

use super::hungarian::solve_assignment;
use crate::image::Mask;

/// Descriptor settings; the defaults are OpenCV's `ShapeContextDistanceExtractor` ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShapeContextParams {
    /// Boundary points sampled from each mask.
    pub points: usize,
    pub angular_bins: usize,
    pub radial_bins: usize,
    /// Radii in units of the mean pairwise distance.
    pub inner_radius: f64,
    pub outer_radius: f64,
}

impl Default for ShapeContextParams {
    fn default() -> Self {
        Self {
            points: 100,
            angular_bins: 12,
            radial_bins: 4,
            inner_radius: 0.2,
            outer_radius: 2.0,
        }
    }
}

/// Mean matched χ² cost between the shape contexts of `a` and `b`, in [0, 1]. Two empty masks
/// are identical (0); an empty and a non-empty one are as different as possible (1).
pub fn shape_context_distance(a: &Mask, b: &Mask, params: &ShapeContextParams) -> f64 {
    let (pa, pb) = (boundary_points(a), boundary_points(b));
    match (pa.is_empty(), pb.is_empty()) {
        (true, true) => return 0.0,
        (true, false) | (false, true) => return 1.0,
        _ => {}
    }
    let count = params.points.max(1).min(pa.len()).min(pb.len());
    let (sa, sb) = (sample_evenly(&pa, count), sample_evenly(&pb, count));
    let (ha, hb) = (histograms(&sa, params), histograms(&sb, params));
    let bins = params.angular_bins * params.radial_bins;
    let mut costs = vec![0.0; count * count];
    for i in 0..count {
        for j in 0..count {
            costs[i * count + j] =
                chi_squared(&ha[i * bins..(i + 1) * bins], &hb[j * bins..(j + 1) * bins]);
        }
    }
    match solve_assignment(&costs, count) {
        Some((_, total)) => total / count as f64,
        None => 1.0,
    }
}

/// Boundary pixels (set pixels with an unset or outside 4-neighbour), at their centres, in
/// raster order: a stable order, so the same mask always gives the same samples.
pub fn boundary_points(mask: &Mask) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for y in 0..mask.height() as i64 {
        for x in 0..mask.width() as i64 {
            if mask.get(x, y)
                && !(mask.get(x - 1, y)
                    && mask.get(x + 1, y)
                    && mask.get(x, y - 1)
                    && mask.get(x, y + 1))
            {
                out.push([x as f64 + 0.5, y as f64 + 0.5]);
            }
        }
    }
    out
}

/// `count` points taken at evenly spaced indices of `points`.
fn sample_evenly(points: &[[f64; 2]], count: usize) -> Vec<[f64; 2]> {
    (0..count)
        .map(|i| points[i * points.len() / count])
        .collect()
}

/// Row-major `points × (angular · radial)` normalised log-polar histograms.
fn histograms(points: &[[f64; 2]], params: &ShapeContextParams) -> Vec<f64> {
    let n = points.len();
    let bins = params.angular_bins * params.radial_bins;
    let mut out = vec![0.0; n * bins];
    if n < 2 || bins == 0 {
        return out;
    }
    let dist =
        |i: usize, j: usize| (points[i][0] - points[j][0]).hypot(points[i][1] - points[j][1]);
    let mut sum = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            sum += dist(i, j);
        }
    }
    let mean = sum / (n * (n - 1) / 2) as f64;
    if mean.is_nan() || mean <= 0.0 {
        return out;
    }
    let log_inner = params.inner_radius.ln();
    let log_step = (params.outer_radius.ln() - log_inner) / params.radial_bins as f64;
    let angle_step = std::f64::consts::TAU / params.angular_bins as f64;
    for i in 0..n {
        let hist = &mut out[i * bins..(i + 1) * bins];
        for j in 0..n {
            if i == j {
                continue;
            }
            let r = dist(i, j) / mean;
            if r >= params.outer_radius {
                continue;
            }
            // Points nearer than the inner radius fall in the first ring.
            let ring = if r <= params.inner_radius {
                0
            } else {
                (((r.ln() - log_inner) / log_step) as usize).min(params.radial_bins - 1)
            };
            let theta = (points[j][1] - points[i][1])
                .atan2(points[j][0] - points[i][0])
                .rem_euclid(std::f64::consts::TAU);
            let sector = ((theta / angle_step) as usize).min(params.angular_bins - 1);
            hist[ring * params.angular_bins + sector] += 1.0;
        }
        let total: f64 = hist.iter().sum();
        if total > 0.0 {
            hist.iter_mut().for_each(|v| *v /= total);
        }
    }
    out
}

/// χ² histogram distance, ½ Σ (g − h)² / (g + h), in [0, 1] for normalised histograms.
fn chi_squared(g: &[f64], h: &[f64]) -> f64 {
    0.5 * g
        .iter()
        .zip(h)
        .filter(|(a, b)| **a + **b > 0.0)
        .map(|(a, b)| (a - b).powi(2) / (a + b))
        .sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ellipse(w: u32, h: u32, cx: f64, cy: f64, rx: f64, ry: f64) -> Mask {
        Mask::from_fn(w, h, |x, y| {
            let (dx, dy) = ((x as f64 + 0.5 - cx) / rx, (y as f64 + 0.5 - cy) / ry);
            dx * dx + dy * dy <= 1.0
        })
    }

    fn l_shape(w: u32, h: u32, x0: u32, y0: u32, s: u32) -> Mask {
        Mask::from_fn(w, h, |x, y| {
            let (u, v) = (x as i64 - x0 as i64, y as i64 - y0 as i64);
            let s = s as i64;
            (0..s).contains(&u) && (0..3 * s).contains(&v)
                || (0..3 * s).contains(&u) && (2 * s..3 * s).contains(&v)
        })
    }

    #[test]
    fn identical_masks_have_zero_distance() {
        let p = ShapeContextParams::default();
        let m = l_shape(120, 120, 20, 10, 25);
        assert!(shape_context_distance(&m, &m, &p) < 1e-12);
        assert_eq!(
            shape_context_distance(&Mask::new(9, 9), &Mask::new(9, 9), &p),
            0.0
        );
        assert_eq!(shape_context_distance(&m, &Mask::new(120, 120), &p), 1.0);
    }

    #[test]
    fn invariant_to_translation_and_scale_but_not_shape() {
        let p = ShapeContextParams::default();
        let base = ellipse(200, 200, 70.0, 80.0, 40.0, 22.0);
        let moved = ellipse(200, 200, 120.0, 110.0, 40.0, 22.0);
        let scaled = ellipse(200, 200, 100.0, 100.0, 60.0, 33.0);
        let other = l_shape(200, 200, 40, 30, 30);
        let round = ellipse(200, 200, 100.0, 100.0, 40.0, 40.0);
        let d_moved = shape_context_distance(&base, &moved, &p);
        let d_scaled = shape_context_distance(&base, &scaled, &p);
        let d_other = shape_context_distance(&base, &other, &p);
        let d_round = shape_context_distance(&base, &round, &p);
        assert!(d_moved < 0.05, "translated {d_moved}");
        assert!(d_scaled < 0.08, "scaled {d_scaled}");
        assert!(
            d_other > 3.0 * d_scaled.max(d_moved),
            "L {d_other} vs {d_scaled}/{d_moved}"
        );
        assert!(d_round > d_scaled, "circle {d_round} vs scaled {d_scaled}");
        // Symmetric up to the sampling of each boundary.
        assert!((shape_context_distance(&other, &base, &p) - d_other).abs() < 1e-9);
    }

    #[test]
    fn chi_squared_of_disjoint_histograms_is_one() {
        assert!((chi_squared(&[1.0, 0.0], &[0.0, 1.0]) - 1.0).abs() < 1e-12);
        assert_eq!(chi_squared(&[0.5, 0.5], &[0.5, 0.5]), 0.0);
    }
}
