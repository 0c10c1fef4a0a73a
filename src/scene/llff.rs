//! LLFF `poses_bounds.npy`: one row of 17 float64 per view, a 3×5 matrix `[R | t | (h, w, f)]`
//! flattened row by row, then the near and far depth bounds.
//!
//! LLFF's rotation columns are the camera's (down, right, back) axes in world coordinates; ours
//! (OpenCV) are (right, down, forward). Converting swaps the first two columns and negates the
//! third, in both directions, and nothing else: the world frame is kept as it is. `h, w, f` are
//! at the resolution the poses were computed for (the full-size photos), which is why the loader
//! scales intrinsics to the images it actually uses.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use super::npy;
use super::{Pose, Scene, SceneError};

/// Values per row of `poses_bounds.npy`.
pub const ROW_LEN: usize = 17;

/// Near/far written when a view has no bounds and the scene no points to derive them from.
pub const DEFAULT_NEAR_FAR: (f64, f64) = (0.01, 100.0);

/// One decoded row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LlffPose {
    pub cam_to_world: Pose,
    pub height: f64,
    pub width: f64,
    pub focal: f64,
    pub near_far: (f64, f64),
}

/// Converts one 17-value row (LLFF axes) into our convention.
pub fn decode_row(row: &[f64; ROW_LEN]) -> LlffPose {
    let m = |r: usize, c: usize| row[r * 5 + c];
    let down = Vector3::new(m(0, 0), m(1, 0), m(2, 0));
    let right = Vector3::new(m(0, 1), m(1, 1), m(2, 1));
    let back = Vector3::new(m(0, 2), m(1, 2), m(2, 2));
    LlffPose {
        cam_to_world: Pose {
            rotation: Matrix3::from_columns(&[right, down, -back]),
            translation: Vector3::new(m(0, 3), m(1, 3), m(2, 3)),
        },
        height: m(0, 4),
        width: m(1, 4),
        focal: m(2, 4),
        near_far: (row[15], row[16]),
    }
}

/// Encodes one pose into a 17-value row (LLFF axes).
pub fn encode_row(pose: &LlffPose) -> [f64; ROW_LEN] {
    let r = &pose.cam_to_world.rotation;
    let t = &pose.cam_to_world.translation;
    let hwf = [pose.height, pose.width, pose.focal];
    let mut row = [0.0; ROW_LEN];
    for i in 0..3 {
        row[i * 5] = r[(i, 1)];
        row[i * 5 + 1] = r[(i, 0)];
        row[i * 5 + 2] = -r[(i, 2)];
        row[i * 5 + 3] = t[i];
        row[i * 5 + 4] = hwf[i];
    }
    row[15] = pose.near_far.0;
    row[16] = pose.near_far.1;
    row
}

/// Reads `poses_bounds.npy`, checking its shape is (N, 17) and every value finite.
pub fn read_poses_bounds(path: &Path) -> Result<Vec<LlffPose>, SceneError> {
    let array = npy::read_f64_2d(path)?;
    decode_array(path, &array)
}

/// [`read_poses_bounds`] on the file's bytes (`path` names it in errors).
pub fn parse_poses_bounds(path: &Path, bytes: &[u8]) -> Result<Vec<LlffPose>, SceneError> {
    decode_array(path, &npy::parse_f64_2d(path, bytes)?)
}

pub(crate) fn decode_array(path: &Path, array: &npy::Array2) -> Result<Vec<LlffPose>, SceneError> {
    if array.cols != ROW_LEN {
        return Err(SceneError::invalid(
            path,
            format!(
                "shape is ({}, {}), expected (N, {ROW_LEN}) as in LLFF's poses_bounds.npy",
                array.rows, array.cols
            ),
        ));
    }
    (0..array.rows)
        .map(|r| {
            let mut row = [0.0; ROW_LEN];
            row.copy_from_slice(array.row(r));
            if row.iter().any(|v| !v.is_finite()) {
                return Err(SceneError::invalid(
                    path,
                    format!("row {r} has a non-finite value"),
                ));
            }
            let pose = decode_row(&row);
            if pose.height <= 0.0 || pose.width <= 0.0 || pose.focal <= 0.0 {
                return Err(SceneError::invalid(
                    path,
                    format!(
                        "row {r} has h, w, f = {}, {}, {}; all must be positive",
                        pose.height, pose.width, pose.focal
                    ),
                ));
            }
            Ok(pose)
        })
        .collect()
}

