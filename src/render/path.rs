//! Camera paths through a capture, for videos of novel views: `interp` (through the poses in
//! name order: positions linearly, rotations by quaternion slerp), `spiral` (LLFF's
//! `render_path_spiral`, for forward-facing captures) and `ellipse` (after gsplat's/zip-NeRF's
//! `generate_ellipse_path`, for captures around an object, centred on the cameras).
//!
//! The references work in a normalised world (LLFF recentres the poses on their average;
//! zip-NeRF rotates the capture so z is up): here the same constructions are done in the frame
//! of the average camera and of the mean up direction, so a scene's own world frame (COLMAP's,
//! arbitrary) needs no normalisation and the generated poses are in that same frame. Poses are
//! homer's (OpenCV axes: x right, y down, z forward).

use nalgebra::{Matrix3, Point3, Rotation3, SymmetricEigen, UnitQuaternion, Vector3};

use crate::scene::Pose;

/// Which path to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PathKind {
    /// Through every pose in name order.
    Interp,
    /// LLFF's spiral around the average camera, looking at a focus depth (forward-facing).
    Spiral,
    /// An ellipse around the point the cameras look at, at their mean height (360° captures).
    Ellipse,
}

impl PathKind {
    pub fn name(self) -> &'static str {
        match self {
            PathKind::Interp => "interp",
            PathKind::Spiral => "spiral",
            PathKind::Ellipse => "ellipse",
        }
    }
}

/// Turns of LLFF's spiral, and how fast it moves in depth (LLFF's and gsplat's defaults).
const SPIRAL_ROTATIONS: f64 = 2.0;
const SPIRAL_Z_RATE: f64 = 0.5;
/// LLFF's focus depth: a disparity-space blend of 0.9 × the nearest and 5 × the farthest bound.
const FOCUS_BLEND: f64 = 0.75;

/// `frames` poses evenly spaced along the polyline through `poses` (in the order given).
pub fn interp(poses: &[Pose], frames: usize) -> Vec<Pose> {
    let values: Vec<f64> = vec![0.0; poses.len()];
    interp_with(poses, &values, frames)
        .into_iter()
        .map(|(p, _)| p)
        .collect()
}

/// [`interp`], carrying a value per key pose (a field of view) along linearly.
pub fn interp_with(poses: &[Pose], values: &[f64], frames: usize) -> Vec<(Pose, f64)> {
    if poses.is_empty() || frames == 0 {
        return Vec::new();
    }
    let value = |i: usize| values.get(i).copied().unwrap_or(0.0);
    if poses.len() == 1 {
        return vec![(poses[0], value(0)); frames];
    }
    let segments = poses.len() - 1;
    (0..frames)
        .map(|f| {
            let s = if frames == 1 {
                0.0
            } else {
                f as f64 / (frames - 1) as f64 * segments as f64
            };
            let i = (s.floor() as usize).min(segments - 1);
            let t = s - i as f64;
            let (a, b) = (&poses[i], &poses[i + 1]);
            let qa = quaternion(a);
            let qb = quaternion(b);
            let q = qa
                .try_slerp(&qb, t, 1e-9)
                .unwrap_or(if t < 0.5 { qa } else { qb });
            let pose = Pose {
                rotation: q.to_rotation_matrix().into_inner(),
                translation: a.translation * (1.0 - t) + b.translation * t,
            };
            (pose, value(i) * (1.0 - t) + value(i + 1) * t)
        })
        .collect()
}

fn quaternion(p: &Pose) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&p.rotation))
}

/// The average camera: mean centre, mean viewing direction, mean image "down" made orthogonal
/// to it (LLFF's `poses_avg`).
pub fn average_pose(poses: &[Pose]) -> Option<Pose> {
    if poses.is_empty() {
        return None;
    }
    let n = poses.len() as f64;
    let center = poses.iter().map(|p| p.translation).sum::<Vector3<f64>>() / n;
    let forward = poses
        .iter()
        .map(|p| p.rotation.column(2).into_owned())
        .sum::<Vector3<f64>>()
        .try_normalize(1e-12)?;
    let down = poses
        .iter()
        .map(|p| p.rotation.column(1).into_owned())
        .sum::<Vector3<f64>>();
    let right = down.cross(&forward).try_normalize(1e-12)?;
    let down = forward.cross(&right);
    Some(Pose {
        rotation: Matrix3::from_columns(&[right, down, forward]),
        translation: center,
    })
}

/// The point nearest to every camera's optical axis in the least-squares sense (mip-NeRF 360's
/// `focus_point_fn`); `None` when the axes are (nearly) parallel, as in forward-facing captures.
pub fn focus_point(poses: &[Pose]) -> Option<Point3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for p in poses {
        let d = p.rotation.column(2).into_owned();
        let m = Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * p.translation;
    }
    let eig = SymmetricEigen::new(a);
    let (lo, hi) = eig
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if !(hi > 0.0 && lo / hi > 1e-3) {
        return None;
    }
    a.try_inverse().map(|inv| Point3::from(inv * b))
}

