//! Multi-view scenes: cameras, posed views, optional masks and sparse points, loaded natively from
//! COLMAP (text and binary), LLFF `poses_bounds.npy`, nerfstudio `transforms.json` and the
//! SPIn-NeRF folder layout.
//!
//! Whatever the source, a `Scene` holds cameras whose intrinsics match the image folder actually
//! used (downscaled folders are accounted for at load time) and camera-to-world poses in the
//! COLMAP/OpenCV convention, so no later stage needs to know the file format.

pub mod camera;
pub mod colmap;
mod error;
pub mod images;
pub mod llff;
mod load;
pub mod nerfstudio;
pub mod npy;
pub mod split;
mod summary;
#[cfg(test)]
mod test_support;

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

pub use camera::{Camera, CameraModel, Pose};
pub use colmap::{write_colmap_binary, write_colmap_text};
pub use error::SceneError;
pub use llff::write_poses_bounds;
pub use load::{
    LoadOptions, POSES_BOUNDS_FILE, ShippedCameras, colmap_cameras, colmap_dir, split_counts,
};
pub use split::{SplitFile, SplitRule, write_split_file};
pub use summary::{CameraSummary, SceneSummary};

/// Whether a view is used for training or held out for evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Test,
}

/// One posed image of the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct View {
    /// Image file name (no directory), e.g. `IMG_0001.png`; the key other files are named by.
    pub name: String,
    pub image_path: PathBuf,
    pub camera_id: u32,
    pub cam_to_world: Pose,
    /// Mask of the objects to remove, when the scene ships one (1/255 = remove).
    pub mask_path: Option<PathBuf>,
    /// Where the removed objects stood in an object-free test view (SPIn-NeRF's `test_label/`):
    /// the region the bbox scores are computed in. Kept apart from `mask_path`, which marks
    /// objects visible in the image.
    #[serde(default)]
    pub test_mask_path: Option<PathBuf>,
    pub split: Split,
    /// Near/far depth bounds when the source gives them (LLFF).
    pub near_far: Option<(f64, f64)>,
}

/// A sparse 3D point (COLMAP `points3D`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenePoint {
    pub id: u64,
    pub xyz: Point3<f64>,
    pub rgb: [u8; 3],
    pub error: f64,
}

/// Where a scene's poses were read from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    ColmapText,
    ColmapBinary,
    LlffPosesBounds,
    Nerfstudio,
    InMemory,
}

/// A loaded scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub root: PathBuf,
    /// The image folder in use (e.g. `root/images_4`).
    pub image_dir: PathBuf,
    pub pose_source: PoseSource,
    pub cameras: BTreeMap<u32, Camera>,
    /// Views sorted by name.
    pub views: Vec<View>,
    pub points: Vec<ScenePoint>,
    /// What the loader decided about the input files, for `homer info` and the run records.
    #[serde(default)]
    pub notes: LoadNotes,
}

/// What the loader found and decided about a scene's files beyond poses and cameras.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadNotes {
    /// One entry per mask folder found (`label/`, `test_label/`).
    pub masks: Vec<MaskFolderNote>,
    /// Views turned upright by their EXIF orientation: (view name, what was done).
    pub oriented: Vec<(String, String)>,
}

/// How one mask folder was paired with the views.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaskFolderNote {
    pub folder: PathBuf,
    /// `removal masks` (`label/`) or `test-view masks` (`test_label/`).
    pub role: String,
    pub paired_by: crate::image::PairedBy,
    /// Views given a mask, of `views` the folder was paired with.
    pub found: usize,
    pub views: usize,
    /// Masks resized to their view (within 2 % of its size).
    pub resized: usize,
    /// Files in the folder no view took.
    pub unpaired: usize,
    /// One line, as `homer info` prints it.
    pub description: String,
}

impl Scene {
    pub fn camera(&self, view: &View) -> &Camera {
        // Loaders check every view's camera id, so a miss here is a bug, not bad input.
        &self.cameras[&view.camera_id]
    }

    pub fn train_views(&self) -> impl Iterator<Item = &View> {
        self.views.iter().filter(|v| v.split == Split::Train)
    }

    pub fn test_views(&self) -> impl Iterator<Item = &View> {
        self.views.iter().filter(|v| v.split == Split::Test)
    }

    pub fn view_by_name(&self, name: &str) -> Option<&View> {
        self.views.iter().find(|v| v.name == name)
    }
}
