//! HoMM's masks as a pipeline stage: the configured matcher and segmenter, the propagation over
//! the views, the comparison with the scene's own masks, and the masks written as `homer masks`
//! lays them out (`union/`, `object_<k>/`, `prompts.json`, `summary.json`). `homer remove`, the
//! prompt page's removal and `homer train --prompts` write their masks through here too.

use std::path::Path;

use serde::Serialize;

use super::error::{PipelineError, bail};
use super::models::{homm_matcher, segmenter, session_options};
use super::views::{LoadedViews, mask_file_name};
use crate::config::Config;
use crate::homm::{self, MaskPropagation, Prompts};
use crate::report::RunReport;
use crate::scene::Scene;

/// IoU of the propagated masks against the scene's own (the source view excluded).
#[derive(Clone, Debug, Serialize)]
pub struct Evaluation {
    pub mean: f64,
    pub worst: f64,
    pub worst_view: String,
    pub per_view: Vec<(String, f64)>,
}

/// What `homer masks` did.
pub struct MasksOutcome {
    pub propagation: MaskPropagation,
    pub evaluation: Option<Evaluation>,
    /// Views whose status asks for a review.
    pub flagged: usize,
    pub mean_ms_per_view: f64,
}

/// `homer masks`: propagates the prompts over `views`, compares with the scene's masks when
/// `evaluate`, writes everything under `masks_dir` (with `run.json`).
pub fn propagate_and_write(
    config: &Config,
    views: &LoadedViews,
    evaluate: bool,
    masks_dir: &Path,
    report: &mut RunReport,
) -> Result<MasksOutcome, PipelineError> {
    let cfg = &config.homm;
    let session = session_options(cfg);
    let matcher = homm_matcher(cfg, &session)?;
    let built = segmenter(cfg, &session)?;
    report.metric("segmenter", &built.choice);
    let segmenter = built.segmenter;
    tracing::info!(
        "{} views, matcher {}, segmenter {}",
        views.names.len(),
        matcher.name(),
        segmenter.name()
    );
    let mut propagation = report.stage("propagate", || {
        homm::propagate_masks(
            &views.images,
            &views.names,
            &views.prompts,
            matcher.as_ref(),
            segmenter.as_ref(),
            cfg,
        )
    })?;
    if cfg.posed.enabled {
        let geometry = super::points::removal_geometry(config, views, report)?;
        let source = views.indices[propagation.source_index];
        let posed = report.stage("posed_check", || {
            homm::check_where_posed(
                &views.images,
                &geometry.cameras,
                &geometry.points,
                views.scene.views[source].near_far,
                &mut propagation,
                segmenter.as_ref(),
                cfg,
            )
        })?;
        propagation.posed = posed;
    }
    let evaluation = if evaluate {
        Some(evaluate_against_scene(
            &views.scene,
            &views.indices,
            &propagation,
        )?)
    } else {
        None
    };
    report.stage("write", || {
        write_masks(
            &propagation,
            &views.prompts,
            matcher.name(),
            segmenter.name(),
            evaluation.as_ref(),
            masks_dir,
        )
    })?;
    let flagged = propagation
        .view_status
        .iter()
        .filter(|s| !s.is_ok())
        .count();
    report.metric("views", propagation.view_names.len());
    report.metric("flagged_views", flagged);
    let mean_ms_per_view: f64 = propagation
        .view_status
        .iter()
        .map(|s| s.matching_ms + s.segmentation_ms)
        .sum::<f64>()
        / propagation.view_status.len() as f64;
    report.metric("mean_ms_per_view", mean_ms_per_view);
    if let Some(e) = &evaluation {
        report.metric("iou_mean", e.mean);
        report.metric("iou_worst", e.worst);
    }
    report.write(&masks_dir.join("run.json"))?;
    Ok(MasksOutcome {
        propagation,
        evaluation,
        flagged,
        mean_ms_per_view,
    })
}

/// Writes HoMM's masks as `homer masks` lays them out: `masks_dir/union/<name>.png`,
/// `masks_dir/object_<k>/<name>.png`, `masks_dir/prompts.json` and `masks_dir/summary.json`.
pub fn write_masks(
    result: &MaskPropagation,
    prompts: &Prompts,
    matcher: &str,
    segmenter: &str,
    evaluation: Option<&Evaluation>,
    masks_dir: &Path,
) -> Result<(), PipelineError> {
    let union_dir = masks_dir.join("union");
    crate::fsutil::ensure_dir(&union_dir)?;
    for (v, name) in result.view_names.iter().enumerate() {
        let file = mask_file_name(name);
        crate::image::save_mask(&result.union_masks[v], &union_dir.join(&file))?;
        for (k, m) in result.object_masks[v].iter().enumerate() {
            let dir = masks_dir.join(format!("object_{k}"));
            crate::fsutil::ensure_dir(&dir)?;
            crate::image::save_mask(m, &dir.join(&file))?;
        }
    }
    crate::fsutil::write_json_atomic(&masks_dir.join("prompts.json"), prompts)?;
    let summary = serde_json::json!({
        "evaluation": evaluation,
        "source_view": result.view_names[result.source_index],
        "matcher": matcher,
        "segmenter": segmenter,
        // Views to review: a homography that fell back, a refined mask far from its warped
        // mask (homm.flag_refined_iou), the coarse mask kept, or an empty source segmentation.
        "flagged_views": result.view_status.iter().filter(|s| !s.is_ok()).map(|s| &s.view).collect::<Vec<_>>(),
        "views": result.view_status,
        // The objects' planes from the cameras and the views they re-segmented (homm.posed).
        "posed": result.posed,
        "pairs": result.pair_homographies.iter().map(|h| h.as_ref().map(|h| {
            let m = h.matrix();
            (0..3).map(|r| (0..3).map(|c| m[(r, c)]).collect::<Vec<f64>>()).collect::<Vec<_>>()
        })).collect::<Vec<_>>(),
    });
    crate::fsutil::write_json_atomic(&masks_dir.join("summary.json"), &summary)?;
    Ok(())
}

/// IoU of each non-source view's union mask against the scene's mask of that view.
pub fn evaluate_against_scene(
    scene: &Scene,
    indices: &[usize],
    result: &MaskPropagation,
) -> Result<Evaluation, PipelineError> {
    let mut per_view = Vec::new();
    for (v, &i) in indices.iter().enumerate() {
        if v == result.source_index {
            continue;
        }
        if let Some(truth) = scene.load_mask(i)? {
            per_view.push((
                result.view_names[v].clone(),
                result.union_masks[v].iou(&truth),
            ));
        }
    }
    if per_view.is_empty() {
        bail!("--evaluate: the scene has no masks for the propagated views");
    }
    let mean = per_view.iter().map(|p| p.1).sum::<f64>() / per_view.len() as f64;
    let (worst_view, worst) = per_view
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .cloned()
        .unwrap_or_default();
    Ok(Evaluation {
        mean,
        worst,
        worst_view,
        per_view,
    })
}