/// `q`-quantile (0–1) of `values` (nearest rank).
fn quantile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    values[i]
}

/// LLFF's spiral: `frames` poses on two turns around the average camera, radii the 90th
/// percentile of the cameras' offsets from it along each of its axes, every pose looking at the
/// point at the focus depth in front of the average camera. `bounds` (nearest, farthest scene
/// depth) set the focus depth as LLFF does; without them it is the distance to the cameras'
/// [`focus_point`], else ten times the spread of the cameras.
pub fn spiral(poses: &[Pose], bounds: Option<(f64, f64)>, frames: usize) -> Option<Vec<Pose>> {
    let avg = average_pose(poses)?;
    let offsets: Vec<Vector3<f64>> = poses
        .iter()
        .map(|p| avg.world_to_camera(&p.center()).coords)
        .collect();
    let radius = |axis: usize| {
        let mut v: Vec<f64> = offsets.iter().map(|o| o[axis].abs()).collect();
        quantile(&mut v, 0.9)
    };
    let mut radii = Vector3::new(radius(0), radius(1), radius(2));
    let spread = radii.norm();
    let focus = match bounds {
        Some((near, far)) if near > 0.0 && far > near => {
            1.0 / ((1.0 - FOCUS_BLEND) / (0.9 * near) + FOCUS_BLEND / (5.0 * far))
        }
        _ => focus_point(poses)
            .map(|f| avg.world_to_camera(&f).z)
            .filter(|z| *z > 0.0)
            .unwrap_or(10.0 * spread.max(1e-3)),
    };
    // One camera (or all at one place): a small circle rather than standing still.
    if spread < 1e-9 {
        radii = Vector3::repeat(0.05 * focus);
    }
    let target = avg.camera_to_world(&Point3::new(0.0, 0.0, focus));
    let up = -avg.rotation.column(1).into_owned();
    Some(
        (0..frames)
            .map(|i| {
                let theta =
                    2.0 * std::f64::consts::PI * SPIRAL_ROTATIONS * i as f64 / frames as f64;
                // LLFF's offset (cos θ, −sin θ, −sin(θ·zrate)) in OpenGL axes, in OpenCV's.
                let local = Point3::new(
                    theta.cos() * radii.x,
                    theta.sin() * radii.y,
                    (theta * SPIRAL_Z_RATE).sin() * radii.z,
                );
                Pose::look_at(avg.camera_to_world(&local), target, up)
            })
            .collect(),
    )
}

