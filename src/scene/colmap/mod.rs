//! COLMAP sparse models (`cameras`, `images`, `points3D`) in both of COLMAP's encodings.
//!
//! The text and binary readers/writers meet in one in-memory `ColmapModel` that mirrors COLMAP's
//! files field for field (world-to-camera qvec/tvec, 2D observations, tracks), so a round trip
//! text → binary → text loses nothing; converting to the pose convention of `Scene` happens once,
//! here, and nowhere else.

pub mod binary;
pub mod text;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Point3;

use super::{Camera, Pose, Scene, SceneError, ScenePoint};

/// COLMAP's marker for a 2D observation without a 3D point (`-1` in text, `u64::MAX` in binary).
pub const INVALID_POINT3D_ID: u64 = u64::MAX;

/// One registered image as COLMAP stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapImage {
    pub id: u32,
    /// World-to-camera rotation, quaternion (w, x, y, z).
    pub qvec: [f64; 4],
    /// World-to-camera translation.
    pub tvec: [f64; 3],
    pub camera_id: u32,
    pub name: String,
    pub points2d: Vec<Point2D>,
}

impl ColmapImage {
    pub fn cam_to_world(&self) -> Pose {
        Pose::from_colmap_world_to_camera(self.qvec, self.tvec)
    }
}

/// A 2D keypoint of an image and the 3D point it observes, if any.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point2D {
    pub xy: [f64; 2],
    pub point3d_id: u64,
}

/// One 3D point with its track.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapPoint3D {
    pub id: u64,
    pub xyz: [f64; 3],
    pub rgb: [u8; 3],
    pub error: f64,
    /// (image id, index of the 2D point in that image).
    pub track: Vec<(u32, u32)>,
}

/// A whole sparse model; any of its three parts may be empty.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ColmapModel {
    pub cameras: BTreeMap<u32, Camera>,
    pub images: Vec<ColmapImage>,
    pub points: Vec<ColmapPoint3D>,
}

/// Which of COLMAP's encodings a model folder uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColmapFormat {
    Text,
    Binary,
}

impl ColmapFormat {
    fn extension(self) -> &'static str {
        match self {
            ColmapFormat::Text => "txt",
            ColmapFormat::Binary => "bin",
        }
    }
}

/// The path of one part (`cameras`, `images`, `points3D`) of a model in `dir`.
pub fn part_path(dir: &Path, part: &str, format: ColmapFormat) -> PathBuf {
    dir.join(format!("{part}.{}", format.extension()))
}

impl ColmapModel {
    /// Builds a model from a scene: image ids 1..=N in view order, no 2D observations, points
    /// without tracks (a `Scene` does not keep them).
    pub fn from_scene(scene: &Scene) -> Self {
        let images = scene
            .views
            .iter()
            .zip(1u32..)
            .map(|(view, id)| {
                let (qvec, tvec) = view.cam_to_world.to_colmap_world_to_camera();
                ColmapImage {
                    id,
                    qvec,
                    tvec,
                    camera_id: view.camera_id,
                    name: view.name.clone(),
                    points2d: Vec::new(),
                }
            })
            .collect();
        let points = scene
            .points
            .iter()
            .map(|p| ColmapPoint3D {
                id: p.id,
                xyz: [p.xyz.x, p.xyz.y, p.xyz.z],
                rgb: p.rgb,
                error: p.error,
                track: Vec::new(),
            })
            .collect();
        ColmapModel {
            cameras: scene.cameras.clone(),
            images,
            points,
        }
    }

    /// The model's points in the scene's representation.
    pub fn scene_points(&self) -> Vec<ScenePoint> {
        self.points
            .iter()
            .map(|p| ScenePoint {
                id: p.id,
                xyz: Point3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
                rgb: p.rgb,
                error: p.error,
            })
            .collect()
    }

    /// Reads whichever parts exist in `dir` in `format`; a missing part is left empty.
    pub fn read_dir(dir: &Path, format: ColmapFormat) -> Result<Self, SceneError> {
        let mut model = ColmapModel::default();
        let cameras = part_path(dir, "cameras", format);
        if cameras.exists() {
            model.cameras = match format {
                ColmapFormat::Text => text::read_cameras(&cameras)?,
                ColmapFormat::Binary => binary::read_cameras(&cameras)?,
            };
        }
        let images = part_path(dir, "images", format);
        if images.exists() {
            model.images = match format {
                ColmapFormat::Text => text::read_images(&images)?,
                ColmapFormat::Binary => binary::read_images(&images)?,
            };
        }
        let points = part_path(dir, "points3D", format);
        if points.exists() {
            model.points = match format {
                ColmapFormat::Text => text::read_points3d(&points)?,
                ColmapFormat::Binary => binary::read_points3d(&points)?,
            };
        }
        Ok(model)
    }

