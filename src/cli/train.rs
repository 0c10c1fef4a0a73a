//! `homer train`: fits a radiance field to a scene's training views, then renders and scores
//! the held-out views. Writes OUT/model.ply, OUT/renders/test/<name>.png, OUT/metrics.json,
//! OUT/run.json and OUT/checkpoint.bin (for `--resume`); `--backend nerf` is `train_nerf.rs`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};

use homer::config::Config;
use homer::field::gs::ply;
use homer::homm::Prompts;
use homer::report::RunReport;
use homer::scene::{LoadOptions, Scene, Split};
use homer::train::{TrainInput, TrainOptions, gs, scene_input};

use super::CommonArgs;
use super::remove::remove_and_write;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// 3D Gaussian Splatting.
    Gs,
    /// Hash-grid NeRF (nerfacto-style).
    Nerf,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(long, value_enum, default_value = "gs")]
    pub backend: Backend,
    /// Scene folder (COLMAP, LLFF, nerfstudio or SPIn-NeRF layout).
    #[arg(long)]
    pub scene: PathBuf,
    /// Image folder under the scene (e.g. images_8); default: the loader's preference.
    #[arg(long)]
    pub images: Option<String>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Training steps (overrides gs.steps or nerf.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Continue from OUT/checkpoint.bin.
    #[arg(long)]
    pub resume: bool,
    /// Ignore the pixels of each training view's mask (e.g. the objects to remove).
    #[arg(long)]
    pub ignore_masks: bool,
    /// Remove the prompted objects first (`homer remove`) and train on the inpainted views.
    #[arg(long)]
    pub prompts: Option<PathBuf>,
    /// Where to train: `auto` takes a hardware GPU when homer is built with `--features gpu`
    /// (both trainers have GPU kernels), else the CPU; `gpu` insists (lavapipe included).
    #[arg(long, value_enum, default_value = "auto")]
    pub device: homer::compute::DeviceRequest,
}

/// The run options of `homer train` for a trainer named `what`:
/// OUT/checkpoint.bin, `--resume`, a progress bar, and the device `--device` resolves to, which
/// goes into the run record.
pub(super) fn training_options(
    args: &TrainArgs,
    what: &str,
    report: &mut RunReport,
) -> anyhow::Result<TrainOptions> {
    let device = homer::compute::select(args.device)?;
    tracing::info!("{what} on {}", device.description);
    report.metric("device", device.record(args.device));
    Ok(TrainOptions {
        checkpoint: Some(args.out.join("checkpoint.bin")),
        resume: args.resume,
        show_progress: true,
        device,
    })
}

/// File name of a render for view `name`: its stem with `.png`.
pub fn render_name(name: &str) -> String {
    let stem = Path::new(name)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(name);
    format!("{stem}.png")
}

pub fn run(common: &CommonArgs, args: TrainArgs) -> anyhow::Result<()> {
    let config = common.load_config(&steps_override(&args))?;
    train_with_config(&config, &args)?;
    Ok(())
}

/// `--steps N` as a configuration override.
pub(super) fn steps_override(args: &TrainArgs) -> Vec<String> {
    let section = match args.backend {
        Backend::Gs => "gs",
        Backend::Nerf => "nerf",
    };
    args.steps
        .map(|s| format!("{section}.steps={s}"))
        .into_iter()
        .collect()
}

