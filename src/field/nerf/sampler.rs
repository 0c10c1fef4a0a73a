//! Rays and the samples along them, all on the host: nothing here needs a gradient.
//!
//! - [`SceneNorm`]: nerfstudio's dataparser transform (orientation "up", centre "poses", auto
//!   scale), so the cameras sit in [−1, 1]³ and the L∞ contraction's unit cube is where they are.
//! - [`contract`]: mip-NeRF 360's contraction with the L∞ norm, `x` inside the unit cube and
//!   `(2 − 1/‖x‖∞) x/‖x‖∞` outside, so all of space lies in [−2, 2]³; the hash grid sees
//!   `(contract(x) + 2) / 4 ∈ [0, 1]³`.
//! - [`Bins`]: per-ray interval edges, in nerfstudio's "spacing" coordinate `s` and in
//!   euclidean distance `t`. The initial samples are uniform in `s` under the lin-disp spacing
//!   (`s = t/2` for `t < 1`, `1 − 1/(2t)` beyond: linear near the cameras, uniform in
//!   disparity far away), with one jitter per ray in training; later ones are drawn from the
//!   previous level's (annealed, padded) weights by inverse-CDF sampling ([`pdf_resample`]),
//!   as nerfstudio's `PDFSampler` with `single_jitter` and without the original bins.

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::scene::{Camera, Pose};

/// Where the normalised frame is centred (config `nerf.center`), as nerfstudio's
/// `auto_orient_and_center_poses` offers: `poses`, the cameras' mean position (right for
/// forward-facing captures and for cameras all around the object); `focus`, the point nearest
/// every optical axis (for cameras on one side of an object, such as DTU's cap, where the
/// cameras' mean lies far from the object and leaves it near the edge of the contraction).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Center {
    #[default]
    Poses,
    Focus,
}

/// The point nearest every camera's optical axis (least squares), `None` when the axes are
/// too close to parallel to fix one (a forward-facing capture).
pub fn focus_point(poses: &[Pose]) -> Option<Vector3<f64>> {
    let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
    for p in poses {
        // OpenCV axes: the camera looks along +z.
        let d = p.rotation.column(2).normalize();
        let m = Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * p.translation;
    }
    let eig = a.symmetric_eigen();
    let (lo, hi) = eig
        .eigenvalues
        .iter()
        .fold((f64::MAX, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    // Near-parallel axes leave the system nearly singular along their direction.
    if poses.len() < 2 || hi <= 0.0 || lo < 0.02 * hi {
        return None;
    }
    a.try_inverse().map(|inv| inv * b)
}

/// World → normalised space: `x_n = scale · R (x − center)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneNorm {
    /// Row-major 3×3 rotation.
    pub rotation: [f64; 9],
    pub center: [f64; 3],
    pub scale: f64,
}

impl SceneNorm {
    /// nerfstudio's `auto_orient_and_center_poses(method="up", center="poses")` followed by
    /// `auto_scale_poses`: the mean camera up vector becomes +z, the mean camera position the
    /// origin, and the largest absolute coordinate of a camera position 1.
    pub fn from_poses(poses: &[Pose]) -> Self {
        Self::centred(poses, Center::Poses)
    }

    /// [`SceneNorm::from_poses`] with the origin at `center`'s point; `focus` falls back to the
    /// cameras' mean (with a warning) when the axes fix no point.
    pub fn centred(poses: &[Pose], center: Center) -> Self {
        let n = poses.len().max(1) as f64;
        let mean = poses
            .iter()
            .fold(Vector3::zeros(), |a, p| a + p.translation)
            / n;
        let center = match center {
            Center::Poses => mean,
            Center::Focus => focus_point(poses).unwrap_or_else(|| {
                tracing::warn!(
                    "nerf.center = \"focus\": the optical axes are nearly parallel and meet at no \
                     point; centring on the cameras' mean"
                );
                mean
            }),
        };
        // OpenCV axes: the camera's up is −y.
        let up = poses
            .iter()
            .fold(Vector3::zeros(), |a, p| a - p.rotation.column(1));
        let rotation = if up.norm() > 1e-9 {
            rotation_between(&up.normalize(), &Vector3::z())
        } else {
            Matrix3::identity()
        };
        let max = poses
            .iter()
            .map(|p| (rotation * (p.translation - center)).amax())
            .fold(0.0, f64::max);
        let scale = if max > 1e-9 { 1.0 / max } else { 1.0 };
        let mut r = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                r[i * 3 + j] = rotation[(i, j)];
            }
        }
        Self {
            rotation: r,
            center: [center.x, center.y, center.z],
            scale,
        }
    }

    fn matrix(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.rotation)
    }

    /// The ray through continuous pixel `(u, v)` in normalised space: origin and unit direction.
    pub fn ray(&self, camera: &Camera, pose: &Pose, u: f64, v: f64) -> ([f32; 3], [f32; 3]) {
        let r = self.matrix();
        let c = Vector3::from(self.center);
        let o = (r * (pose.translation - c)) * self.scale;
        let d = (r * camera.ray_direction(pose, u, v)).normalize();
        (
            [o.x as f32, o.y as f32, o.z as f32],
            [d.x as f32, d.y as f32, d.z as f32],
        )
    }
}

