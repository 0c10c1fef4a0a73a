//! The page's Remove: the pipeline's own removal (`pipeline::remove`), with the scene's cameras
//! and points as `homer remove` has them, so the page writes exactly what `homer remove --out OUT`
//! writes (OUT/inpainted, OUT/masks, OUT/report.json,
//! OUT/report.html). Tests hand the server other [`Remover`]s to exercise failures.

use std::path::{Path, PathBuf};

use super::{JobProgress, RemoveOutcome, Remover};
use crate::config::Config;
use crate::homm::Prompts;
use crate::image::RgbImage;
use crate::inpaint::FillGeometry;
use crate::pipeline::remove::remove_and_write;
use crate::pipeline::views::mask_file_name;
use crate::points::PointsOrigin;
use crate::report::RunReport;

/// `homer remove` for the page, with the run's configuration.
pub struct PipelineRemover {
    pub config: Config,
    /// The points the page triangulated for the check by the cameras, if it did
    /// (`Workspace::complete_points_for_the_check`), recorded as `homer remove` records them.
    pub check_points: Option<PointsOrigin>,
}

impl Remover for PipelineRemover {
    fn remove(
        &self,
        images: &[RgbImage],
        names: &[String],
        geometry: Option<&FillGeometry>,
        prompts: &Prompts,
        out: &Path,
        progress: &JobProgress,
    ) -> Result<RemoveOutcome, Box<dyn std::error::Error + Send + Sync>> {
        let mut report = RunReport::new("remove", &self.config);
        report.metric("started_from", "homer prompt");
        if let Some(origin) = &self.check_points {
            report.metric("check_points", origin);
        }
        progress.phase(&format!(
            "removing from {} views: masks (HoMM), then inpainting",
            names.len()
        ));
        let outcome = remove_and_write(
            &self.config,
            images,
            names,
            prompts,
            geometry,
            None,
            out,
            &mut report,
        )?;
        progress.phase("writing the report");
        report.write(&out.join("report.json"))?;
        let removal = &outcome.removal;
        let inpainted = removal
            .masks
            .view_names
            .iter()
            .map(|n| (n.clone(), Path::new("inpainted").join(mask_file_name(n))))
            .collect();
        Ok(RemoveOutcome {
            inpainted,
            report: Some(PathBuf::from("report.json")),
            // `homer remove` trains nothing; the page suggests `homer train --prompts`.
            model: None,
            message: format!(
                "{} views → {} (masks {:.1} s, inpainting {:.1} s)",
                names.len(),
                out.display(),
                removal.masks_seconds,
                removal.inpaint_seconds
            ),
        })
    }
}
