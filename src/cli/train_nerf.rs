//! `homer train --backend nerf`: the same contract as the splat backend (same arguments,
//! `--prompts` removal in memory, `--resume`), with the NeRF's outputs: OUT/model (the format
//! of `homer::field::nerf::model`), OUT/renders/test/<name>.png at each held-out view's
//! resolution, OUT/metrics.json (scored as the splat backend's: PSNR, SSIM, LPIPS, FID/KID, full
//! image and mask box), OUT/run.json, OUT/report.html and OUT/checkpoint.bin.

use anyhow::Context;

use homer::config::Config;
use homer::field::nerf::render;
use homer::scene::Split;
use homer::train::nerf as nerf_train;
use homer::train::scene_input;

use super::train::{
    TrainArgs, load_training_input, remove_if_prompted, render_name, training_options,
};

pub(super) fn train_nerf_with_config(
    config: &Config,
    args: &TrainArgs,
) -> anyhow::Result<serde_json::Value> {
    let cfg = &config.nerf;
    let mut report = homer::report::RunReport::new("train", config);
    let (scene, mut input) = load_training_input(args, &mut report)?;
    remove_if_prompted(config, args, &mut input, &mut report)?;
    let test_views = scene_input::views_from_scene(&scene, Split::Test, false)
        .context("reading the test views")?;
    let test_masks = super::pages::test_masks(&scene)?;
    tracing::info!(
        train = input.views.len(),
        test = test_views.len(),
        "scene loaded"
    );
    homer::fsutil::ensure_dir(&args.out)?;
    let opts = training_options(args, "NeRF trainer", &mut report)?;
    let trained = report
        .stage("train", || nerf_train::train_nerf(&input, cfg, &opts))
        .context("training the NeRF")?;
    let model_path = args.out.join("model");
    report
        .stage("write model", || trained.model.save(&model_path))
        .with_context(|| format!("writing {}", model_path.display()))?;
    let render_dir = args.out.join("renders").join("test");
    homer::fsutil::ensure_dir(&render_dir)?;
    report.stage("render test views", || -> anyhow::Result<()> {
        let bar = homer::progress::bar(test_views.len() as u64, "render");
        for v in &test_views {
            let img = render::render_image(
                &trained.model,
                &v.camera,
                &v.cam_to_world,
                &opts.device.device,
            )
            .with_context(|| format!("rendering {}", v.name))?;
            homer::image::save_rgb(&img, &render_dir.join(render_name(&v.name)))?;
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(())
    })?;
    // Scored as written (8-bit PNG) with the splat backend's protocol and scorer.
    let scores = report
        .stage("score test views", || {
            super::pages::score_test_renders(&test_views, &test_masks, &render_dir, &config.eval)
        })
        .context("scoring the test views")?;
    let trained_steps = trained.steps_done - trained.resumed_from.unwrap_or(0);
    let mut metrics = serde_json::json!({
        "backend": "nerf",
        "steps": trained.steps_done,
        "rays_per_batch": cfg.rays_per_batch,
        "train_seconds": trained.seconds,
        "seconds_per_step": trained.seconds / trained_steps.max(1) as f64,
        "step_times": trained.step_times,
        "resumed_from": trained.resumed_from,
        "skipped_steps": trained.skipped_steps,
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
        "trained the NeRF {} steps ({:.0} s) -> {}",
        trained.steps_done,
        trained.seconds,
        args.out.display()
    );
    if !test_views.is_empty() {
        println!("held-out {}", scores.summary_line());
    }
    Ok(metrics)
}