    /// Writes all three parts into `dir` (created if needed), each atomically.
    pub fn write_dir(&self, dir: &Path, format: ColmapFormat) -> Result<(), SceneError> {
        let cameras = part_path(dir, "cameras", format);
        let images = part_path(dir, "images", format);
        let points = part_path(dir, "points3D", format);
        match format {
            ColmapFormat::Text => {
                text::write_cameras(&cameras, &self.cameras)?;
                text::write_images(&images, &self.images)?;
                text::write_points3d(&points, &self.points)?;
            }
            ColmapFormat::Binary => {
                binary::write_cameras(&cameras, &self.cameras)?;
                binary::write_images(&images, &self.images)?;
                binary::write_points3d(&points, &self.points)?;
            }
        }
        Ok(())
    }
}

/// Writes `scene` as a COLMAP text model: `dir/cameras.txt`, `dir/images.txt`,
/// `dir/points3D.txt`. Image names are the views' names; poses are stored world-to-camera as
/// COLMAP wants; 2D point lines are empty.
pub fn write_colmap_text(dir: &Path, scene: &Scene) -> Result<(), SceneError> {
    ColmapModel::from_scene(scene).write_dir(dir, ColmapFormat::Text)
}

/// Writes `scene` as a COLMAP binary model (`cameras.bin`, `images.bin`, `points3D.bin`).
pub fn write_colmap_binary(dir: &Path, scene: &Scene) -> Result<(), SceneError> {
    ColmapModel::from_scene(scene).write_dir(dir, ColmapFormat::Binary)
}

/// Checks that a camera's parameter vector has the length its model needs.
pub(crate) fn check_param_count(path: &Path, camera: &Camera) -> Result<(), SceneError> {
    let expected = camera.model.num_params();
    if camera.params.len() != expected {
        return Err(SceneError::ParamCount {
            path: path.to_path_buf(),
            camera_id: camera.id,
            model: camera.model.colmap_name(),
            expected,
            found: camera.params.len(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::test_support::{sample_model, sample_scene};

    #[test]
    fn text_binary_text_round_trip_is_lossless() {
        let model = sample_model();
        let dir = tempfile::tempdir().unwrap();
        let text_a = dir.path().join("a");
        let bin = dir.path().join("b");
        let text_c = dir.path().join("c");
        model.write_dir(&text_a, ColmapFormat::Text).unwrap();
        let from_text = ColmapModel::read_dir(&text_a, ColmapFormat::Text).unwrap();
        assert_eq!(from_text, model);
        from_text.write_dir(&bin, ColmapFormat::Binary).unwrap();
        let from_bin = ColmapModel::read_dir(&bin, ColmapFormat::Binary).unwrap();
        assert_eq!(from_bin, model);
        from_bin.write_dir(&text_c, ColmapFormat::Text).unwrap();
        for part in ["cameras", "images", "points3D"] {
            let a = std::fs::read(part_path(&text_a, part, ColmapFormat::Text)).unwrap();
            let c = std::fs::read(part_path(&text_c, part, ColmapFormat::Text)).unwrap();
            assert_eq!(a, c, "{part}.txt differs after text → binary → text");
        }
    }

    #[test]
    fn scene_writers_keep_poses_names_and_points() {
        let scene = sample_scene(9);
        let dir = tempfile::tempdir().unwrap();
        write_colmap_text(dir.path(), &scene).unwrap();
        write_colmap_binary(dir.path(), &scene).unwrap();
        for format in [ColmapFormat::Text, ColmapFormat::Binary] {
            let model = ColmapModel::read_dir(dir.path(), format).unwrap();
            assert_eq!(model.cameras, scene.cameras);
            assert_eq!(model.images.len(), scene.views.len());
            for (image, view) in model.images.iter().zip(&scene.views) {
                assert_eq!(image.name, view.name);
                let pose = image.cam_to_world();
                assert!((pose.rotation - view.cam_to_world.rotation).norm() < 1e-12);
                assert!((pose.translation - view.cam_to_world.translation).norm() < 1e-12);
            }
            assert_eq!(model.scene_points(), scene.points);
        }
        let images_txt = std::fs::read_to_string(dir.path().join("images.txt")).unwrap();
        assert!(images_txt.contains("view_003.png"));
    }
}