/// The rotation taking unit vector `a` onto unit vector `b` (Rodrigues; a half turn about an
/// axis orthogonal to `a` when they are opposite).
fn rotation_between(a: &Vector3<f64>, b: &Vector3<f64>) -> Matrix3<f64> {
    let v = a.cross(b);
    let c = a.dot(b);
    if c < -1.0 + 1e-9 {
        let axis = if a.x.abs() < 0.9 {
            a.cross(&Vector3::x())
        } else {
            a.cross(&Vector3::y())
        }
        .normalize();
        return 2.0 * axis * axis.transpose() - Matrix3::identity();
    }
    let k = Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0);
    Matrix3::identity() + k + k * k / (1.0 + c)
}

/// L∞ scene contraction into [−2, 2]³.
#[inline]
pub fn contract(x: [f32; 3]) -> [f32; 3] {
    let m = x[0].abs().max(x[1].abs()).max(x[2].abs());
    if m <= 1.0 {
        x
    } else {
        let k = (2.0 - 1.0 / m) / m;
        x.map(|v| v * k)
    }
}

/// A point's coordinates for the hash grid: contracted, then mapped to the unit cube.
#[inline]
pub fn grid_coords(x: [f32; 3]) -> [f32; 3] {
    contract(x).map(|v| (v + 2.0) / 4.0)
}

/// nerfstudio's lin-disp spacing function and its inverse.
#[inline]
fn spacing(t: f32) -> f32 {
    if t < 1.0 {
        t / 2.0
    } else {
        1.0 - 1.0 / (2.0 * t)
    }
}
#[inline]
fn spacing_inv(s: f32) -> f32 {
    if s < 0.5 {
        2.0 * s
    } else {
        1.0 / (2.0 - 2.0 * s).max(1e-12)
    }
}

/// Interval edges of `rays` rays with `n` intervals each (`n + 1` edges per ray), in the
/// normalised spacing coordinate `s ∈ [0, 1]` and in euclidean distance `t`.
#[derive(Clone, Debug, PartialEq)]
pub struct Bins {
    pub rays: usize,
    pub n: usize,
    pub s: Vec<f32>,
    pub t: Vec<f32>,
}

/// Maps a spacing `u ∈ [0,1]` between near and far to euclidean distance.
#[inline]
fn to_euclid(u: f32, near: f32, far: f32) -> f32 {
    let (sn, sf) = (spacing(near), spacing(far));
    spacing_inv(u * sf + (1.0 - u) * sn).clamp(near, far)
}

