//! Where a pixel of one posed view lands in another, given its depth: the map the depth-based
//! fill (`inpaint::depth`) warps through, and the unprojection that seeds splats from a fill.
//!
//! Pinhole only (the projections of `scene::Camera`): a capture with distortion is undistorted
//! by its loader or refused by the callers before they get here.

use nalgebra::Point3;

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
}
