//! The demo: the whole pipeline, end to end, on a scene homer generates itself, so one command
//! shows every stage working and scores it against exact ground truth.
//!
//! Stages: generate a scene (`synth`) → prompt the objects on one training view as a user would
//! (a box and interior points per object, taken from that view's true mask) → remove them from
//! every training view and train Gaussian splats on the inpainted views in memory (`train`, the
//! same run as `homer train --prompts`) → score the masks and fills against the truth → render a
//! camera path from the trained splats and the scene in memory (frames, `camera_path.json`,
//! `renders/path.mp4`; the training run wrote `before_after.mp4`) → write `report.html` with every stage on one
//! page. The held-out views are scored once, by the training run (the generated scene's test
//! views are its ground truth), so each perceptual network is loaded once.

use std::path::Path;

use super::error::{Context, PipelineError, bail};
use super::render::{Model, render_camera_path, scene_path};
use super::train::{Backend, TrainRequest, train};
use super::views::{mask_file_name, render_name};
use crate::compute::DeviceRequest;
use crate::config::Config;
use crate::eval::EvalScores;
use crate::homm::{ObjectPrompt, Prompts};
use crate::report::RunReport;
use crate::scene::Split;

/// What the demo measured.
pub struct DemoOutcome {
    pub removal: RemovalScores,
    /// The held-out views' scores (full image and mask box).
    pub scores: EvalScores,
    /// The scene and the simulated click, for the console.
    pub scene_line: String,
}

/// Runs the demo into `out`, which must be new or empty (nothing is overwritten).
pub fn run(config: &Config, out: &Path) -> Result<DemoOutcome, PipelineError> {
    if config.synth.objects == 0 {
        bail!("the demo removes objects: synth.objects must be at least 1");
    }
    if out.exists()
        && std::fs::read_dir(out)
            .with_context(|| format!("reading {}", out.display()))?
            .next()
            .is_some()
    {
        bail!(
            "{} is not empty; the demo writes only into a new or empty folder (pass --out)",
            out.display()
        );
    }
    let mut report = RunReport::new("demo", config);
    let scene_dir = out.join("scene");

    let synth = report
        .stage("generate scene", || crate::synth::generate(&config.synth))
        .context("generating the scene")?;
    report
        .stage("write scene", || crate::synth::write(&synth, &scene_dir))
        .with_context(|| format!("writing the scene to {}", scene_dir.display()))?;

    let prompts = prompts_on_one_view(&synth)?;
    let prompts_path = out.join("prompts.json");
    crate::fsutil::write_json_atomic(&prompts_path, &prompts)?;
    let scene_line = format!(
        "scene: {} training + {} test views at {}×{}, {} object(s); prompts on {}",
        config.synth.views,
        config.synth.test_views,
        config.synth.width,
        config.synth.height,
        config.synth.objects,
        prompts.view
    );
    tracing::info!("{scene_line}");

    let gs_dir = out.join("gs");
    let request = TrainRequest {
        backend: Backend::Gs,
        scene: scene_dir.clone(),
        images: None,
        out: gs_dir.clone(),
        resume: false,
        ignore_masks: false,
        alpha_mask: false,
        prompts: Some(prompts_path),
        device: DeviceRequest::Auto,
        before_after: true,
    };
    let trained = report.stage("remove + train + render", || train(config, &request))?;

    let removal_scores = report.stage("score removal", || {
        score_removal(&synth, &gs_dir.join("remove"))
    })?;
    let render_scores = trained.scores;
    crate::fsutil::write_json_atomic(&out.join("scores.json"), &render_scores)?;
    let path_dir = gs_dir.join("renders").join("path");
    report
        .stage("render camera path", || {
            render_path(&trained.model, &trained.scene, config, &path_dir)
        })
        .context("rendering the camera path")?;

    report.metric("mask_iou_mean", removal_scores.mask_iou_mean);
    report.metric("mask_iou_worst", removal_scores.mask_iou_worst);
    report.metric("inpaint_psnr_in_mask", removal_scores.inpaint_psnr_in_mask);
    report.metric("test_psnr", render_scores.mean_psnr);
    report.metric("test_ssim", render_scores.mean_ssim);
    report.metric("test_bbox_psnr", render_scores.mean_bbox_psnr);
    report.metric("test_bbox_ssim", render_scores.mean_bbox_ssim);
    for (k, v) in render_scores.summary() {
        report.metric(&format!("test_{k}"), v);
    }
    report.metric("test_absent", &render_scores.absent);
    report.metric("device", &trained.device);
    report.metric("splats", &trained.metrics["splats"]);
    report.metric("steps", &trained.metrics["steps"]);
    report.write(&out.join("demo.json"))?;
    demo_page(
        out,
        &synth,
        &gs_dir,
        &removal_scores,
        &render_scores,
        &report,
    )?;
    Ok(DemoOutcome {
        removal: removal_scores,
        scores: render_scores,
        scene_line,
    })
}

/// Frames of the demo's camera path (two seconds at 30 fps).
const DEMO_PATH_FRAMES: usize = 60;

/// The camera path through the scene's poses, as `homer render --path interp --frames 60
/// --video renders/path.mp4` renders it: frames and `camera_path.json` in `path_dir`, the video
/// beside the folder.
fn render_path(
    model: &Model,
    scene: &crate::scene::Scene,
    config: &Config,
    path_dir: &Path,
) -> Result<(), PipelineError> {
    let path = scene_path(
        scene,
        crate::render::PathKind::Interp,
        DEMO_PATH_FRAMES,
        crate::video::DEFAULT_FPS,
    )?;
    let video = path_dir.with_extension("mp4");
    render_camera_path(
        model,
        &path,
        config.gs.background,
        path_dir,
        Some(&video),
        &Default::default(),
    )?;
    Ok(())
}