/// The whole `homer train` run for a configuration already loaded; returns the metrics it
/// wrote to `OUT/metrics.json`.
pub(super) fn train_with_config(
    config: &Config,
    args: &TrainArgs,
) -> anyhow::Result<serde_json::Value> {
    if args.backend == Backend::Nerf {
        return super::train_nerf::train_nerf_with_config(config, args);
    }
    let cfg = &config.gs;
    let mut report = homer::report::RunReport::new("train", config);
    let (scene, mut input) = load_training_input(args, &mut report)?;
    super::points::choose_points(
        config,
        &mut input,
        Some(&args.out.join("points")),
        &mut report,
    )
    .context("choosing the initial points")?;
    remove_if_prompted(config, args, &mut input, &mut report)?;
    let test_views = scene_input::views_from_scene(&scene, Split::Test, false)
        .context("reading the test views")?;
    // SPIn-NeRF's test_label/ masks, when the scene has them, give the bbox scores.
    let test_masks = super::pages::test_masks(&scene)?;
    tracing::info!(
        train = input.views.len(),
        test = test_views.len(),
        points = input.points.len(),
        "scene loaded"
    );
    homer::fsutil::ensure_dir(&args.out)?;
    let opts = training_options(args, "splat trainer", &mut report)?;
    let trained = report
        .stage("train", || gs::train_gs(&input, cfg, &opts))
        .context("training")?;
    let model_path = args.out.join("model.ply");
    report
        .stage("write model", || ply::save(&trained.splats, &model_path))
        .with_context(|| format!("writing {}", model_path.display()))?;
    let render_dir = args.out.join("renders").join("test");
    homer::fsutil::ensure_dir(&render_dir)?;
    report.stage("render test views", || -> anyhow::Result<()> {
        let bar = homer::progress::bar(test_views.len() as u64, "render");
        // On the device that trained the splats.
        let renderer =
            gs::SplatRenderer::new(&trained.splats, trained.sh_degree, &opts.device.device);
        for v in &test_views {
            let img = renderer
                .render(&v.camera, &v.cam_to_world, cfg.background)
                .with_context(|| format!("rendering {}", v.name))?;
            homer::image::save_rgb(&img, &render_dir.join(render_name(&v.name)))?;
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(())
    })?;
    let scores = report
        .stage("score test views", || {
            super::pages::score_test_renders(&test_views, &test_masks, &render_dir, &config.eval)
        })
        .context("scoring the test views")?;
    let mut metrics = serde_json::json!({
        "steps": trained.steps_done,
        "splats": trained.splats.len(),
        "train_seconds": trained.seconds,
        "seconds_per_step": trained.seconds / (trained.steps_done - trained.resumed_from.unwrap_or(0)).max(1) as f64,
        "init": trained.init,
        "resumed_from": trained.resumed_from,
        "skipped_steps": trained.skipped_steps,
        "scene_scale": trained.scene_scale,
        "schedule": trained.schedule,
    });
    super::pages::write_train_metrics(
        &args.out,
        &mut metrics,
        &scores,
        test_views.len(),
        &mut report,
    )?;
    report.metric("history", &trained.history);
    report.write(&args.out.join("run.json"))?;
    super::pages::train_page(
        &args.out,
        &report,
        &scores,
        &test_views,
        &test_masks,
        &render_dir,
    )?;
    println!(
        "trained {} steps ({:.0} s), {} splats -> {}",
        trained.steps_done,
        trained.seconds,
        trained.splats.len(),
        args.out.display()
    );
    if !test_views.is_empty() {
        println!("held-out {}", scores.summary_line());
    }
    Ok(metrics)
}

/// Both backends' first stages: the scene and its training views (with ignore masks when
/// `--ignore-masks`).
pub(super) fn load_training_input(
    args: &TrainArgs,
    report: &mut RunReport,
) -> anyhow::Result<(Scene, TrainInput)> {
    let scene = report
        .stage("load scene", || {
            Scene::load(
                &args.scene,
                &LoadOptions {
                    image_folder: args.images.clone(),
                },
            )
        })
        .with_context(|| format!("loading the scene {}", args.scene.display()))?;
    let input = report
        .stage("load views", || {
            scene_input::train_input(&scene, args.ignore_masks)
        })
        .context("reading the training views")?;
    Ok((scene, input))
}

/// With `--prompts`, removes the objects from the training views in memory (see
/// [`remove_before_training`]).
pub(super) fn remove_if_prompted(
    config: &Config,
    args: &TrainArgs,
    input: &mut TrainInput,
    report: &mut RunReport,
) -> anyhow::Result<()> {
    if let Some(prompts_path) = &args.prompts {
        let prompts = Prompts::load(prompts_path)?;
        remove_before_training(config, input, &prompts, &args.out, report)
            .with_context(|| format!("removing the objects of {}", prompts_path.display()))?;
    }
    Ok(())
}

/// Runs `homer remove` on the training views (the prompted view must be one of them) and swaps
/// the inpainted images into `input` in memory; the removal's files go to `out/remove/`.
pub(super) fn remove_before_training(
    config: &Config,
    input: &mut TrainInput,
    prompts: &Prompts,
    out: &Path,
    report: &mut RunReport,
) -> anyhow::Result<()> {
    let names: Vec<String> = input.views.iter().map(|v| v.name.clone()).collect();
    if !names.contains(&prompts.view) {
        bail!(
            "the prompted view {} is not a training view (training views: {} …)",
            prompts.view,
            names.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        );
    }
    let images: Vec<_> = input.views.iter().map(|v| v.image.clone()).collect();
    let removal = remove_and_write(
        config,
        &images,
        &names,
        prompts,
        &out.join("remove"),
        report,
    )?;
    // The removal keeps the order it was given, so image v belongs to training view v.
    let dropped = scene_input::drop_points_inside_masks(input, &removal.masks.union_masks);
    tracing::info!(
        dropped,
        kept = input.points.len(),
        "sparse points on the removed objects dropped"
    );
    report.metric("points_dropped_on_removed_objects", dropped);
    input.replace_images(removal.fill.images)?;
    Ok(())
}
