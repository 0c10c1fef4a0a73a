//! `homer demo`: the whole pipeline, end to end, on a scene homer generates itself, so one
//! command shows every stage working and scores it against exact ground truth.
//!
//! Stages: generate a scene (`homer synth`) → prompt the objects on one training view as a user
//! would (a box and interior points per object, taken from that view's true mask) → remove them
//! from every training view (HoMM masks + inpainting, `homer remove`) → train Gaussian splats on
//! the inpainted views in memory (`homer train --prompts`) → render the held-out views → score
//! masks, inpainting and renders (PSNR, SSIM, LPIPS, FID) → render a camera path → write
//! `report.html` with every stage on one page. Short-run training settings (`configs/fast.toml`) are built
//! in as the demo's preset; `--config` and `--set` still override them.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;

use homer::config::Preset;
use homer::homm::{ObjectPrompt, Prompts};
use homer::report::RunReport;
use homer::scene::Split;

use super::CommonArgs;
use super::masks::mask_file_name;
use super::train::{Backend, TrainArgs, train_with_config};

const DEMO_PRESET: Preset<'static> = Preset {
    name: "configs/fast.toml",
    toml: include_str!("../../configs/fast.toml"),
};

const DEFAULT_DEMO_STEPS: u64 = 600;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder (created; must be empty or absent: nothing is overwritten).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Training views of the generated scene.
    #[arg(long)]
    pub views: Option<u32>,
    /// Held-out test views (photographed without the objects).
    #[arg(long)]
    pub test_views: Option<u32>,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Objects to remove.
    #[arg(long)]
    pub objects: Option<u32>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Splat training steps (default: 600, unless `--config` or `--set gs.steps=` says otherwise).
    #[arg(long)]
    pub steps: Option<u64>,
}