impl Bins {
    /// `n` intervals uniform in spacing between `near` and `far`; with `rng`, each ray's edges
    /// are shifted by one shared random fraction inside their half-intervals (single jitter).
    pub fn uniform<R: rand::RngCore + ?Sized>(
        rays: usize,
        n: usize,
        near: f32,
        far: f32,
        rng: Option<&mut R>,
    ) -> Self {
        let mut s = Vec::with_capacity(rays * (n + 1));
        let base: Vec<f32> = (0..=n).map(|i| i as f32 / n as f32).collect();
        let Some(rng) = rng else {
            // Not jittered: the edges themselves.
            for _ in 0..rays {
                s.extend_from_slice(&base);
            }
            let t = s.iter().map(|&u| to_euclid(u, near, far)).collect();
            return Self { rays, n, s, t };
        };
        let jitters: Vec<f32> = (0..rays).map(|_| rng.random::<f32>()).collect();
        for &j in &jitters {
            for i in 0..=n {
                // nerfstudio: lower = [b0, centres], upper = [centres, b_n]; edge = lo + (hi − lo)·j.
                let lo = if i == 0 {
                    base[0]
                } else {
                    0.5 * (base[i - 1] + base[i])
                };
                let hi = if i == n {
                    base[n]
                } else {
                    0.5 * (base[i] + base[i + 1])
                };
                s.push(lo + (hi - lo) * j);
            }
        }
        let t = s.iter().map(|&u| to_euclid(u, near, far)).collect();
        Self { rays, n, s, t }
    }

    /// Sample positions (interval midpoints in `t`) for the grid, `[rays · n, 3]`, from
    /// per-ray origins and unit directions.
    pub fn grid_positions(&self, origins: &[[f32; 3]], dirs: &[[f32; 3]]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.rays * self.n * 3);
        for r in 0..self.rays {
            let t = &self.t[r * (self.n + 1)..(r + 1) * (self.n + 1)];
            let (o, d) = (origins[r], dirs[r]);
            for i in 0..self.n {
                let m = 0.5 * (t[i] + t[i + 1]);
                out.extend(grid_coords([
                    o[0] + d[0] * m,
                    o[1] + d[1] * m,
                    o[2] + d[2] * m,
                ]));
            }
        }
        out
    }

    /// Interval lengths in `t`, `[rays · n]`.
    pub fn deltas(&self) -> Vec<f32> {
        self.widths(&self.t)
    }

    /// Interval midpoints and lengths in `s`, `[rays · n]` each (the distortion loss's units).
    pub fn s_mid_and_width(&self) -> (Vec<f32>, Vec<f32>) {
        let mut mid = Vec::with_capacity(self.rays * self.n);
        for r in 0..self.rays {
            let s = &self.s[r * (self.n + 1)..(r + 1) * (self.n + 1)];
            mid.extend(s.windows(2).map(|w| 0.5 * (w[0] + w[1])));
        }
        (mid, self.widths(&self.s))
    }

    fn widths(&self, e: &[f32]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.rays * self.n);
        for r in 0..self.rays {
            let e = &e[r * (self.n + 1)..(r + 1) * (self.n + 1)];
            out.extend(e.windows(2).map(|w| w[1] - w[0]));
        }
        out
    }
}

