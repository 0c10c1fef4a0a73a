//! A "phantom object" for real captures: a real photograph has no ground truth behind a real
//! object, so removal on real data is measured by inventing the object instead. A 3D box is
//! placed in the scene and projected into every view through the scene's poses (so it is
//! consistent across views, as a real object would be); its silhouette is the removal mask, and
//! painted into the photographs it hides what lies behind it. The untouched photograph is then
//! the exact background, in every view, held-out views included.
//!
//! Placement: for cameras circling an object (DTU), the point nearest to every optical axis
//! (least squares), which is what the capture looks at; for a forward-facing capture (LLFF) the
//! axes are nearly parallel, that point is ill-defined, and the box goes on the middle view's
//! axis at the median depth of the sparse points (else the geometric mean of the near/far
//! bounds), slightly below the image centre. The box is axis-aligned with the middle camera.
//! `benches/phantom.rs` (the fills alone) and `benches/phantom_scene.rs` (the whole pipeline
//! through training) both use this.

use nalgebra::{Matrix3, Point3, Vector3};

use crate::image::{Mask, RgbImage, rasterize_polygon};
use crate::scene::{Camera, Pose, View};

/// The box, as its eight corners in world coordinates.
#[derive(Clone, Debug)]
pub struct Phantom {
    pub corners: [Point3<f64>; 8],
    /// Side length, world units.
    pub side: f64,
    /// Depth of its centre in the middle view's camera.
    pub depth: f64,
    /// Whether it sits where the optical axes meet (else on the middle view's axis).
    pub where_axes_meet: bool,
}

/// Places a box of side `size × depth` (see the module header) among `views`; `points` are the
/// scene's sparse points, if any. `None` when the views have no points and no near/far bounds
/// and their axes do not meet.
pub fn place(views: &[View], points: &[Point3<f64>], size: f64) -> Option<Phantom> {
    let mid = views.get(views.len() / 2)?;
    let mut a = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    for v in views {
        let c = v.cam_to_world.center().coords;
        let d = (v
            .cam_to_world
            .camera_to_world(&Point3::new(0.0, 0.0, 1.0))
            .coords
            - c)
            .normalize();
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        rhs += p * c;
    }
    let smallest = a.symmetric_eigenvalues().min() / views.len() as f64;
    let converging = smallest > 0.02;
    let mut depths: Vec<f64> = points
        .iter()
        .map(|p| mid.cam_to_world.world_to_camera(p).z)
        .filter(|z| *z > 0.0)
        .collect();
    depths.sort_by(f64::total_cmp);
    let meeting = a.try_inverse().map(|inv| Point3::from(inv * rhs));
    let (centre_cam, depth) = match meeting {
        Some(c) if converging => {
            let cam = mid.cam_to_world.world_to_camera(&c);
            (cam, cam.z)
        }
        _ => {
            let depth = if depths.is_empty() {
                let (near, far) = mid.near_far?;
                (near * far).sqrt()
            } else {
                depths[depths.len() / 2]
            };
            (Point3::new(0.0, 0.03 * size * depth, depth), depth)
        }
    };
    let half = 0.5 * size * depth;
    let corners = std::array::from_fn(|i| {
        let s = |b: usize| if i & b != 0 { half } else { -half };
        mid.cam_to_world
            .camera_to_world(&(centre_cam + Vector3::new(s(1), s(2), s(4))))
    });
    Some(Phantom {
        corners,
        side: 2.0 * half,
        depth,
        where_axes_meet: converging,
    })
}

impl Phantom {
    /// The box's silhouette in a `width × height` image of `camera` at `pose` (the convex hull
    /// of its projected corners); `None` when a corner is behind the camera.
    pub fn silhouette(
        &self,
        camera: &Camera,
        pose: &Pose,
        width: u32,
        height: u32,
    ) -> Option<Mask> {
        let projected: Option<Vec<[f64; 2]>> = self
            .corners
            .iter()
            .map(|p| {
                camera
                    .project_pinhole(&pose.world_to_camera(p))
                    .map(|(u, v)| [u, v])
            })
            .collect();
        Some(rasterize_polygon(&convex_hull(projected?), width, height))
    }
}

/// `photo` with the box painted into `mask`: grey with a vertical shading ramp, so it reads as an
/// object, not a hole, and every method sees an object there, never the photograph under it.
pub fn paint(photo: &RgbImage, mask: &Mask) -> RgbImage {
    let mut painted = photo.clone();
    let Some(b) = mask.bounding_box() else {
        return painted;
    };
    for (x, y, p) in painted.enumerate_pixels_mut() {
        if mask.get(x as i64, y as i64) {
            let t = (y - b.y0) as f32 / (b.height().max(1)) as f32;
            *p = ::image::Rgb([0.55 - 0.2 * t, 0.5 - 0.2 * t, 0.45 - 0.15 * t]);
        }
    }
    painted
}

/// Convex hull (monotone chain) of 2D points.
pub fn convex_hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Split;

    #[test]
    fn the_hull_of_a_square_and_its_centre_is_the_square() {
        let hull = convex_hull(vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 1.0],
            [2.0, 2.0],
            [0.0, 2.0],
        ]);
        assert_eq!(hull.len(), 4);
        assert!(!hull.contains(&[1.0, 1.0]));
    }

    /// Cameras on a circle looking at the origin: the box lands on the origin, and every view
    /// sees its silhouette around the image centre.
    #[test]
    fn a_circling_capture_gets_the_box_where_it_looks() {
        let camera = Camera::pinhole(1, 64, 48, 60.0, 60.0, 32.0, 24.0);
        let views: Vec<View> = (0..8)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 8.0;
                let eye = Point3::new(4.0 * a.cos(), 0.0, 4.0 * a.sin());
                View {
                    name: format!("v{i}.png"),
                    camera_id: 1,
                    cam_to_world: Pose::look_at(eye, Point3::origin(), Vector3::y()),
                    image_path: Default::default(),
                    mask_path: None,
                    test_mask_path: None,
                    split: Split::Train,
                    near_far: None,
                }
            })
            .collect();
        let phantom = place(&views, &[], 0.25).expect("placed");
        assert!(phantom.where_axes_meet);
        let centre = phantom
            .corners
            .iter()
            .map(|c| c.coords)
            .sum::<Vector3<f64>>()
            / 8.0;
        assert!(centre.norm() < 1e-6, "{centre:?}");
        for v in &views {
            let m = phantom
                .silhouette(&camera, &v.cam_to_world, 64, 48)
                .unwrap();
            let (cx, cy) = m.centroid().expect("visible");
            assert!(
                (cx - 32.0).abs() < 2.0 && (cy - 24.0).abs() < 2.0,
                "{cx} {cy}"
            );
        }
    }
}
