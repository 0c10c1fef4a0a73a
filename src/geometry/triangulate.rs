//! Triangulation of a point seen in several posed pinhole views.
//!
//! Linear (DLT) triangulation in normalised image coordinates gives a start that is good when
//! the views see the point from different enough directions; a few damped Gauss–Newton steps
//! then minimise the reprojection error in pixels, the quantity the checks (and COLMAP's
//! mapper) are stated in. A point is kept only if it lies in front of every observing camera,
//! reprojects within a pixel threshold in every view, and the rays from the camera centres
//! meet at a large enough angle (points triangulated from nearly parallel rays have depth
//! errors far larger than their reprojection errors show).
//!
//! Distortion is not modelled: the trainer renders pinhole cameras, and the views handed in
//! are the ones it trains on.

use nalgebra::{Matrix3, Matrix4, Point3, SVD, Vector2, Vector3};

use crate::scene::{Camera, Pose};

/// One observation: the view's camera and pose, and a pixel (continuous coordinates).
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    pub camera: &'a Camera,
    pub pose: &'a Pose,
    pub pixel: [f64; 2],
}

/// Acceptance thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangulationChecks {
    /// Largest reprojection error allowed in any observing view, pixels.
    pub max_reprojection_px: f64,
    /// Smallest angle between two observing rays, degrees (the largest pair counts).
    pub min_parallax_deg: f64,
}

/// Why a track was not triangulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Rejection {
    /// Fewer than two observations, or the linear system is singular.
    Degenerate,
    /// Behind a camera (or at infinity: w ≈ 0 in the homogeneous solution).
    Cheirality,
    /// Reprojects too far from an observation.
    Reprojection,
    /// Rays too close to parallel.
    Parallax,
}

/// A triangulated point and its quality.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangulated {
    pub point: Point3<f64>,
    /// Mean reprojection error over the observations, pixels.
    pub mean_error_px: f64,
    /// Largest angle between two observing rays, degrees.
    pub parallax_deg: f64,
}

/// World-to-camera rotation and translation of a camera-to-world pose.
fn world_to_camera(pose: &Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let r = pose.rotation.transpose();
    (r, -(r * pose.translation))
}