/// nerfstudio's `PDFSampler`: `n_new` intervals drawn from `weights` (`[rays · bins.n]`,
/// raised to `anneal`, padded by `padding`), by inverse CDF over `bins.s`; stratified with one
/// jitter per ray when `rng` is given, else at the centres of `n_new + 1` equal CDF strata.
#[allow(clippy::too_many_arguments)]
pub fn pdf_resample<R: rand::RngCore + ?Sized>(
    bins: &Bins,
    weights: &[f32],
    n_new: usize,
    anneal: f32,
    padding: f32,
    near: f32,
    far: f32,
    mut rng: Option<&mut R>,
) -> Bins {
    let n = bins.n;
    let edges = n_new + 1;
    let mut s_out = Vec::with_capacity(bins.rays * edges);
    let mut cdf = vec![0.0f32; n + 1];
    for r in 0..bins.rays {
        let w = &weights[r * n..(r + 1) * n];
        let s = &bins.s[r * (n + 1)..(r + 1) * (n + 1)];
        let mut sum = 0.0f32;
        let pw: Vec<f32> = w
            .iter()
            .map(|&x| {
                let v = if x.is_finite() { x.max(0.0) } else { 0.0 };
                let v = v.powf(anneal) + padding;
                sum += v;
                v
            })
            .collect();
        let extra = (1e-5 - sum).max(0.0) / n as f32;
        let total = sum + extra * n as f32;
        cdf[0] = 0.0;
        let mut acc = 0.0;
        for i in 0..n {
            acc += (pw[i] + extra) / total;
            cdf[i + 1] = acc.min(1.0);
        }
        let jitter = match rng.as_mut() {
            Some(rng) => rng.random::<f32>() / edges as f32,
            None => 0.5 / edges as f32,
        };
        for k in 0..edges {
            let u = k as f32 / edges as f32 + jitter;
            // searchsorted(cdf, u, right=True): first index with cdf > u.
            let above = cdf.partition_point(|&c| c <= u).min(n);
            let below = above.saturating_sub(1);
            let (c0, c1) = (cdf[below], cdf[above]);
            let (b0, b1) = (s[below], s[above]);
            let f = if c1 - c0 > 0.0 {
                ((u - c0) / (c1 - c0)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            s_out.push(b0 + f * (b1 - b0));
        }
        // Inverse-CDF samples are sorted already; guard rounding.
        let row = &mut s_out[r * edges..];
        for i in 1..row.len() {
            if row[i] < row[i - 1] {
                row[i] = row[i - 1];
            }
        }
    }
    let t = s_out.iter().map(|&u| to_euclid(u, near, far)).collect();
    Bins {
        rays: bins.rays,
        n: n_new,
        s: s_out,
        t,
    }
}

/// nerfacto's proposal-weight annealing exponent at `step`: `bias(min(step/N, 1), slope)` with
/// `bias(x, b) = b·x / ((b − 1)·x + 1)`.
pub fn anneal(step: u64, slope: f32, steps: u64) -> f32 {
    let x = if steps == 0 {
        1.0
    } else {
        (step as f32 / steps as f32).clamp(0.0, 1.0)
    };
    slope * x / ((slope - 1.0) * x + 1.0)
}

/// nerfacto's proposal update schedule at `step`: `clip(interp(step, [0, warmup], [0, every]),
/// 1, every)`. The proposal networks get gradients on a step when the steps since their last
/// update exceed it, and on each of the first 10 steps.
pub fn update_interval(step: u64, warmup: u64, every: u64) -> f64 {
    let every = every.max(1) as f64;
    if warmup == 0 {
        return every;
    }
    (step as f64 / warmup as f64 * every).clamp(1.0, every)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use rand::SeedableRng;

    /// Cameras on a cap looking at one point: `focus` finds that point and puts it at the origin
    /// (where `poses` leaves it near the contraction's edge); parallel axes fix no point.
    #[test]
    fn focus_centres_the_point_the_cameras_look_at() {
        let target = Point3::new(1.0, -2.0, 6.0);
        let poses: Vec<Pose> = (0..8)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 8.0;
                let eye = Point3::new(1.0 + 3.0 * a.cos(), -6.0, 6.0 + 3.0 * a.sin());
                Pose::look_at(eye, target, Vector3::new(0.0, -1.0, 0.0))
            })
            .collect();
        let focus = focus_point(&poses).expect("the axes meet");
        assert!((focus - target.coords).norm() < 1e-6, "{focus:?}");
        let at = |norm: &SceneNorm| {
            let x = norm.scale * (norm.matrix() * (target.coords - Vector3::from(norm.center)));
            x.amax()
        };
        assert!(at(&SceneNorm::centred(&poses, Center::Focus)) < 1e-6);
        assert!(at(&SceneNorm::centred(&poses, Center::Poses)) > 0.9);

        let parallel: Vec<Pose> = (0..5)
            .map(|i| {
                let eye = Point3::new(i as f64, 0.0, 0.0);
                Pose::look_at(eye, eye + Vector3::z(), Vector3::new(0.0, -1.0, 0.0))
            })
            .collect();
        assert!(focus_point(&parallel).is_none());
        assert_eq!(
            SceneNorm::centred(&parallel, Center::Focus),
            SceneNorm::from_poses(&parallel)
        );
    }

    #[test]
    fn contraction_keeps_the_unit_cube_and_bounds_space() {
        assert_eq!(contract([0.3, -0.9, 0.5]), [0.3, -0.9, 0.5]);
        let c = contract([4.0, 1.0, -2.0]);
        assert!((c[0] - 1.75).abs() < 1e-6 && (c[1] - 0.4375).abs() < 1e-6);
        let far = contract([1e6, 3.0, 0.0]);
        assert!(far[0] < 2.0 && far[0] > 1.999);
        let g = grid_coords([1e9, -1e9, 0.0]);
        assert!(g.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn normalisation_centres_orients_and_scales_the_cameras() {
        let poses: Vec<Pose> = (0..5)
            .map(|i| {
                let eye = Point3::new(10.0 + i as f64, 5.0, 3.0 * i as f64);
                Pose::look_at(
                    eye,
                    Point3::new(12.0, 5.0, 20.0),
                    Vector3::new(0.0, -1.0, 0.0),
                )
            })
            .collect();
        let norm = SceneNorm::from_poses(&poses);
        let cam = Camera::pinhole(1, 8, 8, 8.0, 8.0, 4.0, 4.0);
        let mut max = 0.0f32;
        let mut mean = [0.0f32; 3];
        for p in &poses {
            let (o, d) = norm.ray(&cam, p, 4.0, 0.0);
            max = max.max(o.iter().fold(0.0, |m, v| m.max(v.abs())));
            (0..3).for_each(|k| mean[k] += o[k] / 5.0);
            assert!((d.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-5);
            // A ray through the top edge's centre points "up" (+z) in normalised space.
            let (_, centre) = norm.ray(&cam, p, 4.0, 4.0);
            assert!(d[2] > centre[2]);
        }
        assert!((max - 1.0).abs() < 1e-5);
        assert!(mean.iter().all(|v| v.abs() < 1e-5));
    }

    #[test]
    fn uniform_bins_span_near_to_far_in_lin_disp_spacing() {
        let b = Bins::uniform::<rand_pcg::Pcg64>(2, 8, 0.05, 1000.0, None);
        assert_eq!(b.t.len(), 18);
        assert!((b.t[0] - 0.05).abs() < 1e-6 && (b.t[8] - 1000.0).abs() < 0.5);
        assert!(b.t.windows(2).take(8).all(|w| w[1] > w[0]));
        // Half of the spacing range is t < 1.
        let inside = b.t[..9].iter().filter(|&&t| t < 1.0).count();
        assert!((4..=6).contains(&inside), "{:?}", &b.t[..9]);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
        let j = Bins::uniform(2, 8, 0.05, 1000.0, Some(&mut rng));
        assert_ne!(j.s[..9], j.s[9..18]);
        // Jittered edges stay inside their half-intervals around the unjittered ones.
        assert!(
            j.s.iter()
                .zip(&b.s)
                .all(|(a, e)| (a - e).abs() <= 1.0 / 16.0 + 1e-6)
        );
    }

    #[test]
    fn pdf_resampling_follows_the_weights() {
        let bins = Bins::uniform::<rand_pcg::Pcg64>(1, 10, 0.05, 1000.0, None);
        let mut w = vec![0.0; 10];
        w[6] = 1.0;
        let r = pdf_resample::<rand_pcg::Pcg64>(&bins, &w, 32, 1.0, 0.0, 0.05, 1000.0, None);
        let (lo, hi) = (bins.s[6], bins.s[7]);
        let inside =
            r.s.iter()
                .filter(|&&s| s >= lo - 1e-6 && s <= hi + 1e-6)
                .count();
        assert!(inside >= 31, "{inside} of 33 edges in the weighted bin");
        assert!(r.s.windows(2).all(|p| p[1] >= p[0]));
        // Zero weights: padding makes it uniform over the ray rather than undefined.
        let u =
            pdf_resample::<rand_pcg::Pcg64>(&bins, &[0.0; 10], 9, 1.0, 0.01, 0.05, 1000.0, None);
        assert!(u.s.iter().all(|s| s.is_finite()));
        assert!(u.s[9] - u.s[0] > 0.8);
    }

    #[test]
    fn schedules_match_nerfacto() {
        assert_eq!(anneal(0, 10.0, 1000), 0.0);
        assert!((anneal(1000, 10.0, 1000) - 1.0).abs() < 1e-6);
        assert!((anneal(100, 10.0, 1000) - 1.0 / 1.9).abs() < 1e-5);
        assert_eq!(update_interval(0, 5000, 5), 1.0);
        assert_eq!(update_interval(2500, 5000, 5), 2.5);
        assert_eq!(update_interval(9000, 5000, 5), 5.0);
    }
}
