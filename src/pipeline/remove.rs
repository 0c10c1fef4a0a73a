//! The removal as a pipeline stage: the configured matcher, segmenter and inpainter, HoMM's masks
//! and the fills of every view, written as `homer remove` lays them out (`inpainted/<image>.png`,
//! `masks/`, `report.html`; the caller writes the run record). `homer remove`, `homer train
//! --prompts`, `homer demo` and the prompt page's Remove all run this one function, so they write
//! the same files, and the result stays in memory for training.

use std::path::Path;
use std::time::Instant;

use super::error::{Context, PipelineError};
use super::masks::write_masks;
use super::models::{build_inpainter, homm_matcher, segmenter, session_options};
use super::views::mask_file_name;
use crate::compute::ComputeDevice;
use crate::config::Config;
use crate::homm::Prompts;
use crate::image::RgbImage;
use crate::inpaint::{self, FillGeometry, Removal};
use crate::report::{RunReport, StageTiming};
use crate::train::TrainInput;

/// A removal and its one-line account.
pub struct RemovalOutcome {
    pub removal: Removal,
    /// Mean fraction of the masked pixels that had to be invented (not seen in another view).
    pub mean_fraction_invented: f64,
}

impl RemovalOutcome {
    /// "N views → OUT (masks …, inpainting …, … % of masked pixels invented)".
    pub fn summary_line(&self, out: &Path) -> String {
        format!(
            "{} views → {} (masks {:.1} s, inpainting {:.1} s, {:.1} % of masked pixels invented)",
            self.removal.fill.reports.len(),
            out.display(),
            self.removal.masks_seconds,
            self.removal.inpaint_seconds,
            100.0 * self.mean_fraction_invented
        )
    }
}

/// Builds the matcher, segmenter and inpainter the configuration names, removes the prompted
/// objects from `images` and writes the inpainted views, the masks and `report.html` under
/// `out`. Timings and per-view records go into `report`. `geometry` (the views' cameras and
/// the scene's points) lets `inpaint.propagation = "depth"` carry fills in 3D. `training` (the
/// training views, in the order of `images`, and the device they train on) lets `inpaint.seen`
/// reconstruct first and fill only what no other view saw (`pipeline::reveal`).
#[allow(clippy::too_many_arguments)]
pub fn remove_and_write(
    config: &Config,
    images: &[RgbImage],
    names: &[String],
    prompts: &Prompts,
    geometry: Option<&FillGeometry>,
    training: Option<(&TrainInput, &ComputeDevice)>,
    out: &Path,
    report: &mut RunReport,
) -> Result<RemovalOutcome, PipelineError> {
    // A killed earlier run into `out` may have left temporaries; its complete files are simply
    // rewritten below (the removal is deterministic), so the folder ends as a clean run's.
    crate::fsutil::remove_stale_temps(out);
    let session = session_options(&config.homm);
    let matcher = homm_matcher(&config.homm, &session)?;
    let built = segmenter(&config.homm, &session)?;
    let segmenter = built.segmenter;
    let built_inpainter =
        build_inpainter(&config.inpaint, &session).context("setting up the inpainter")?;
    built_inpainter.choice.log();
    let inpainter = &built_inpainter.inpainter;
    report.metric("segmenter", &built.choice);
    tracing::info!(
        "{} views, matcher {}, segmenter {}, inpainter {}",
        names.len(),
        matcher.name(),
        segmenter.name(),
        inpainter.name()
    );
    let start = Instant::now();
    let masks = inpaint::remove_masks(
        images,
        names,
        prompts,
        matcher.as_ref(),
        segmenter.as_ref(),
        &config.homm,
        geometry,
    )?;
    let masks_seconds = start.elapsed().as_secs_f64();
    report.timings.push(StageTiming {
        stage: "masks".to_string(),
        seconds: masks_seconds,
    });
    let revealed = match training {
        Some((input, device)) if config.inpaint.seen.enabled => {
            Some(report.stage("seen by other views", || {
                super::reveal::reveal_seen(config, input, &masks.union_masks, device)
            })?)
        }
        _ => {
            if config.inpaint.seen.enabled {
                tracing::warn!(
                    "inpaint.seen needs a training run (homer train --prompts); this removal \
                     fills every masked pixel"
                );
            }
            None
        }
    };
    let start = Instant::now();
    let (fill_images, seen) = match &revealed {
        Some(r) => (r.images.as_slice(), Some(r.seen.as_slice())),
        None => (images, None),
    };
    let fill = inpaint::fill_masked(
        fill_images,
        &masks,
        seen,
        inpainter.as_ref(),
        &config.inpaint,
        geometry,
    )?;
    let inpaint_seconds = start.elapsed().as_secs_f64();
    report.timings.push(StageTiming {
        stage: "inpaint".to_string(),
        seconds: inpaint_seconds,
    });
    if let Some(r) = &revealed {
        report.metric("inpaint_seen", &r.record);
    }
    let removal = Removal {
        masks,
        fill,
        seen: revealed.map(|r| r.seen),
        masks_seconds,
        inpaint_seconds,
    };

    report.stage("write", || -> Result<(), PipelineError> {
        write_masks(
            &removal.masks,
            prompts,
            matcher.name(),
            segmenter.name(),
            None,
            &out.join("masks"),
        )?;
        if let Some(seen) = &removal.seen {
            let dir = out.join("seen");
            crate::fsutil::ensure_dir(&dir)?;
            for (name, mask) in removal.masks.view_names.iter().zip(seen) {
                let path = dir.join(mask_file_name(name));
                crate::image::save_mask(mask, &path)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
        }
        let dir = out.join("inpainted");
        crate::fsutil::ensure_dir(&dir)?;
        for (name, image) in removal.masks.view_names.iter().zip(&removal.fill.images) {
            let path = dir.join(mask_file_name(name));
            crate::image::save_rgb(image, &path)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    })?;
    let reports = &removal.fill.reports;
    let invented = reports.iter().map(|r| r.fraction_invented).sum::<f64>() / reports.len() as f64;
    report.metric("views", reports.len());
    report.metric("inpainter", &built_inpainter.choice);
    if let Some(check) = &built_inpainter.fill_check {
        report.metric("inpaint_fill_check", check.summary());
    }
    if let Some(chosen) = &built_inpainter.chosen {
        report.metric("inpaint_candidates", chosen.choices());
    }
    report.metric("mean_fraction_invented", invented);
    report.metric("propagation", config.inpaint.propagation);
    report.metric("view_fill", reports);
    report.metric("mask_status", &removal.masks.view_status);
    report.metric("mask_posed_check", &removal.masks.posed);
    super::pages::removal_page(out, images, &removal, report)?;
    Ok(RemovalOutcome {
        removal,
        mean_fraction_invented: invented,
    })
}
