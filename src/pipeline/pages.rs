//! The sections of `report.html` that `homer remove`, `homer train` and `homer demo` share,
//! built from what each stage has in hand (`report::html` does the page itself).

use std::path::Path;

use super::error::{Context, PipelineError};
use super::views::render_name;
use crate::eval::EvalScores;
use crate::image::{Mask, RgbImage};
use crate::inpaint::Removal;
use crate::render::depth;
use crate::report::RunReport;
use crate::report::html::{Report, Series, cell, mask_overlay};

/// The metric table of a scored set of test views: means, then one row per view.
pub fn scores_table(page: &mut Report, scores: &EvalScores) {
    let mut rows = vec![
        vec![
            "mean (full image)".into(),
            cell(Some(scores.mean_psnr), 2),
            cell(Some(scores.mean_ssim), 4),
            cell(scores.mean_lpips, 4),
        ],
        vec![
            "mean (mask bbox)".into(),
            cell(scores.mean_bbox_psnr, 2),
            cell(scores.mean_bbox_ssim, 4),
            cell(scores.mean_bbox_lpips, 4),
        ],
    ];
    for v in &scores.images {
        rows.push(vec![
            v.name.clone(),
            cell(Some(v.psnr), 2),
            cell(Some(v.ssim), 4),
            cell(v.lpips, 4),
        ]);
    }
    page.table(
        "Held-out views: PSNR / SSIM / LPIPS",
        &["view", "PSNR (dB)", "SSIM", "LPIPS"],
        rows,
    );
    page.table(
        "Set scores: FID / KID (renders vs ground truth)",
        &["images", "count", "FID", "KID"],
        vec![
            vec![
                "full images".into(),
                scores.fid_full.images.to_string(),
                cell(scores.fid_full.fid, 2),
                cell(scores.fid_full.kid, 5),
            ],
            vec![
                "mask-box crops".into(),
                scores.fid_bbox.images.to_string(),
                cell(scores.fid_bbox.fid, 2),
                cell(scores.fid_bbox.kid, 5),
            ],
        ],
    );
    page.text(&format!(
        "Protocol: {}; {}. PSNR: {}. SSIM: {}. LPIPS: {}. FID: {}. KID: {}.",
        scores.protocol.full_image,
        scores.protocol.bbox,
        scores.protocol.psnr,
        scores.protocol.ssim,
        scores.protocol.lpips,
        scores.protocol.fid,
        scores.protocol.kid
    ));
    for line in &scores.absent {
        page.text(&format!("Absent: {line}"));
    }
}

/// Training curves (loss, PSNR, splat count against step) from the run record's history.
pub fn curves(page: &mut Report, history: &serde_json::Value) -> Result<(), PipelineError> {
    let Some(steps) = history.as_array() else {
        return Ok(());
    };
    let series = |key: &str, name: &str| Series {
        name: name.to_string(),
        points: steps
            .iter()
            .filter_map(|s| Some((s["step"].as_f64()?, s[key].as_f64()?)))
            .collect(),
    };
    page.plots(
        "Training curves",
        "step",
        &[
            series("loss", "loss"),
            series("psnr", "training PSNR (dB)"),
            series("splats", "splats"),
        ],
    )
    .context("drawing the training curves")?;
    Ok(())
}

/// Per view: the input, its mask over it, the inpainted result (and the truth when known).
pub fn removal_grid(
    page: &mut Report,
    names: &[String],
    inputs: &[RgbImage],
    masks: &[Mask],
    inpainted: &[RgbImage],
    truth: Option<&[RgbImage]>,
) -> Result<(), PipelineError> {
    let mut rows = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let (Some(input), Some(mask), Some(out)) = (inputs.get(i), masks.get(i), inpainted.get(i))
        else {
            continue;
        };
        let mut cells = vec![
            Some(input.clone()),
            Some(mask_overlay(input, mask)),
            Some(out.clone()),
        ];
        if let Some(t) = truth {
            cells.push(t.get(i).cloned());
        }
        rows.push((name.clone(), cells));
    }
    let mut columns = vec!["input", "mask overlay", "inpainted"];
    if truth.is_some() {
        columns.push("ground truth");
    }
    page.grid("Removal, per view", &columns, rows)
        .context("writing the removal thumbnails")?;
    Ok(())
}

/// Per test view: the render beside the ground truth (with the view's mask box drawn on it).
pub fn test_grid(
    page: &mut Report,
    views: &[(String, RgbImage, RgbImage, Option<Mask>)],
) -> Result<(), PipelineError> {
    let rows = views
        .iter()
        .map(|(name, render, gt, mask)| {
            let gt_shown = match mask {
                Some(m) => mask_overlay(gt, m),
                None => gt.clone(),
            };
            (name.clone(), vec![Some(render.clone()), Some(gt_shown)])
        })
        .collect();
    page.grid(
        "Held-out views: render / ground truth (mask overlaid)",
        &["render", "ground truth"],
        rows,
    )
    .context("writing the test-view thumbnails")?;
    Ok(())
}

