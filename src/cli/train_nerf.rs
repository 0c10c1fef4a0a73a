//! `homer train --backend nerf`: the same contract as the splat backend (same arguments,
//! `--prompts` removal in memory, `--resume`), with the NeRF's outputs: OUT/model (the format
//! of `homer::field::nerf::model`), OUT/renders/test/<name>.png at each held-out view's
//! resolution, OUT/metrics.json, OUT/run.json and OUT/checkpoint.bin.

use anyhow::Context;

use homer::config::Config;
use homer::field::nerf::{render, train as nerf_train};
use homer::scene::Split;
use homer::train::{TrainOptions, scene_input};

use super::train::{TrainArgs, load_training_input, remove_if_prompted, render_name};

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
    tracing::info!(
        train = input.views.len(),
        test = test_views.len(),
        "scene loaded"
    );
    homer::fsutil::ensure_dir(&args.out)?;
    let opts = TrainOptions {
        checkpoint: Some(args.out.join("checkpoint.bin")),
        resume: args.resume,
        show_progress: true,
    };
    let trained = report
        .stage("train", || nerf_train::train_nerf(&input, cfg, &opts))
        .context("training the NeRF")?;
    let model_path = args.out.join("model");
    report
        .stage("write model", || trained.model.save(&model_path))
        .with_context(|| format!("writing {}", model_path.display()))?;
    let render_dir = args.out.join("renders").join("test");
    homer::fsutil::ensure_dir(&render_dir)?;
    let mut per_view = Vec::new();
    let (mut psnr_sum, mut ssim_sum) = (0.0, 0.0);
    report.stage("render test views", || -> anyhow::Result<()> {
        let bar = homer::progress::bar(test_views.len() as u64, "render");
        for v in &test_views {
            let img = render::render_image(&trained.model, &v.camera, &v.cam_to_world)
                .with_context(|| format!("rendering {}", v.name))?;
            let path = render_dir.join(render_name(&v.name));
            homer::image::save_rgb(&img, &path)?;
            // Scored as written (8-bit PNG), as the splat backend does.
            let img = homer::image::load_rgb(&path)?;
            let psnr =
                homer::eval::psnr(&img, &v.image).with_context(|| format!("scoring {}", v.name))?;
            let ssim =
                homer::eval::ssim(&img, &v.image).with_context(|| format!("scoring {}", v.name))?;
            psnr_sum += psnr;
            ssim_sum += ssim;
            per_view.push(serde_json::json!({ "name": v.name, "psnr": psnr, "ssim": ssim }));
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(())
    })?;
    let n = test_views.len().max(1) as f64;
    let trained_steps = trained.steps_done - trained.resumed_from.unwrap_or(0);
    let metrics = serde_json::json!({
        "protocol": "held-out test views, full image, rendered PNG (8-bit) against the source image",
        "backend": "nerf",
        "test_views": test_views.len(),
        "psnr": if test_views.is_empty() { None } else { Some(psnr_sum / n) },
        "ssim": if test_views.is_empty() { None } else { Some(ssim_sum / n) },
        "per_view": per_view,
        "steps": trained.steps_done,
        "rays_per_batch": cfg.rays_per_batch,
        "train_seconds": trained.seconds,
        "seconds_per_step": trained.seconds / trained_steps.max(1) as f64,
        "step_times": trained.step_times,
        "resumed_from": trained.resumed_from,
        "skipped_steps": trained.skipped_steps,
    });
    homer::fsutil::write_json_atomic(&args.out.join("metrics.json"), &metrics)?;
    if let serde_json::Value::Object(map) = &metrics {
        for (k, v) in map {
            if k != "per_view" {
                report.metric(k, v);
            }
        }
    }
    report.metric("history", &trained.history);
    report.write(&args.out.join("run.json"))?;
    println!(
        "trained the NeRF {} steps ({:.0} s); held-out PSNR {} SSIM {} over {} views -> {}",
        trained.steps_done,
        trained.seconds,
        metrics["psnr"]
            .as_f64()
            .map_or("n/a".into(), |v| format!("{v:.2} dB")),
        metrics["ssim"]
            .as_f64()
            .map_or("n/a".into(), |v| format!("{v:.4}")),
        test_views.len(),
        args.out.display()
    );
    Ok(metrics)
}
