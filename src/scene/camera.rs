//! Cameras: COLMAP's camera models, intrinsics, and the one pinhole projection used everywhere.
//!
//! Convention (COLMAP/OpenCV): camera looks down +z, x right, y down; pixel centres at integer
//! coordinates + 0.5 in the continuous image plane, as COLMAP uses. Poses are camera-to-world.
//! Every loader converts into this convention so no later stage needs to know where a scene came
//! from.

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// COLMAP's camera models, with their numeric ids and parameter lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CameraModel {
    SimplePinhole,
    Pinhole,
    SimpleRadial,
    Radial,
    OpenCv,
    OpenCvFisheye,
    FullOpenCv,
    Fov,
    SimpleRadialFisheye,
    RadialFisheye,
    ThinPrismFisheye,
    RadTanThinPrismFisheye,
}

impl CameraModel {
    pub const ALL: [CameraModel; 12] = [
        CameraModel::SimplePinhole,
        CameraModel::Pinhole,
        CameraModel::SimpleRadial,
        CameraModel::Radial,
        CameraModel::OpenCv,
        CameraModel::OpenCvFisheye,
        CameraModel::FullOpenCv,
        CameraModel::Fov,
        CameraModel::SimpleRadialFisheye,
        CameraModel::RadialFisheye,
        CameraModel::ThinPrismFisheye,
        CameraModel::RadTanThinPrismFisheye,
    ];

    /// COLMAP's numeric model id (as stored in `cameras.bin`).
    pub fn colmap_id(self) -> i32 {
        Self::ALL.iter().position(|&m| m == self).unwrap_or(0) as i32
    }

    pub fn from_colmap_id(id: i32) -> Option<Self> {
        usize::try_from(id)
            .ok()
            .and_then(|i| Self::ALL.get(i).copied())
    }

    /// COLMAP's model name (as written in `cameras.txt`).
    pub fn colmap_name(self) -> &'static str {
        match self {
            CameraModel::SimplePinhole => "SIMPLE_PINHOLE",
            CameraModel::Pinhole => "PINHOLE",
            CameraModel::SimpleRadial => "SIMPLE_RADIAL",
            CameraModel::Radial => "RADIAL",
            CameraModel::OpenCv => "OPENCV",
            CameraModel::OpenCvFisheye => "OPENCV_FISHEYE",
            CameraModel::FullOpenCv => "FULL_OPENCV",
            CameraModel::Fov => "FOV",
            CameraModel::SimpleRadialFisheye => "SIMPLE_RADIAL_FISHEYE",
            CameraModel::RadialFisheye => "RADIAL_FISHEYE",
            CameraModel::ThinPrismFisheye => "THIN_PRISM_FISHEYE",
            CameraModel::RadTanThinPrismFisheye => "RAD_TAN_THIN_PRISM_FISHEYE",
        }
    }

    pub fn from_colmap_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.colmap_name() == name)
    }

    /// Number of parameters COLMAP stores for this model.
    pub fn num_params(self) -> usize {
        match self {
            CameraModel::SimplePinhole => 3,
            CameraModel::Pinhole => 4,
            CameraModel::SimpleRadial => 4,
            CameraModel::Radial => 5,
            CameraModel::OpenCv => 8,
            CameraModel::OpenCvFisheye => 8,
            CameraModel::FullOpenCv => 12,
            CameraModel::Fov => 5,
            CameraModel::SimpleRadialFisheye => 4,
            CameraModel::RadialFisheye => 5,
            CameraModel::ThinPrismFisheye => 12,
            CameraModel::RadTanThinPrismFisheye => 16,
        }
    }

    /// Whether the model has a single focal length (f) rather than (fx, fy).
    fn single_focal(self) -> bool {
        matches!(
            self,
            CameraModel::SimplePinhole
                | CameraModel::SimpleRadial
                | CameraModel::Radial
                | CameraModel::SimpleRadialFisheye
                | CameraModel::RadialFisheye
        )
    }
}