/// The depth previews under `depth_root/depth/` (`render::depth`), each beside its colour frame
/// in `frames_dir` when there is one, and a line on what the 16-bit files hold, naming their
/// folder as `shown_as` (relative to the page). Nothing when there is no depth record.
pub fn depth_grid(
    page: &mut Report,
    depth_root: &Path,
    frames_dir: &Path,
    shown_as: &str,
) -> Result<usize, PipelineError> {
    let dir = depth_root.join(depth::DIR);
    let record_path = dir.join(depth::RECORD);
    let Ok(text) = std::fs::read_to_string(&record_path) else {
        return Ok(0);
    };
    let record: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("reading {}", record_path.display()))?;
    let frames = record["frames"].as_array().cloned().unwrap_or_default();
    let mut rows = Vec::with_capacity(frames.len());
    for f in &frames {
        let (Some(file), Some(preview)) = (f["file"].as_str(), f["preview"].as_str()) else {
            continue;
        };
        let preview = crate::image::load_rgb(&dir.join(preview))?;
        let render = crate::image::load_rgb(&frames_dir.join(file)).ok();
        let stem = Path::new(file)
            .file_stem()
            .map_or(file.into(), |s| s.to_string_lossy());
        rows.push((stem.into_owned(), vec![render, Some(preview)]));
    }
    if rows.is_empty() {
        return Ok(0);
    }
    let shown = rows.len();
    page.grid(
        "Depth",
        &["render", "depth (near yellow → far purple)"],
        rows,
    )
    .context("writing the depth thumbnails")?;
    let range = frames
        .first()
        .and_then(|f| Some((f["preview_near"].as_f64()?, f["preview_far"].as_f64()?)))
        .map_or(String::new(), |(n, f)| {
            format!(" The preview maps {n:.3} to {f:.3} scene units (2nd to 98th percentile).")
        });
    page.text(&format!(
        "Depth files: {shown_as}/<view>.png, 16-bit grey, value = depth × {} in the scene's \
         units, 0 = no surface (accumulated opacity below {}). Depth: {}.{range}",
        record["scale"].as_f64().unwrap_or(f64::NAN),
        record["min_alpha"].as_f64().unwrap_or(f64::NAN),
        record["method"].as_str().unwrap_or("?"),
    ));
    Ok(shown)
}

/// An animated preview of `frame_*.png` in `dir` (as `homer render --path` names them), if any.
pub fn path_animation(page: &mut Report, dir: &Path) -> Result<usize, PipelineError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(0);
    };
    let mut files: Vec<_> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("frame_") && n.ends_with(".png"))
        })
        .collect();
    files.sort();
    let frames = files
        .iter()
        .map(|p| crate::image::load_rgb(p))
        .collect::<Result<Vec<_>, _>>()?;
    page.animation("Camera path (homer render --path)", &frames, 12)
        .context("writing the camera-path animation")?;
    Ok(frames.len())
}

/// The run's videos: `run_dir/renders/path.mp4` (else the GIF of `renders/path/`'s frames) and
/// `run_dir/before_after.mp4`, when they exist.
pub fn videos(page: &mut Report, run_dir: &Path) -> Result<(), PipelineError> {
    let renders = run_dir.join("renders");
    let path_video = renders.join("path.mp4");
    if path_video.is_file() {
        page.video(
            "Camera path",
            &path_video,
            "novel views along the path through the poses (renders/path/camera_path.json)",
        );
    } else {
        path_animation(page, &renders.join("path"))?;
    }
    let before_after = run_dir.join(super::render::BEFORE_AFTER_FILE);
    if before_after.is_file() {
        page.video(
            "Before / after: captured training views | rendered from the model",
            &before_after,
            "each training view as captured, with the objects, beside the same pose rendered \
             from the trained model, in capture order",
        );
    }
    Ok(())
}

/// The timing table of a run record, and the page written; prints where it went.
pub fn finish(mut page: Report, record: &RunReport) -> Result<(), PipelineError> {
    page.timings(&record.timings);
    let path = page.write().context("writing report.html")?;
    tracing::info!("report: {}", path.display());
    Ok(())
}

/// `OUT/report.html` of `homer train`: scores, curves, test views, one view's depth, timings,
/// `before_after.mp4`, and the camera path's video (or its GIF preview) when `OUT/renders/`
/// holds one.
pub fn train_page(
    out: &Path,
    record: &RunReport,
    scores: &EvalScores,
    test_views: &[crate::train::TrainView],
    masks: &[Option<Mask>],
    render_dir: &Path,
) -> Result<(), PipelineError> {
    let mut page = Report::new(out, &format!("homer train — {}", out.display()));
    scores_table(&mut page, scores);
    if let Some(h) = record.metrics.get("history") {
        curves(&mut page, h)?;
    }
    if out.join("remove").join("report.html").is_file() {
        page.text("The removal that produced the training views: remove/report.html");
    }
    let mut views = Vec::with_capacity(test_views.len());
    for (i, v) in test_views.iter().enumerate() {
        let render = crate::image::load_rgb(&render_dir.join(render_name(&v.name)))?;
        let mask = masks.get(i).cloned().flatten();
        views.push((v.name.clone(), render, v.image.clone(), mask));
    }
    test_grid(&mut page, &views)?;
    depth_grid(&mut page, &out.join("renders"), render_dir, "renders/depth")?;
    videos(&mut page, out)?;
    finish(page, record)
}

/// `out/report.html` of a removal: per view the input, its mask overlaid and the result.
pub fn removal_page(
    out: &Path,
    images: &[RgbImage],
    removal: &Removal,
    report: &RunReport,
) -> Result<(), PipelineError> {
    let mut page = Report::new(out, &format!("homer remove — {}", out.display()));
    let invented = report
        .metrics
        .get("mean_fraction_invented")
        .and_then(|v| v.as_f64());
    page.table(
        "Removal",
        &[
            "views",
            "masks (s)",
            "inpainting (s)",
            "masked pixels invented",
        ],
        vec![vec![
            removal.masks.view_names.len().to_string(),
            format!("{:.1}", removal.masks_seconds),
            format!("{:.1}", removal.inpaint_seconds),
            invented.map_or("—".into(), |f| format!("{:.1} %", 100.0 * f)),
        ]],
    );
    removal_grid(
        &mut page,
        &removal.masks.view_names,
        images,
        &removal.masks.union_masks,
        &removal.fill.images,
        None,
    )?;
    finish(page, report)
}