pub fn run(common: &CommonArgs, args: DemoArgs) -> anyhow::Result<()> {
    // The fast preset's 1500 steps take a quarter of an hour on two cores; the demo is meant to
    // show every stage in a few minutes, so it trains less unless told otherwise.
    let user_sets_steps = common.config.is_some()
        || common
            .overrides
            .iter()
            .any(|o| o.trim_start().starts_with("gs.steps"));
    let steps = args
        .steps
        .or((!user_sets_steps).then_some(DEFAULT_DEMO_STEPS));
    let extra = super::flag_overrides(&[
        ("synth.views", args.views.map(|v| v.to_string())),
        ("synth.test_views", args.test_views.map(|v| v.to_string())),
        ("synth.width", args.width.map(|v| v.to_string())),
        ("synth.height", args.height.map(|v| v.to_string())),
        ("synth.objects", args.objects.map(|v| v.to_string())),
        ("synth.seed", args.seed.map(|v| v.to_string())),
        ("gs.steps", steps.map(|v| v.to_string())),
    ]);
    let config = common.load_config_with_preset(Some(DEMO_PRESET), &extra)?;
    if config.synth.objects == 0 {
        bail!("the demo removes objects: synth.objects must be at least 1");
    }
    let out = &args.out;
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
    let mut report = RunReport::new("demo", &config);
    let scene_dir = out.join("scene");

    let synth = report
        .stage("generate scene", || homer::synth::generate(&config.synth))
        .context("generating the scene")?;
    report
        .stage("write scene", || homer::synth::write(&synth, &scene_dir))
        .with_context(|| format!("writing the scene to {}", scene_dir.display()))?;

    let prompts = prompts_on_one_view(&synth)?;
    let prompts_path = out.join("prompts.json");
    homer::fsutil::write_json_atomic(&prompts_path, &prompts)?;
    println!(
        "scene: {} training + {} test views at {}×{}, {} object(s); prompts on {}",
        config.synth.views,
        config.synth.test_views,
        config.synth.width,
        config.synth.height,
        config.synth.objects,
        prompts.view
    );

    let gs_dir = out.join("gs");
    let train_args = TrainArgs {
        backend: Backend::Gs,
        scene: scene_dir.clone(),
        images: None,
        out: gs_dir.clone(),
        steps: None,
        resume: false,
        ignore_masks: false,
        prompts: Some(prompts_path),
        device: homer::compute::DeviceRequest::Auto,
    };
    let train_metrics = report.stage("remove + train + render", || {
        train_with_config(&config, &train_args)
    })?;

    let removal_scores = report.stage("score removal", || {
        score_removal(&synth, &gs_dir.join("remove"))
    })?;
    let models = homer::eval::PerceptualModels::load(&config.eval)
        .context("loading the perceptual metrics")?;
    let render_scores = report
        .stage("score renders", || {
            homer::render::evaluate_folders_with(
                &gs_dir.join("renders").join("test"),
                &scene_dir.join("gt"),
                Some(&scene_dir.join("images_4").join("test_label")),
                &models,
                true,
            )
        })
        .context("scoring the renders")?;
    homer::fsutil::write_json_atomic(&out.join("scores.json"), &render_scores)?;
    let path_dir = gs_dir.join("renders").join("path");
    report
        .stage("render camera path", || {
            render_path(&config, &gs_dir, &scene_dir, &path_dir)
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
    report.metric("splats", &train_metrics["splats"]);
    report.metric("steps", &train_metrics["steps"]);
    report.write(&out.join("demo.json"))?;
    demo_page(
        out,
        &synth,
        &gs_dir,
        &removal_scores,
        &render_scores,
        &report,
    )?;

    println!(
        "masks      IoU against ground truth: mean {:.3}, worst {:.3}",
        removal_scores.mask_iou_mean, removal_scores.mask_iou_worst
    );
    println!(
        "inpainting PSNR inside the true masks: {:.2} dB",
        removal_scores.inpaint_psnr_in_mask
    );
    println!("splats     held-out {}", render_scores.summary_line());
    for line in &render_scores.absent {
        println!("absent     {line}");
    }
    println!("outputs    {} (open report.html)", out.display());
    Ok(())
}

/// 30 frames along the camera path through the scene's poses, as `homer render --path 30`.
fn render_path(
    config: &homer::config::Config,
    gs_dir: &Path,
    scene_dir: &Path,
    path_dir: &Path,
) -> anyhow::Result<()> {
    let (splats, degree) = homer::field::gs::ply::load(&gs_dir.join("model.ply"))?;
    let scene = homer::scene::Scene::load(scene_dir, &homer::scene::LoadOptions::default())?;
    let jobs = super::render::path_jobs(&scene, 30)?;
    let device = homer::compute::select(homer::compute::DeviceRequest::Auto)?;
    super::render::render_jobs(
        &super::render::Model::Splats(splats, degree, device.device),
        &jobs,
        config.gs.background,
        path_dir,
    )?;
    Ok(())
}

/// `OUT/report.html`: every stage of the demo on one page.
fn demo_page(
    out: &Path,
    synth: &homer::synth::SynthScene,
    gs_dir: &Path,
    removal: &RemovalScores,
    scores: &homer::eval::EvalScores,
    record: &RunReport,
) -> anyhow::Result<()> {
    use super::pages;
    let mut page = homer::report::html::Report::new(out, "homer demo");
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
    pages::scores_table(&mut page, scores);
    let run: serde_json::Value = std::fs::read_to_string(gs_dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    pages::curves(&mut page, &run["metrics"]["history"])?;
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
        masks.push(homer::image::load_mask(
            &remove_dir.join("masks").join("union").join(&file),
            Some(v.image.dimensions()),
        )?);
        inpainted.push(homer::image::load_rgb(
            &remove_dir.join("inpainted").join(&file),
        )?);
    }
    let names: Vec<String> = train.iter().map(|v| v.name.clone()).collect();
    let inputs: Vec<_> = train.iter().map(|v| v.image.clone()).collect();
    let truth: Vec<_> = train.iter().map(|v| v.ground_truth.clone()).collect();
    pages::removal_grid(&mut page, &names, &inputs, &masks, &inpainted, Some(&truth))?;
    let mut tests = Vec::new();
    for v in synth.views.iter().filter(|v| v.split == Split::Test) {
        let render = homer::image::load_rgb(
            &gs_dir
                .join("renders")
                .join("test")
                .join(super::train::render_name(&v.name)),
        )?;
        tests.push((
            v.name.clone(),
            render,
            v.ground_truth.clone(),
            Some(v.union_mask.clone()),
        ));
    }
    pages::test_grid(&mut page, &tests)?;
    pages::path_animation(&mut page, &gs_dir.join("renders").join("path"))?;
    pages::finish(page, record)
}

/// The user's interaction, simulated: on the middle training view, one box + interior points
/// per object from its true visible mask (objects hidden in that view are prompted nowhere).
fn prompts_on_one_view(synth: &homer::synth::SynthScene) -> anyhow::Result<Prompts> {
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

struct RemovalScores {
    mask_iou_mean: f64,
    mask_iou_worst: f64,
    inpaint_psnr_in_mask: f64,
}

/// Mask IoU and inpainting PSNR (inside the true union mask, against the view without objects)
/// over the training views, read back from what `homer remove` wrote.
fn score_removal(
    synth: &homer::synth::SynthScene,
    remove_dir: &Path,
) -> anyhow::Result<RemovalScores> {
    let (mut ious, mut psnrs) = (Vec::new(), Vec::new());
    for view in synth.views.iter().filter(|v| v.split == Split::Train) {
        let file = mask_file_name(&view.name);
        let mask_path = remove_dir.join("masks").join("union").join(&file);
        let mask = homer::image::load_mask(&mask_path, Some(view.union_mask.dimensions()))?;
        ious.push(mask.iou(&view.union_mask));
        if !view.union_mask.is_empty() {
            let inpainted = homer::image::load_rgb(&remove_dir.join("inpainted").join(&file))?;
            psnrs.push(homer::eval::psnr_masked(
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
