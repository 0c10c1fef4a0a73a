//! Where a pixel of one posed view lands in another, given its depth: the map the depth-based
//! fill (`inpaint::depth`) warps through, and the unprojection that seeds splats from a fill.
//! Given a plane instead of a depth, the map is a homography ([`PosedCamera::plane_homography`]):
//! what HoMM carries a mask through when matching fails but the cameras are known.
//!
//! Pinhole only (the projections of `scene::Camera`): a capture with distortion is undistorted
//! by its loader or refused by the callers before they get here.

use nalgebra::{Point3, Vector3};

use crate::geometry::{Homography, fit_homography_dlt};
use crate::scene::{Camera, Pose};

/// A camera and its camera-to-world pose.
#[derive(Clone, Debug, PartialEq)]
pub struct PosedCamera {
    pub camera: Camera,
    pub pose: Pose,
}

impl PosedCamera {
    /// The world point at camera-space depth `z` (along the optical axis) behind continuous
    /// pixel coordinates (u, v).
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let ray = self.camera.unproject_pinhole(u, v);
        self.pose.camera_to_world(&Point3::from(ray * z))
    }

    /// The continuous pixel coordinates of a world point and its depth; `None` behind the camera.
    pub fn project(&self, world: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let cam = self.pose.world_to_camera(world);
        let (u, v) = self.camera.project_pinhole(&cam)?;
        Some((u, v, cam.z))
    }

    /// Pixel (u, v) of `self` at depth `z`, seen from `other`: its coordinates there.
    pub fn reproject(&self, u: f64, v: f64, z: f64, other: &PosedCamera) -> Option<(f64, f64)> {
        let (x, y, _) = other.project(&self.unproject(u, v, z))?;
        Some((x, y))
    }

    /// Where the ray through pixel (u, v) meets `plane`; `None` when it runs parallel to it or
    /// meets it behind the camera.
    pub fn on_plane(&self, u: f64, v: f64, plane: &Plane) -> Option<Point3<f64>> {
        let origin = self.pose.center();
        let dir = self.camera.ray_direction(&self.pose, u, v);
        let along = plane.normal.dot(&dir);
        if along.abs() < 1e-12 {
            return None;
        }
        let t = (plane.offset - plane.normal.dot(&origin.coords)) / along;
        (t > 0.0).then(|| origin + dir * t)
    }

    /// The homography that maps this view's pixels to `other`'s for points on `plane` (pixel
    /// centres at i + 0.5 in both). Fitted to the frame's corners and centre carried through the
    /// plane, so it is exact for a plane; `None` when part of the frame looks past the plane or
    /// the plane lies behind `other`.
    pub fn plane_homography(&self, other: &PosedCamera, plane: &Plane) -> Option<Homography> {
        let (w, h) = (self.camera.width as f64, self.camera.height as f64);
        let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [0.5 * w, 0.5 * h]];
        let mut to = Vec::with_capacity(corners.len());
        for [u, v] in corners {
            let (x, y, _) = other.project(&self.on_plane(u, v, plane)?)?;
            to.push([x, y]);
        }
        fit_homography_dlt(&corners, &to)
    }
}

/// A plane `normal · X = offset` in world coordinates (`normal` of unit length).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub normal: Vector3<f64>,
    pub offset: f64,
}

impl Plane {
    /// The plane facing `view` (perpendicular to its optical axis) at depth `z` in front of it.
    pub fn facing(view: &PosedCamera, z: f64) -> Self {
        let normal = view.pose.rotation * Vector3::z();
        let point = view.pose.center() + normal * z;
        Self {
            normal,
            offset: normal.dot(&point.coords),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn camera_at(eye: [f64; 3], target: [f64; 3]) -> PosedCamera {
        PosedCamera {
            camera: Camera::pinhole(1, 160, 120, 150.0, 148.0, 80.0, 60.0),
            pose: Pose::look_at(
                Point3::from(Vector3::from(eye)),
                Point3::from(Vector3::from(target)),
                Vector3::new(0.0, -1.0, 0.0),
            ),
        }
    }

    #[test]
    fn unproject_then_project_is_the_identity_and_reprojection_matches_the_point() {
        let a = camera_at([0.0, 0.0, 0.0], [0.0, 0.0, 5.0]);
        let b = camera_at([0.6, -0.2, 0.3], [0.0, 0.0, 5.0]);
        let world = Point3::new(0.4, -0.3, 5.5);
        let (u, v, z) = a.project(&world).unwrap();
        let back = a.unproject(u, v, z);
        assert!((back - world).norm() < 1e-9);
        let (x, y) = a.reproject(u, v, z, &b).unwrap();
        let (bx, by, _) = b.project(&world).unwrap();
        assert!((x - bx).abs() < 1e-9 && (y - by).abs() < 1e-9);
        // Behind the other camera: no image there.
        let behind = camera_at([0.0, 0.0, 10.0], [0.0, 0.0, 20.0]);
        assert!(a.reproject(u, v, 8.0, &behind).is_none());
    }

    #[test]
    fn a_planes_homography_carries_its_points_to_where_the_other_camera_sees_them() {
        let a = camera_at([0.0, 0.0, 0.0], [0.0, 0.0, 5.0]);
        let b = camera_at([0.9, -0.3, 0.4], [0.2, 0.0, 5.0]);
        let tilted = Vector3::new(0.3, -0.2, -1.0).normalize();
        let plane = Plane {
            normal: tilted,
            offset: tilted.dot(&Vector3::new(0.1, 0.2, 4.5)),
        };
        let h = a.plane_homography(&b, &plane).unwrap();
        for (u, v) in [(12.5, 7.0), (80.0, 60.0), (150.5, 111.0), (40.0, 100.0)] {
            let on = a.on_plane(u, v, &plane).unwrap();
            assert!((plane.normal.dot(&on.coords) - plane.offset).abs() < 1e-9);
            let (bx, by, _) = b.project(&on).unwrap();
            let (hx, hy) = h.apply(u, v).unwrap();
            assert!((hx - bx).abs() < 1e-6 && (hy - by).abs() < 1e-6, "{u},{v}");
        }
        // A point off the plane lands elsewhere: the homography is the plane's, not the scene's.
        let (u, v) = (80.0, 60.0);
        let (bx, by) = a.reproject(u, v, 9.0, &b).unwrap();
        let (hx, hy) = h.apply(u, v).unwrap();
        assert!((hx - bx).hypot(hy - by) > 5.0);
        // The plane facing a camera at depth z holds the point at depth z on its optical axis.
        let facing = Plane::facing(&b, 3.0);
        let on_axis = b.on_plane(b.camera.cx(), b.camera.cy(), &facing).unwrap();
        assert!((b.project(&on_axis).unwrap().2 - 3.0).abs() < 1e-9);
        // A plane behind the camera is not seen.
        assert!(b.on_plane(80.0, 60.0, &Plane::facing(&b, -2.0)).is_none());
    }
}