/// Linear triangulation: the null vector of the stacked `x·P₃ − P₁`, `y·P₃ − P₂` rows with
/// P = [R | t] in normalised coordinates (each row scaled to unit norm for conditioning).
pub fn triangulate_linear(obs: &[Observation<'_>]) -> Result<Point3<f64>, Rejection> {
    if obs.len() < 2 {
        return Err(Rejection::Degenerate);
    }
    // The normal equations AᵀA (4×4) have the same null vector as A and keep this O(N).
    let mut ata = Matrix4::<f64>::zeros();
    for o in obs {
        let dir = o.camera.unproject_pinhole(o.pixel[0], o.pixel[1]);
        let (r, t) = world_to_camera(o.pose);
        let row = |k: usize| nalgebra::RowVector4::new(r[(k, 0)], r[(k, 1)], r[(k, 2)], t[k]);
        for (coord, k) in [(dir.x, 0), (dir.y, 1)] {
            let a = row(2) * coord - row(k);
            let norm = a.norm();
            if norm > 1e-15 {
                let a = a / norm;
                ata += a.transpose() * a;
            }
        }
    }
    let svd = SVD::new(ata, false, true);
    let v_t = svd.v_t.ok_or(Rejection::Degenerate)?;
    let (min_index, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .ok_or(Rejection::Degenerate)?;
    let x = v_t.row(min_index);
    if x[3].abs() < 1e-12 {
        return Err(Rejection::Cheirality);
    }
    let p = Point3::new(x[0] / x[3], x[1] / x[3], x[2] / x[3]);
    if p.coords.iter().all(|v| v.is_finite()) {
        Ok(p)
    } else {
        Err(Rejection::Degenerate)
    }
}

/// Pixel residual of `p` in one view, or `None` behind the camera.
fn residual(o: &Observation<'_>, p: &Point3<f64>) -> Option<Vector2<f64>> {
    let c = o.pose.world_to_camera(p);
    let (u, v) = o.camera.project_pinhole(&c)?;
    Some(Vector2::new(u - o.pixel[0], v - o.pixel[1]))
}

fn total_squared_error(obs: &[Observation<'_>], p: &Point3<f64>) -> Option<f64> {
    obs.iter()
        .map(|o| residual(o, p).map(|r| r.norm_squared()))
        .sum()
}

/// Levenberg–Marquardt on the summed squared pixel error, from `start`.
pub fn refine(obs: &[Observation<'_>], start: Point3<f64>, iterations: usize) -> Point3<f64> {
    let mut p = start;
    let Some(mut cost) = total_squared_error(obs, &p) else {
        return p;
    };
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let mut jtj = Matrix3::<f64>::zeros();
        let mut jtr = Vector3::<f64>::zeros();
        for o in obs {
            let (r_wc, _) = world_to_camera(o.pose);
            let c = o.pose.world_to_camera(&p);
            if c.z <= 1e-12 {
                return p;
            }
            let (fx, fy) = (o.camera.fx(), o.camera.fy());
            let inv_z = 1.0 / c.z;
            // d(u, v)/d(camera point), then through the rotation to world coordinates.
            let d_cam = nalgebra::Matrix2x3::new(
                fx * inv_z,
                0.0,
                -fx * c.x * inv_z * inv_z,
                0.0,
                fy * inv_z,
                -fy * c.y * inv_z * inv_z,
            );
            let j = d_cam * r_wc;
            let u = fx * c.x * inv_z + o.camera.cx() - o.pixel[0];
            let v = fy * c.y * inv_z + o.camera.cy() - o.pixel[1];
            let r = Vector2::new(u, v);
            jtj += j.transpose() * j;
            jtr += j.transpose() * r;
        }
        let mut damped = jtj;
        for k in 0..3 {
            damped[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
        }
        let Some(step) = damped.lu().solve(&(-jtr)) else {
            break;
        };
        let candidate = p + step;
        match total_squared_error(obs, &candidate) {
            Some(c) if c < cost => {
                let small = step.norm() <= 1e-10 * (1.0 + p.coords.norm());
                p = candidate;
                cost = c;
                lambda = (lambda * 0.3).max(1e-9);
                if small {
                    break;
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e8 {
                    break;
                }
            }
        }
    }
    p
}

/// The largest angle between two observing rays, degrees.
pub fn parallax_deg(obs: &[Observation<'_>], p: &Point3<f64>) -> f64 {
    let rays: Vec<Vector3<f64>> = obs
        .iter()
        .filter_map(|o| (p - o.pose.center()).try_normalize(1e-15))
        .collect();
    let mut best = 0.0f64;
    for i in 0..rays.len() {
        for j in i + 1..rays.len() {
            let cos = rays[i].dot(&rays[j]).clamp(-1.0, 1.0);
            best = best.max(cos.acos().to_degrees());
        }
    }
    best
}

/// Triangulates and checks one track.
pub fn triangulate(
    obs: &[Observation<'_>],
    checks: &TriangulationChecks,
) -> Result<Triangulated, Rejection> {
    let start = triangulate_linear(obs)?;
    if obs.iter().any(|o| o.pose.world_to_camera(&start).z <= 0.0) {
        return Err(Rejection::Cheirality);
    }
    let point = refine(obs, start, 10);
    let mut sum = 0.0;
    for o in obs {
        let r = residual(o, &point).ok_or(Rejection::Cheirality)?.norm();
        if !r.is_finite() || r > checks.max_reprojection_px {
            return Err(Rejection::Reprojection);
        }
        sum += r;
    }
    let parallax = parallax_deg(obs, &point);
    if parallax < checks.min_parallax_deg {
        return Err(Rejection::Parallax);
    }
    Ok(Triangulated {
        point,
        mean_error_px: sum / obs.len() as f64,
        parallax_deg: parallax,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn rig(n: usize, spread: f64) -> (Camera, Vec<Pose>) {
        let camera = Camera::pinhole(1, 640, 480, 500.0, 500.0, 320.0, 240.0);
        let poses = (0..n)
            .map(|i| {
                let x = spread * (i as f64 - (n as f64 - 1.0) / 2.0);
                Pose::look_at(
                    Point3::new(x, 0.2 * i as f64, -6.0),
                    Point3::new(0.0, 0.0, 0.0),
                    Vector3::new(0.0, -1.0, 0.0),
                )
            })
            .collect();
        (camera, poses)
    }

    fn project(camera: &Camera, pose: &Pose, p: &Point3<f64>) -> [f64; 2] {
        let (u, v) = camera.project_pinhole(&pose.world_to_camera(p)).unwrap();
        [u, v]
    }

    const CHECKS: TriangulationChecks = TriangulationChecks {
        max_reprojection_px: 2.0,
        min_parallax_deg: 1.0,
    };

    #[test]
    fn exact_observations_give_the_point_back() {
        let (camera, poses) = rig(4, 1.0);
        let truth = Point3::new(0.3, -0.4, 1.2);
        let obs: Vec<Observation> = poses
            .iter()
            .map(|pose| Observation {
                camera: &camera,
                pose,
                pixel: project(&camera, pose, &truth),
            })
            .collect();
        let t = triangulate(&obs, &CHECKS).unwrap();
        assert!((t.point - truth).norm() < 1e-8, "{:?}", t.point);
        assert!(t.mean_error_px < 1e-6);
        assert!(t.parallax_deg > 10.0);
    }

    #[test]
    fn refinement_lowers_the_pixel_error_of_the_linear_start_under_noise() {
        let (camera, poses) = rig(5, 0.8);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let (mut linear_err, mut refined_err, mut linear_px, mut refined_px) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..50 {
            let truth = Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let obs: Vec<Observation> = poses
                .iter()
                .map(|pose| {
                    let [u, v] = project(&camera, pose, &truth);
                    Observation {
                        camera: &camera,
                        pose,
                        pixel: [
                            u + rng.random_range(-1.0..1.0),
                            v + rng.random_range(-1.0..1.0),
                        ],
                    }
                })
                .collect();
            let start = triangulate_linear(&obs).unwrap();
            let refined = refine(&obs, start, 10);
            linear_err += (start - truth).norm();
            refined_err += (refined - truth).norm();
            linear_px += total_squared_error(&obs, &start).unwrap();
            refined_px += total_squared_error(&obs, &refined).unwrap();
        }
        assert!(refined_px <= linear_px, "{refined_px} vs {linear_px}");
        // Minimum reprojection error is (near) the maximum-likelihood estimate under pixel noise.
        assert!(
            refined_err < 1.05 * linear_err,
            "{refined_err} vs {linear_err}"
        );
    }

    #[test]
    fn points_behind_far_or_inconsistent_are_rejected() {
        let (camera, poses) = rig(3, 1.0);
        let truth = Point3::new(0.0, 0.0, 0.0);
        let good: Vec<Observation> = poses
            .iter()
            .map(|pose| Observation {
                camera: &camera,
                pose,
                pixel: project(&camera, pose, &truth),
            })
            .collect();
        // One observation moved 30 px: no point reprojects within 2 px in every view.
        let mut bad = good.clone();
        bad[1].pixel[0] += 30.0;
        assert_eq!(triangulate(&bad, &CHECKS), Err(Rejection::Reprojection));
        // Nearly parallel rays: a point very far away seen from cameras 1 unit apart.
        let far = Point3::new(0.0, 0.0, 5000.0);
        let parallel: Vec<Observation> = poses
            .iter()
            .map(|pose| Observation {
                camera: &camera,
                pose,
                pixel: project(&camera, pose, &far),
            })
            .collect();
        assert_eq!(triangulate(&parallel, &CHECKS), Err(Rejection::Parallax));
        // Two rays that meet behind the cameras.
        let (c2, p2) = rig(2, 2.0);
        let behind = [
            Observation {
                camera: &c2,
                pose: &p2[0],
                pixel: [320.0 - 200.0, 240.0],
            },
            Observation {
                camera: &c2,
                pose: &p2[1],
                pixel: [320.0 + 200.0, 240.0],
            },
        ];
        assert!(matches!(
            triangulate(&behind, &CHECKS),
            Err(Rejection::Cheirality | Rejection::Reprojection)
        ));
        assert_eq!(triangulate(&good[..1], &CHECKS), Err(Rejection::Degenerate));
    }
}