/// `OUT/report.html`: every stage of the demo on one page.
fn demo_page(
    out: &Path,
    synth: &crate::synth::SynthScene,
    gs_dir: &Path,
    removal: &RemovalScores,
    scores: &crate::eval::EvalScores,
    record: &RunReport,
) -> Result<(), PipelineError> {
    let mut page = crate::report::html::Report::new(out, "homer demo");
    page.text(&format!(
        "A generated scene: {} training views with the object(s), {} held-out views without, \
         all scored against exact ground truth.",
        synth
            .views
            .iter()
            .filter(|v| v.split == Split::Train)
            .count(),
        synth
            .views
            .iter()
            .filter(|v| v.split == Split::Test)
            .count(),
    ));
    page.table(
        "Removal",
        &["measure", "value"],
        vec![
            vec![
                "mask IoU, mean".into(),
                format!("{:.3}", removal.mask_iou_mean),
            ],
            vec![
                "mask IoU, worst".into(),
                format!("{:.3}", removal.mask_iou_worst),
            ],
            vec![
                "inpainting PSNR inside the true masks (dB)".into(),
                format!("{:.2}", removal.inpaint_psnr_in_mask),
            ],
        ],
    );
    super::pages::scores_table(&mut page, scores);
    let run: serde_json::Value = std::fs::read_to_string(gs_dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    super::pages::curves(&mut page, &run["metrics"]["history"])?;
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let remove_dir = gs_dir.join("remove");
    let mut masks = Vec::with_capacity(train.len());
    let mut inpainted = Vec::with_capacity(train.len());
    for v in &train {
        let file = mask_file_name(&v.name);
        masks.push(crate::image::load_mask(
            &remove_dir.join("masks").join("union").join(&file),
            Some(v.image.dimensions()),
        )?);
        inpainted.push(crate::image::load_rgb(
            &remove_dir.join("inpainted").join(&file),
        )?);
    }
    let names: Vec<String> = train.iter().map(|v| v.name.clone()).collect();
    let inputs: Vec<_> = train.iter().map(|v| v.image.clone()).collect();
    let truth: Vec<_> = train.iter().map(|v| v.ground_truth.clone()).collect();
    super::pages::removal_grid(&mut page, &names, &inputs, &masks, &inpainted, Some(&truth))?;
    let mut tests = Vec::new();
    for v in synth.views.iter().filter(|v| v.split == Split::Test) {
        let render = crate::image::load_rgb(
            &gs_dir
                .join("renders")
                .join("test")
                .join(render_name(&v.name)),
        )?;
        tests.push((
            v.name.clone(),
            render,
            v.ground_truth.clone(),
            Some(v.union_mask.clone()),
        ));
    }
    super::pages::test_grid(&mut page, &tests)?;
    super::pages::depth_grid(
        &mut page,
        &gs_dir.join("renders"),
        &gs_dir.join("renders").join("test"),
        "gs/renders/depth",
    )?;
    super::pages::videos(&mut page, gs_dir)?;
    super::pages::finish(page, record)
}

/// The user's interaction, simulated: on the middle training view, one box + interior points
/// per object from its true visible mask (objects hidden in that view are prompted nowhere).
fn prompts_on_one_view(synth: &crate::synth::SynthScene) -> Result<Prompts, PipelineError> {
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let source = train
        .get(train.len() / 2)
        .context("the generated scene has no training view")?;
    let objects: Vec<ObjectPrompt> = source
        .object_masks
        .iter()
        .filter_map(ObjectPrompt::from_mask)
        .collect();
    if objects.is_empty() {
        bail!(
            "no object is visible in the source view {}; try another --seed",
            source.name
        );
    }
    Ok(Prompts {
        view: source.name.clone(),
        objects,
        keep_points: Vec::new(),
    })
}

/// How well the removal did against the generator's exact answers.
pub struct RemovalScores {
    pub mask_iou_mean: f64,
    pub mask_iou_worst: f64,
    pub inpaint_psnr_in_mask: f64,
}

/// Mask IoU and inpainting PSNR (inside the true union mask, against the view without objects)
/// over the training views, read back from what `homer remove` wrote.
fn score_removal(
    synth: &crate::synth::SynthScene,
    remove_dir: &Path,
) -> Result<RemovalScores, PipelineError> {
    let (mut ious, mut psnrs) = (Vec::new(), Vec::new());
    for view in synth.views.iter().filter(|v| v.split == Split::Train) {
        let file = mask_file_name(&view.name);
        let mask_path = remove_dir.join("masks").join("union").join(&file);
        let mask = crate::image::load_mask(&mask_path, Some(view.union_mask.dimensions()))?;
        ious.push(mask.iou(&view.union_mask));
        if !view.union_mask.is_empty() {
            let inpainted = crate::image::load_rgb(&remove_dir.join("inpainted").join(&file))?;
            psnrs.push(crate::eval::psnr_masked(
                &inpainted,
                &view.ground_truth,
                &view.union_mask,
            )?);
        }
    }
    if ious.is_empty() {
        bail!("no training view was scored");
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    Ok(RemovalScores {
        mask_iou_mean: mean(&ious),
        mask_iou_worst: ious.iter().copied().fold(f64::INFINITY, f64::min),
        inpaint_psnr_in_mask: mean(&psnrs),
    })
}
