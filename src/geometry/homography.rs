//! The `Homography` type and the normalised direct linear transform (DLT) that fits one.
//!
//! A homography maps continuous pixel coordinates of image A to image B, `x_b ~ H · (x_a, y_a, 1)`.
//! The DLT works in Hartley-normalised coordinates (centroid at the origin, mean distance √2)
//! because in raw pixel units the linear system mixes entries of size 1 and 10⁶ and its smallest
//! singular vector is then dominated by rounding.

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A projective map between the pixel planes of two images (A → B).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Homography {
    m: Matrix3<f64>,
}

/// Homogeneous coordinates with |w| below this are treated as points at infinity.
const MIN_W: f64 = 1e-12;

impl Homography {
    pub fn identity() -> Self {
        Self {
            m: Matrix3::identity(),
        }
    }

    /// Wraps a matrix, scaled so that its largest entry has magnitude 1 (a homography is only
    /// defined up to scale; a fixed scale keeps comparisons and serialisation stable).
    /// `None` when the matrix is zero or not finite.
    pub fn from_matrix(m: Matrix3<f64>) -> Option<Self> {
        let scale = m.amax();
        if !scale.is_finite() || scale == 0.0 || m.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // Keep the bottom-right entry positive when it is not ~0, so equal maps compare equal.
        let sign = if m[(2, 2)] < 0.0 { -1.0 } else { 1.0 };
        Some(Self {
            m: m * (sign / scale),
        })
    }

    /// A pure translation by (dx, dy) pixels.
    pub fn translation(dx: f64, dy: f64) -> Self {
        Self {
            m: Matrix3::new(1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0),
        }
    }

    /// Scaling of continuous pixel coordinates by (sx, sy) about the image corner (0, 0): the map
    /// from an image to a resized copy of it (pixel edges, not centres, stay aligned).
    pub fn scaling(sx: f64, sy: f64) -> Self {
        Self {
            m: Matrix3::new(sx, 0.0, 0.0, 0.0, sy, 0.0, 0.0, 0.0, 1.0),
        }
    }

    /// The 3×3 matrix (scale as stored).
    pub fn matrix(&self) -> Matrix3<f64> {
        self.m
    }

    /// Maps a point of image A to image B; `None` when it maps to infinity.
    pub fn apply(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let p = self.m * Vector3::new(x, y, 1.0);
        if p.z.abs() < MIN_W * self.m.amax() || !p.z.is_finite() {
            return None;
        }
        let (u, v) = (p.x / p.z, p.y / p.z);
        (u.is_finite() && v.is_finite()).then_some((u, v))
    }

    /// The map B → A; `None` when the matrix is singular.
    pub fn inverse(&self) -> Option<Self> {
        self.m.try_inverse().and_then(Self::from_matrix)
    }

    /// `next ∘ self`: first this map (A → B), then `next` (B → C), giving A → C.
    pub fn compose(&self, next: &Homography) -> Homography {
        Self::from_matrix(next.m * self.m).unwrap_or(Homography { m: next.m * self.m })
    }

    /// The same map expressed between resized images: if this maps A → B and image A is shown at
    /// `scale_a` times its size (B at `scale_b`), the result maps the resized A to the resized B.
    pub fn rescaled(&self, scale_a: f64, scale_b: f64) -> Homography {
        let to_a = Homography::scaling(1.0 / scale_a, 1.0 / scale_a);
        to_a.compose(self)
            .compose(&Homography::scaling(scale_b, scale_b))
    }

    /// Ratio of the smallest to the largest singular value: 0 for a map that collapses the plane
    /// onto a line or point, 1 for a similarity in normalised units.
    pub fn conditioning(&self) -> f64 {
        let sv = self.m.singular_values();
        let max = sv.max();
        if max > 0.0 { sv.min() / max } else { 0.0 }
    }
}

impl Default for Homography {
    fn default() -> Self {
        Self::identity()
    }
}