/// An ellipse through the region the cameras cover, looking at what they look at: centred on
/// the mean camera position, in the plane square to their mean up direction, axes along the
/// principal directions of the camera centres in that plane, radii their 90th percentile,
/// starting nearest the first camera; every pose looks at the cameras' [`focus_point`] (or, for
/// nearly parallel axes, the point at the cameras' spread in front of their average) with the
/// mean up. For a full ring this is gsplat's ellipse around the focus.
pub fn ellipse(poses: &[Pose], frames: usize) -> Option<Vec<Pose>> {
    if poses.is_empty() {
        return None;
    }
    let up = -poses
        .iter()
        .map(|p| p.rotation.column(1).into_owned())
        .sum::<Vector3<f64>>()
        .try_normalize(1e-12)?;
    let mean = poses.iter().map(|p| p.translation).sum::<Vector3<f64>>() / poses.len() as f64;
    let spread = poses
        .iter()
        .map(|p| (p.translation - mean).norm())
        .fold(0.0, f64::max)
        .max(1e-3);
    // A full ring of cameras has no mean viewing direction, but a focus; a forward-facing
    // capture the other way round.
    let focus = match focus_point(poses) {
        Some(f) => f,
        None => average_pose(poses)?.camera_to_world(&Point3::new(0.0, 0.0, spread)),
    };
    // Centred on the cameras, not on the focus: the same for a full ring, and on a partial arc
    // (DTU's) it stays where views were captured rather than circling behind the object.
    let rel: Vec<Vector3<f64>> = poses.iter().map(|p| p.translation - mean).collect();
    let center = Point3::from(mean);
    // An orthonormal basis of the plane, then its principal axes.
    let e1 = up
        .cross(&Vector3::x())
        .try_normalize(0.1)
        .unwrap_or_else(|| up.cross(&Vector3::y()).normalize());
    let e2 = up.cross(&e1);
    let flat: Vec<(f64, f64)> = rel.iter().map(|r| (r.dot(&e1), r.dot(&e2))).collect();
    let (sxx, sxy, syy) = flat.iter().fold((0.0, 0.0, 0.0), |(a, b, c), (x, y)| {
        (a + x * x, b + x * y, c + y * y)
    });
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let a1 = e1 * angle.cos() + e2 * angle.sin();
    let a2 = up.cross(&a1);
    let radius = |axis: &Vector3<f64>| {
        let mut v: Vec<f64> = rel.iter().map(|r| r.dot(axis).abs()).collect();
        quantile(&mut v, 0.9).max(1e-3 * spread)
    };
    let (r1, r2) = (radius(&a1), radius(&a2));
    let start = rel[0].dot(&a2).atan2(rel[0].dot(&a1) * r2 / r1);
    Some(
        (0..frames)
            .map(|i| {
                let theta = start + 2.0 * std::f64::consts::PI * i as f64 / frames as f64;
                let eye = center + a1 * (r1 * theta.cos()) + a2 * (r2 * theta.sin());
                Pose::look_at(eye, focus, up)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(n: usize, radius: f64) -> Vec<Pose> {
        // Cameras on a circle in the x–z plane around the origin, world up = −y.
        (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                let eye = Point3::new(radius * a.cos(), -0.5, radius * a.sin());
                Pose::look_at(eye, Point3::origin(), Vector3::new(0.0, -1.0, 0.0))
            })
            .collect()
    }

    fn forward_facing(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|i| {
                let x = (i as f64 / (n - 1) as f64 - 0.5) * 0.4;
                let y = ((i * 7) % 5) as f64 * 0.03;
                Pose::look_at(
                    Point3::new(x, y, -4.0),
                    Point3::new(x, y, 0.0),
                    Vector3::new(0.0, -1.0, 0.0),
                )
            })
            .collect()
    }

    #[test]
    fn interp_passes_through_its_key_poses() {
        let up = Vector3::new(0.0, -1.0, 0.0);
        let poses: Vec<Pose> = (0..3)
            .map(|i| Pose::look_at(Point3::new(i as f64, 0.0, -3.0), Point3::origin(), up))
            .collect();
        let path = interp_with(&poses, &[40.0, 50.0, 60.0], 5);
        assert_eq!(path.len(), 5);
        assert!((path[0].0.translation - poses[0].translation).norm() < 1e-12);
        assert!((path[2].0.translation - poses[1].translation).norm() < 1e-12);
        assert!((path[4].0.rotation - poses[2].rotation).norm() < 1e-9);
        assert!((path[1].0.translation.x - 0.5).abs() < 1e-12);
        assert!((path[1].1 - 45.0).abs() < 1e-12);
    }

    #[test]
    fn the_focus_of_a_ring_is_its_centre_and_parallel_axes_have_none() {
        let f = focus_point(&ring(12, 3.0)).unwrap();
        assert!(f.coords.norm() < 1e-9, "{f}");
        assert!(focus_point(&forward_facing(9)).is_none());
    }

    #[test]
    fn the_spiral_stays_near_the_capture_and_looks_at_the_focus_depth() {
        let poses = forward_facing(9);
        let path = spiral(&poses, Some((3.0, 6.0)), 40).unwrap();
        assert_eq!(path.len(), 40);
        let focus = 1.0 / (0.25 / 2.7 + 0.75 / 30.0);
        let target = average_pose(&poses)
            .unwrap()
            .camera_to_world(&Point3::new(0.0, 0.0, focus));
        assert!((target.z - (-4.0 + focus)).abs() < 1e-9);
        for p in &path {
            // Within the radii of the capture (90th percentile), and looking at the target.
            assert!((p.translation.x).abs() <= 0.2 + 1e-9, "{}", p.translation);
            let dir = (target - p.center()).normalize();
            assert!(
                (p.rotation.column(2) - dir).norm() < 0.05,
                "{}",
                p.translation
            );
            // Upright: the image's down is the world's down (+y) within a few degrees.
            assert!(p.rotation.column(1).y > 0.99);
        }
        // It moves: not every pose at one place.
        let spread = path
            .iter()
            .map(|p| (p.translation - path[0].translation).norm())
            .fold(0.0, f64::max);
        assert!(spread > 0.1, "{spread}");
    }

    #[test]
    fn the_ellipse_of_a_ring_is_the_ring() {
        let poses = ring(16, 3.0);
        let path = ellipse(&poses, 24).unwrap();
        assert_eq!(path.len(), 24);
        for p in &path {
            let c = p.center();
            let r = (c.x * c.x + c.z * c.z).sqrt();
            assert!((r - 3.0).abs() < 0.05, "radius {r}");
            assert!((c.y + 0.5).abs() < 1e-9, "height {}", c.y);
            let dir = (Point3::origin() - c).normalize();
            assert!((p.rotation.column(2) - dir).norm() < 1e-9);
        }
        // It starts at the first camera.
        assert!((path[0].translation - poses[0].translation).norm() < 0.05);
    }
}