/// A camera: model, image size in pixels, and COLMAP's parameter vector for that model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub id: u32,
    pub model: CameraModel,
    pub width: u32,
    pub height: u32,
    pub params: Vec<f64>,
}

impl Camera {
    /// A pinhole camera.
    pub fn pinhole(id: u32, width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            id,
            model: CameraModel::Pinhole,
            width,
            height,
            params: vec![fx, fy, cx, cy],
        }
    }

    pub fn fx(&self) -> f64 {
        self.params[0]
    }
    pub fn fy(&self) -> f64 {
        if self.model.single_focal() {
            self.params[0]
        } else {
            self.params[1]
        }
    }
    pub fn cx(&self) -> f64 {
        if self.model.single_focal() {
            self.params[1]
        } else {
            self.params[2]
        }
    }
    pub fn cy(&self) -> f64 {
        if self.model.single_focal() {
            self.params[2]
        } else {
            self.params[3]
        }
    }

    /// The distortion parameters (everything after the focal lengths and principal point).
    pub fn distortion(&self) -> &[f64] {
        let start = if self.model.single_focal() { 3 } else { 4 };
        &self.params[start.min(self.params.len())..]
    }

    /// True when the camera is an ideal pinhole: a pinhole model, or a distortion model whose
    /// distortion parameters are all zero.
    pub fn is_pinhole(&self) -> bool {
        match self.model {
            CameraModel::SimplePinhole | CameraModel::Pinhole => true,
            CameraModel::SimpleRadial
            | CameraModel::Radial
            | CameraModel::OpenCv
            | CameraModel::FullOpenCv => self.distortion().iter().all(|&k| k == 0.0),
            _ => false,
        }
    }

    /// The 3×3 intrinsic matrix K.
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx(),
            0.0,
            self.cx(),
            0.0,
            self.fy(),
            self.cy(),
            0.0,
            0.0,
            1.0,
        )
    }

    /// The same camera for images resized to `width × height`: focal lengths and principal point
    /// scale with the image, distortion coefficients (dimensionless) stay.
    pub fn scaled_to(&self, width: u32, height: u32) -> Camera {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        let mut params = self.params.clone();
        if self.model.single_focal() {
            // One focal length: use the mean scale; the loader checks the aspect ratio first.
            params[0] *= 0.5 * (sx + sy);
            params[1] *= sx;
            params[2] *= sy;
        } else {
            params[0] *= sx;
            params[1] *= sy;
            params[2] *= sx;
            params[3] *= sy;
        }
        Camera {
            id: self.id,
            model: self.model,
            width,
            height,
            params,
        }
    }

    /// Pinhole projection of a camera-space point to continuous pixel coordinates; `None` behind
    /// the camera. Distortion is not applied: callers that need it reject non-pinhole cameras.
    pub fn project_pinhole(&self, p_cam: &Point3<f64>) -> Option<(f64, f64)> {
        if p_cam.z <= 1e-12 {
            return None;
        }
        Some((
            self.fx() * p_cam.x / p_cam.z + self.cx(),
            self.fy() * p_cam.y / p_cam.z + self.cy(),
        ))
    }

    /// Camera-space direction (z = 1) through continuous pixel coordinates (u, v).
    pub fn unproject_pinhole(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new(
            (u - self.cx()) / self.fx(),
            (v - self.cy()) / self.fy(),
            1.0,
        )
    }

    /// World-space direction (not normalised) of the ray through continuous pixel coordinates
    /// (u, v) of this camera at `pose`; the ray starts at `pose.center()`. The one ray
    /// generator: the scene generator's renderer and the NeRF's sampler both start here.
    pub fn ray_direction(&self, pose: &Pose, u: f64, v: f64) -> Vector3<f64> {
        pose.rotation * self.unproject_pinhole(u, v)
    }
}