/// A similarity that moves a point set's centroid to the origin and its mean distance from it
/// to √2. `None` when all points coincide (no scale can be chosen).
pub(crate) fn hartley_normalisation(points: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let cx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let mean_dist = points
        .iter()
        .map(|p| ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if mean_dist.is_nan() || mean_dist <= 1e-12 || !mean_dist.is_finite() {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    Some(Matrix3::new(
        s,
        0.0,
        -s * cx,
        0.0,
        s,
        -s * cy,
        0.0,
        0.0,
        1.0,
    ))
}

pub(crate) fn transform_points(t: &Matrix3<f64>, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    points
        .iter()
        .map(|p| {
            // Similarities keep w = 1, so no division is needed.
            [
                t[(0, 0)] * p[0] + t[(0, 1)] * p[1] + t[(0, 2)],
                t[(1, 0)] * p[0] + t[(1, 1)] * p[1] + t[(1, 2)],
            ]
        })
        .collect()
}

/// The plain DLT on already-normalised correspondences: the right singular vector of the 2n×9
/// system with the smallest singular value. `None` with fewer than 4 pairs or non-finite input.
pub(crate) fn dlt_normalised(a: &[[f64; 2]], b: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = a.len().min(b.len());
    if n < 4 {
        return None;
    }
    // At least 9 rows so the SVD returns the full 9×9 right factor (4 points give only 8
    // equations; the zero row adds nothing to the system).
    let rows = (2 * n).max(9);
    let mut sys = DMatrix::<f64>::zeros(rows, 9);
    for i in 0..n {
        let ([x, y], [u, v]) = (a[i], b[i]);
        let r = 2 * i;
        sys.row_mut(r)
            .copy_from_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]);
        sys.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
    }
    if sys.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let svd = sys.svd(false, true);
    let v_t = svd.v_t?;
    let (mut best, mut best_sv) = (0usize, f64::INFINITY);
    for (i, &s) in svd.singular_values.iter().enumerate() {
        if s < best_sv {
            best_sv = s;
            best = i;
        }
    }
    let h = v_t.row(best);
    Some(Matrix3::new(
        h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8],
    ))
}

/// Fits a homography to point pairs `a[i] → b[i]` by the normalised DLT (least squares in the
/// algebraic error). `None` with fewer than 4 pairs, coincident points, or no finite solution;
/// callers that need to know *why* use `ransac::estimate_homography`.
pub fn fit_homography_dlt(a: &[[f64; 2]], b: &[[f64; 2]]) -> Option<Homography> {
    if a.len() != b.len() || a.len() < 4 {
        return None;
    }
    let ta = hartley_normalisation(a)?;
    let tb = hartley_normalisation(b)?;
    let hn = dlt_normalised(&transform_points(&ta, a), &transform_points(&tb, b))?;
    let tb_inv = tb.try_inverse()?;
    Homography::from_matrix(tb_inv * hn * ta)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn example() -> Homography {
        Homography::from_matrix(Matrix3::new(
            1.05, 0.08, 12.0, -0.04, 0.97, -7.5, 2e-4, -1e-4, 1.0,
        ))
        .unwrap()
    }

    #[test]
    fn apply_inverse_and_compose() {
        let h = example();
        let inv = h.inverse().unwrap();
        let (u, v) = h.apply(100.5, 40.5).unwrap();
        let (x, y) = inv.apply(u, v).unwrap();
        assert!((x - 100.5).abs() < 1e-9 && (y - 40.5).abs() < 1e-9);
        let t = Homography::translation(3.0, -2.0);
        let (p, q) = h.compose(&t).apply(10.0, 20.0).unwrap();
        let (p0, q0) = h.apply(10.0, 20.0).unwrap();
        assert!((p - (p0 + 3.0)).abs() < 1e-9 && (q - (q0 - 2.0)).abs() < 1e-9);
        assert!(
            h.compose(&inv)
                .matrix()
                .relative_eq(&Matrix3::identity(), 1e-9, 1e-9)
        );
    }

    #[test]
    fn points_at_infinity_give_none() {
        let h = Homography::from_matrix(Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0))
            .unwrap();
        assert_eq!(h.apply(0.0, 5.0), None);
        assert!(h.apply(2.0, 5.0).is_some());
    }

    #[test]
    fn rescaled_maps_resized_images() {
        let h = example();
        let small = h.rescaled(0.5, 0.25);
        let (u, v) = h.apply(200.0, 100.0).unwrap();
        let (us, vs) = small.apply(100.0, 50.0).unwrap();
        assert!((us - u * 0.25).abs() < 1e-9 && (vs - v * 0.25).abs() < 1e-9);
    }

    #[test]
    fn dlt_recovers_known_homography_from_exact_points() {
        let h = example();
        let a: Vec<[f64; 2]> = (0..12)
            .map(|i| [(i * i * 37 % 300) as f64 + 0.5, (i * 53 % 200) as f64 + 0.5])
            .collect();
        let b: Vec<[f64; 2]> = a
            .iter()
            .map(|p| {
                let (u, v) = h.apply(p[0], p[1]).unwrap();
                [u, v]
            })
            .collect();
        let fit = fit_homography_dlt(&a, &b).unwrap();
        assert!(
            fit.matrix().relative_eq(&h.matrix(), 1e-9, 1e-9),
            "{fit:?} vs {h:?}"
        );
        // The minimal case: exactly four points in general position.
        let fit4 = fit_homography_dlt(&a[..4], &b[..4]).unwrap();
        for p in &a {
            let (u, v) = fit4.apply(p[0], p[1]).unwrap();
            let (u0, v0) = h.apply(p[0], p[1]).unwrap();
            assert!((u - u0).hypot(v - v0) < 1e-6);
        }
        assert!(fit_homography_dlt(&a[..3], &b[..3]).is_none());
    }
}