/// Writes `scene` as LLFF `poses_bounds.npy`: rows in `scene.views` order, `h, w, f` from each
/// view's camera (f = fx), near/far from `view.near_far`, else from the depths of the scene's
/// points in front of that camera (with 10 % margin), else [`DEFAULT_NEAR_FAR`].
pub fn write_poses_bounds(path: &Path, scene: &Scene) -> Result<(), SceneError> {
    let mut data = Vec::with_capacity(scene.views.len() * ROW_LEN);
    for view in &scene.views {
        let camera = scene.cameras.get(&view.camera_id).ok_or_else(|| {
            SceneError::invalid(
                path,
                format!(
                    "view `{}` refers to camera {}, which the scene does not have",
                    view.name, view.camera_id
                ),
            )
        })?;
        let near_far = view
            .near_far
            .or_else(|| near_far_from_points(scene, &view.cam_to_world))
            .unwrap_or(DEFAULT_NEAR_FAR);
        data.extend_from_slice(&encode_row(&LlffPose {
            cam_to_world: view.cam_to_world,
            height: f64::from(camera.height),
            width: f64::from(camera.width),
            focal: camera.fx(),
            near_far,
        }));
    }
    npy::write_f64_2d(path, scene.views.len(), ROW_LEN, &data)
}

/// The depth range (10 % margin) of the scene's points in front of the camera at `pose`.
pub fn near_far_from_points(scene: &Scene, pose: &Pose) -> Option<(f64, f64)> {
    let (near, far) = scene
        .points
        .iter()
        .map(|p| pose.world_to_camera(&p.xyz).z)
        .filter(|&z| z > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), z| {
            (lo.min(z), hi.max(z))
        });
    (near.is_finite() && far > 0.0).then_some((0.9 * near, 1.1 * far))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn row_round_trip_and_axes() {
        let pose = Pose::look_at(
            Point3::new(0.3, -1.0, 2.0),
            Point3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        let llff = LlffPose {
            cam_to_world: pose,
            height: 3024.0,
            width: 4032.0,
            focal: 3260.5,
            near_far: (1.5, 20.0),
        };
        let row = encode_row(&llff);
        // Column 0 of the LLFF matrix is the camera's "down" axis = our column 1.
        for i in 0..3 {
            assert_eq!(row[i * 5], pose.rotation[(i, 1)]);
            assert_eq!(row[i * 5 + 2], -pose.rotation[(i, 2)]);
        }
        assert_eq!((row[4], row[9], row[14]), (3024.0, 4032.0, 3260.5));
        let back = decode_row(&row);
        assert!((back.cam_to_world.rotation - pose.rotation).norm() < 1e-15);
        assert_eq!(back.cam_to_world.translation, pose.translation);
        assert_eq!(back.near_far, (1.5, 20.0));
    }

    #[test]
    fn poses_bounds_written_for_a_scene_read_back() {
        let scene = crate::scene::test_support::sample_scene(5);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("poses_bounds.npy");
        write_poses_bounds(&path, &scene).unwrap();
        let poses = read_poses_bounds(&path).unwrap();
        assert_eq!(poses.len(), 5);
        for (pose, view) in poses.iter().zip(&scene.views) {
            assert!((pose.cam_to_world.rotation - view.cam_to_world.rotation).norm() < 1e-15);
            assert_eq!((pose.height, pose.width, pose.focal), (48.0, 64.0, 60.0));
            match view.near_far {
                Some(bounds) => assert_eq!(pose.near_far, bounds),
                None => {
                    // Derived from the points: they must lie inside the bounds.
                    let (near, far) = pose.near_far;
                    assert!(near > 0.0 && near < far);
                    for p in &scene.points {
                        let z = view.cam_to_world.world_to_camera(&p.xyz).z;
                        assert!(z > near && z < far, "{z} outside ({near}, {far})");
                    }
                }
            }
        }
    }

    #[test]
    fn wrong_shape_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("poses_bounds.npy");
        npy::write_f64_2d(&path, 2, 15, &[1.0; 30]).unwrap();
        let err = read_poses_bounds(&path).unwrap_err().to_string();
        assert!(
            err.contains("poses_bounds.npy") && err.contains("(2, 15)"),
            "{err}"
        );
    }
}