/// A rigid camera-to-world transform: `x_world = rotation · x_cam + translation`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Pose {
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// From COLMAP's world-to-camera quaternion (w, x, y, z) and translation.
    pub fn from_colmap_world_to_camera(qvec: [f64; 4], tvec: [f64; 3]) -> Self {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            qvec[0], qvec[1], qvec[2], qvec[3],
        ));
        let r_wc = q.to_rotation_matrix().into_inner();
        let t_wc = Vector3::new(tvec[0], tvec[1], tvec[2]);
        let rotation = r_wc.transpose();
        Self {
            rotation,
            translation: -(rotation * t_wc),
        }
    }

    /// COLMAP's world-to-camera quaternion (w, x, y, z, w ≥ 0) and translation.
    pub fn to_colmap_world_to_camera(&self) -> ([f64; 4], [f64; 3]) {
        let r_wc = self.rotation.transpose();
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r_wc));
        let mut c = [q.w, q.i, q.j, q.k];
        if c[0] < 0.0 {
            c.iter_mut().for_each(|v| *v = -*v);
        }
        let t = -(r_wc * self.translation);
        (c, [t.x, t.y, t.z])
    }

    /// The camera centre in world coordinates.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(self.translation)
    }

    /// Transforms a world point into camera coordinates.
    pub fn world_to_camera(&self, p_world: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation.transpose() * (p_world.coords - self.translation))
    }

    /// Transforms a camera-space point into world coordinates.
    pub fn camera_to_world(&self, p_cam: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p_cam.coords + self.translation)
    }

    /// A camera at `eye` looking at `target`, with image "up" roughly along `up` (OpenCV axes:
    /// +z forward, +y down).
    pub fn look_at(eye: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Self {
        let forward = (target - eye).normalize();
        let right = forward.cross(&up).normalize();
        let down = forward.cross(&right);
        Self {
            rotation: Matrix3::from_columns(&[right, down, forward]),
            translation: eye.coords,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colmap_ids_and_names_round_trip() {
        for m in CameraModel::ALL {
            assert_eq!(CameraModel::from_colmap_id(m.colmap_id()), Some(m));
            assert_eq!(CameraModel::from_colmap_name(m.colmap_name()), Some(m));
        }
        assert_eq!(CameraModel::OpenCv.colmap_id(), 4);
        assert_eq!(CameraModel::from_colmap_id(99), None);
    }

    #[test]
    fn colmap_pose_round_trip_and_projection() {
        let pose = Pose::look_at(
            Point3::new(1.0, -2.0, 0.5),
            Point3::new(0.0, 0.0, 3.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        let (q, t) = pose.to_colmap_world_to_camera();
        let back = Pose::from_colmap_world_to_camera(q, t);
        assert!((back.rotation - pose.rotation).norm() < 1e-12);
        assert!((back.translation - pose.translation).norm() < 1e-12);
        let cam = Camera::pinhole(1, 640, 480, 500.0, 500.0, 320.0, 240.0);
        let target_cam = pose.world_to_camera(&Point3::new(0.0, 0.0, 3.0));
        let (u, v) = cam.project_pinhole(&target_cam).unwrap();
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
        let ray = cam.unproject_pinhole(100.0, 50.0);
        let (u2, v2) = cam.project_pinhole(&Point3::from(ray * 4.0)).unwrap();
        assert!((u2 - 100.0).abs() < 1e-9 && (v2 - 50.0).abs() < 1e-9);
    }

    #[test]
    fn scaling_intrinsics_follows_the_image() {
        let cam = Camera::pinhole(1, 4032, 3024, 3260.0, 3260.0, 2016.0, 1512.0);
        let s = cam.scaled_to(504, 378);
        assert!((s.fx() - 407.5).abs() < 1e-9);
        assert!((s.cx() - 252.0).abs() < 1e-9 && (s.cy() - 189.0).abs() < 1e-9);
    }
}
