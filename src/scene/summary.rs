//! A printable, serialisable digest of a loaded scene (for `homer info` and run reports).

use std::fmt;
use std::path::PathBuf;

use serde::Serialize;

use super::split::SplitRule;
use super::{MaskFolderNote, PoseSource, Scene};

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraSummary {
    pub id: u32,
    pub model: &'static str,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: Vec<f64>,
    pub views: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneSummary {
    pub root: PathBuf,
    pub image_dir: PathBuf,
    pub pose_source: PoseSource,
    pub views: usize,
    pub train_views: usize,
    pub test_views: usize,
    pub split_rule: SplitRule,
    /// Common image size (every loaded scene has one).
    pub resolution: Option<(u32, u32)>,
    pub cameras: Vec<CameraSummary>,
    pub views_with_masks: usize,
    /// How each mask folder found (`label/`, `test_label/`) was paired with the views.
    pub mask_folders: Vec<MaskFolderNote>,
    /// Views turned upright by their EXIF orientation: (name, what was done).
    pub oriented_views: Vec<(String, String)>,
    pub points: usize,
    /// Where splat training's initial points come from under the default `gs.init = "auto"`.
    pub points_source: String,
    /// Near/far range over all views, when the source gives bounds.
    pub near_far: Option<(f64, f64)>,
}

impl Scene {
    pub fn summary(&self) -> SceneSummary {
        let cameras: Vec<CameraSummary> = self
            .cameras
            .values()
            .map(|c| CameraSummary {
                id: c.id,
                model: c.model.colmap_name(),
                width: c.width,
                height: c.height,
                fx: c.fx(),
                fy: c.fy(),
                cx: c.cx(),
                cy: c.cy(),
                distortion: c.distortion().to_vec(),
                views: self.views.iter().filter(|v| v.camera_id == c.id).count(),
            })
            .collect();
        let (train_views, test_views) = super::split_counts(self);
        let near_far = self
            .views
            .iter()
            .filter_map(|v| v.near_far)
            .reduce(|(n0, f0), (n1, f1)| (n0.min(n1), f0.max(f1)));
        SceneSummary {
            root: self.root.clone(),
            image_dir: self.image_dir.clone(),
            pose_source: self.pose_source,
            views: self.views.len(),
            train_views,
            test_views,
            split_rule: self.split_rule(),
            resolution: cameras.first().map(|c| (c.width, c.height)),
            cameras,
            views_with_masks: self.views.iter().filter(|v| v.mask_path.is_some()).count(),
            mask_folders: self.notes.masks.clone(),
            oriented_views: self.notes.oriented.clone(),
            points: self.points.len(),
            points_source: if self.points.is_empty() {
                "none in the scene: splat training triangulates its own from matches between \
                 the training views (gs.init = \"auto\"; `homer points` writes them)"
                    .into()
            } else {
                "the scene's COLMAP points3D".into()
            },
            near_far,
        }
    }
}

impl fmt::Display for SceneSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "scene        {}", self.root.display())?;
        writeln!(f, "images       {}", self.image_dir.display())?;
        writeln!(f, "pose source  {:?}", self.pose_source)?;
        writeln!(
            f,
            "views        {} ({} train, {} test; split by {:?})",
            self.views, self.train_views, self.test_views, self.split_rule
        )?;
        if let Some((w, h)) = self.resolution {
            writeln!(f, "resolution   {w}×{h}")?;
        }
        for c in &self.cameras {
            write!(
                f,
                "camera {:<5} {} {}×{} fx={:.3} fy={:.3} cx={:.3} cy={:.3}",
                c.id, c.model, c.width, c.height, c.fx, c.fy, c.cx, c.cy
            )?;
            if !c.distortion.is_empty() {
                write!(f, " distortion={:?}", c.distortion)?;
            }
            writeln!(f, " ({} views)", c.views)?;
        }
        if let Some((near, far)) = self.near_far {
            writeln!(f, "near/far     {near:.4} .. {far:.4}")?;
        }
        writeln!(
            f,
            "masks        {} of {} views",
            self.views_with_masks, self.views
        )?;
        for m in &self.mask_folders {
            let folder = m.folder.file_name().map_or_else(
                || m.folder.display().to_string(),
                |n| n.to_string_lossy().into(),
            );
            writeln!(f, "  {folder}/  {}: {}", m.role, m.description)?;
        }
        if let Some((name, what)) = self.oriented_views.first() {
            writeln!(
                f,
                "orientation  {} views turned upright by their EXIF orientation (e.g. {name}: {what})",
                self.oriented_views.len()
            )?;
        }
        write!(f, "points       {} ({})", self.points, self.points_source)
    }
}
