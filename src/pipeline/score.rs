//! Scoring a trained field's held-out views, written once for both backends: the scene's
//! SPIn-NeRF test masks (`test_label/`) for the box protocol, the renders as written (8-bit PNG)
//! against the views' images, and `metrics.json`, whose keys the two backends share.

use std::path::Path;

use super::error::{PipelineError, bail};
use super::views::render_name;
use crate::eval::EvalScores;
use crate::image::Mask;
use crate::report::RunReport;

/// The SPIn-NeRF evaluation mask (`test_label/`) of each test view of `scene`, in split order.
pub fn test_masks(scene: &crate::scene::Scene) -> Result<Vec<Option<Mask>>, PipelineError> {
    let mut out = Vec::new();
    for (i, v) in scene.views.iter().enumerate() {
        if v.split != crate::scene::Split::Test {
            continue;
        }
        // Paired at load (by name, else by order for SPIn-NeRF's `out_00001.png` …) and
        // fitted to the view's size.
        out.push(scene.load_test_mask(i)?);
    }
    Ok(out)
}

/// Scores the written renders of `test_views` (with `masks[i]` for view i) with the `[eval]`
/// configuration.
pub fn score_test_renders(
    test_views: &[crate::train::TrainView],
    masks: &[Option<Mask>],
    render_dir: &Path,
    cfg: &crate::eval::EvalConfig,
) -> Result<EvalScores, PipelineError> {
    let views: Vec<_> = test_views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            (
                v.name.clone(),
                render_dir.join(render_name(&v.name)),
                &v.image,
                masks.get(i).and_then(Option::as_ref),
            )
        })
        .collect();
    Ok(crate::eval::score_render_files(&views, cfg, true)?)
}

/// Completes a training's `metrics.json`: the shared protocol line, the test views' scores
/// (`per_view`, `scores`, and the summary keys psnr, ssim, lpips, bbox_*, fid, kid: null where
/// there are no test views), writes it to `OUT/metrics.json` and copies the scalar entries into
/// the run record. Both backends report through here, so their files agree key for key.
pub fn write_train_metrics(
    out: &Path,
    metrics: &mut serde_json::Value,
    scores: &EvalScores,
    test_views: usize,
    report: &mut RunReport,
) -> Result<(), PipelineError> {
    let serde_json::Value::Object(map) = metrics else {
        bail!("training metrics must be a JSON object");
    };
    map.insert(
        "protocol".into(),
        "held-out test views, rendered PNG (8-bit) against the source image; full image and inside the bounding box of the view's mask (see scores.protocol)".into(),
    );
    map.insert("test_views".into(), test_views.into());
    map.insert("per_view".into(), serde_json::to_value(&scores.images)?);
    map.insert("scores".into(), serde_json::to_value(scores)?);
    map.extend(scores.summary().into_iter().map(|(k, v)| {
        (
            k,
            if test_views == 0 {
                serde_json::Value::Null
            } else {
                v
            },
        )
    }));
    crate::fsutil::write_json_atomic(&out.join("metrics.json"), metrics)?;
    if let serde_json::Value::Object(map) = &*metrics {
        for (k, v) in map {
            if k != "per_view" && k != "scores" {
                report.metric(k, v);
            }
        }
    }
    Ok(())
}
