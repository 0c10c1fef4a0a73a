//! A render's depth maps as files, beside its colour frames:
//!
//! ```text
//! OUT/<stem>.png                 colour frame (when rgb is asked for)
//! OUT/depth/<stem>.png           16-bit grey, value = round(z × scale), 0 = no surface
//! OUT/depth/preview/<stem>.png   colour-mapped preview (near bright yellow → far dark purple)
//! OUT/depth/depth.json           the scale, units, method and every frame's range
//! ```
//!
//! The format is `image::depth`'s (its header says why this scale and this threshold). A folder
//! of its own rather than `<stem>_depth.png` beside the frames: `homer eval` pairs the files of a
//! render folder with the ground truth by stem, and reads only that folder's own files, so a
//! depth file there would be a render without a ground truth; here each depth map keeps its
//! frame's stem, so depth folders pair with each other the same way. `depth.json` is written
//! before the first frame and again after the last, so a depth file never exists without the
//! record of what its numbers mean.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::fsutil::{self, WriteError};
use crate::image::depth::{DepthMap, MIN_ALPHA, save_depth16};
use crate::image::{ImageIoError, RgbImage, save_rgb};

/// The folder under a render's output folder.
pub const DIR: &str = "depth";
/// The previews' folder under [`DIR`].
pub const PREVIEW_DIR: &str = "preview";
/// The record's name under [`DIR`].
pub const RECORD: &str = "depth.json";

#[derive(Debug, thiserror::Error)]
pub enum DepthWriteError {
    #[error("depth scale {0} must be a positive finite number (file value per scene unit)")]
    Scale(f32),
    #[error(transparent)]
    Image(#[from] ImageIoError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// How a model's depth is computed, for the record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthMethod {
    Splats,
    Nerf,
}

impl DepthMethod {
    fn describe(self) -> &'static str {
        match self {
            DepthMethod::Splats => {
                "splats: alpha-weighted camera-space z of the splat centres, sum(w_i z_i) / \
                 sum(w_i) with w_i the blending weights (gsplat's expected depth, ED)"
            }
            DepthMethod::Nerf => {
                "nerf: expected ray distance sum(w_i t_i) / sum(w_i) over the field's samples \
                 (nerfstudio's expected depth, normalised by the accumulation), in scene units, \
                 times the cosine to the optical axis to give camera-space z"
            }
        }
    }
}

/// One frame in the record.
#[derive(Clone, Debug, Serialize)]
pub struct DepthFrame {
    /// Relative to the depth folder.
    pub file: String,
    pub preview: String,
    /// The preview's near and far (2nd and 98th percentiles), scene units; absent without a
    /// surface.
    pub preview_near: Option<f32>,
    pub preview_far: Option<f32>,
    /// Share of the pixels with a surface.
    pub surface_fraction: f64,
    /// Pixels deeper than 65535 / scale, written as 65535.
    pub saturated_pixels: usize,
}

/// `depth.json`: what the files mean.
#[derive(Clone, Debug, Serialize)]
pub struct DepthRecord {
    pub format: &'static str,
    pub value: &'static str,
    /// File value per scene unit of depth.
    pub scale: f32,
    pub units: &'static str,
    pub method: &'static str,
    /// Pixels whose accumulated opacity is below this are 0 (no surface).
    pub min_alpha: f32,
    pub preview: &'static str,
    pub frames: Vec<DepthFrame>,
}

/// Writes a render's depth maps and their record (see the module header).
pub struct DepthWriter {
    dir: PathBuf,
    record: DepthRecord,
}

impl DepthWriter {
    /// Prepares `out/depth/` for depth maps at `scale` computed by `method`.
    pub fn new(out: &Path, scale: f32, method: DepthMethod) -> Result<Self, DepthWriteError> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(DepthWriteError::Scale(scale));
        }
        let dir = out.join(DIR);
        fsutil::ensure_dir(&dir.join(PREVIEW_DIR))?;
        let writer = Self {
            dir,
            record: DepthRecord {
                format: "16-bit grey PNG, one channel",
                value: "round(depth × scale); 0 = no surface; 65535 = at or beyond 65535 / scale",
                scale,
                units: "the units of the scene's camera poses (metres if the poses are)",
                method: method.describe(),
                min_alpha: MIN_ALPHA,
                preview: "viridis per frame from its 2nd (near, bright yellow) to 98th (far, \
                          dark purple) depth percentile; black = no surface",
                frames: Vec::new(),
            },
        };
        writer.write_record()?;
        Ok(writer)
    }

    fn write_record(&self) -> Result<(), WriteError> {
        fsutil::write_json_atomic(&self.dir.join(RECORD), &self.record)
    }

    /// Writes frame `name` (a `<stem>.png` file name) and returns its preview.
    pub fn write(&mut self, name: &str, map: &DepthMap) -> Result<RgbImage, DepthWriteError> {
        let stats = save_depth16(map, self.record.scale, &self.dir.join(name))?;
        let (preview, range) = map.preview();
        let preview_name = format!("{PREVIEW_DIR}/{name}");
        save_rgb(&preview, &self.dir.join(&preview_name))?;
        if stats.saturated_pixels > 0 {
            tracing::warn!(
                "{name}: {} pixels are deeper than {:.3} scene units and saturate the 16-bit \
                 depth file; a smaller --depth-scale keeps them",
                stats.saturated_pixels,
                u16::MAX as f32 / self.record.scale
            );
        }
        self.record.frames.push(DepthFrame {
            file: name.to_string(),
            preview: preview_name,
            preview_near: range.map(|r| r.0),
            preview_far: range.map(|r| r.1),
            surface_fraction: stats.surface_pixels as f64 / map.depth.len().max(1) as f64,
            saturated_pixels: stats.saturated_pixels,
        });
        Ok(preview)
    }

    /// Rewrites the record with every frame and returns it (for a run record).
    pub fn finish(self) -> Result<DepthRecord, DepthWriteError> {
        self.write_record()?;
        Ok(self.record)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::depth::{DEFAULT_SCALE, load_depth16};

    #[test]
    fn frames_and_the_record_land_in_the_depth_folder() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            DepthWriter::new(dir.path(), 0.0, DepthMethod::Splats),
            Err(DepthWriteError::Scale(_))
        ));
        let mut w = DepthWriter::new(dir.path(), DEFAULT_SCALE, DepthMethod::Nerf).unwrap();
        let record = dir.path().join("depth/depth.json");
        assert!(record.is_file(), "the record comes before the frames");
        let map = DepthMap {
            width: 2,
            height: 2,
            depth: vec![Some(1.0), Some(3.0), None, Some(100.0)],
        };
        let preview = w.write("view_001.png", &map).unwrap();
        assert_eq!(preview.dimensions(), (2, 2));
        let done = w.finish().unwrap();
        assert_eq!(done.frames.len(), 1);
        assert_eq!(done.frames[0].saturated_pixels, 1);
        assert!((done.frames[0].surface_fraction - 0.75).abs() < 1e-12);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&record).unwrap()).unwrap();
        assert_eq!(json["scale"], 1000.0);
        assert_eq!(json["frames"][0]["file"], "view_001.png");
        assert!(json["method"].as_str().unwrap().starts_with("nerf"));
        let back = load_depth16(&dir.path().join("depth/view_001.png"), 1000.0).unwrap();
        assert_eq!(back.get(1, 0), Some(3.0));
        assert!(dir.path().join("depth/preview/view_001.png").is_file());
    }
}
