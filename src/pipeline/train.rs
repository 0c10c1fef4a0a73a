//! Training as a pipeline stage, for both backends: the scene's training views (with ignore masks
//! when asked), the points a splat run starts from, the removal of prompted objects in memory,
//! the trainer on the chosen device, the held-out views rendered and scored, and every output
//! written (`model.ply` and `model.spz`, or `model`, `renders/test/`, one test view's depth map in
//! `renders/depth/` for the report, `before_after.mp4`, `metrics.json`, `run.json`, `report.html`,
//! `checkpoint.bin`). The depth sits beside `renders/test/`, not in it, so that folder holds
//! exactly the scored renders. `homer train` and `homer demo` call [`train`]; the two backends differ only
//! in their trainer, model file and metrics, so the rest is written once.

use std::path::{Path, PathBuf};

use super::error::{Context, PipelineError, bail};
use super::remove::{RemovalOutcome, remove_and_write};
use super::render::{
    BEFORE_AFTER_FILE, BEFORE_AFTER_FPS, Model, RenderOutputs, before_after_video, render_jobs,
    render_outputs, test_jobs,
};
use super::score::{score_test_renders, test_masks, write_train_metrics};
use crate::compute::{ComputeDevice, DeviceRequest};
use crate::config::Config;
use crate::eval::EvalScores;
use crate::field::gs::export;
use crate::geometry::PosedCamera;
use crate::homm::MaskPropagation;
use crate::homm::Prompts;
use crate::homm::hull::IgnoreDisputed;
use crate::image::Mask;
use crate::inpaint::FillGeometry;
use crate::report::RunReport;
use crate::scene::{LoadOptions, Scene, Split};
use crate::train::{TrainInput, TrainOptions, gs, scene_input};

/// Which radiance field to train.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// 3D Gaussian Splatting.
    Gs,
    /// Hash-grid NeRF (nerfacto-style).
    Nerf,
}

impl Backend {
    /// The configuration section of this backend's trainer.
    pub fn section(self) -> &'static str {
        match self {
            Backend::Gs => "gs",
            Backend::Nerf => "nerf",
        }
    }
}

/// What to train on and where the outputs go.
#[derive(Clone, Debug)]
pub struct TrainRequest {
    pub backend: Backend,
    /// Scene folder (COLMAP, LLFF, nerfstudio or SPIn-NeRF layout).
    pub scene: PathBuf,
    /// Image folder under the scene; default: the loader's preference.
    pub images: Option<String>,
    pub out: PathBuf,
    /// Continue from `out/checkpoint.bin`.
    pub resume: bool,
    /// Ignore the pixels of each training view's mask.
    pub ignore_masks: bool,
    /// Ignore the transparent pixels of training views with an alpha channel (else composited
    /// on black).
    pub alpha_mask: bool,
    /// Remove the prompted objects first and train on the inpainted views.
    pub prompts: Option<PathBuf>,
    pub device: DeviceRequest,
    /// Write `out/before_after.mp4` (every training view rendered once more; off skips it and
    /// says so in the run record).
    pub before_after: bool,
}

/// What a training run produced, besides its files.
pub struct TrainOutcome {
    /// What `out/metrics.json` holds.
    pub metrics: serde_json::Value,
    pub scores: EvalScores,
    pub test_views: usize,
    /// The trained model, on the device it trained on.
    pub model: Model,
    /// "trained N steps (… s), … -> OUT".
    pub summary: String,
    /// The device it trained on, as the run record says it.
    pub device: serde_json::Value,
    /// The scene as loaded for the run (poses, cameras, split), for callers that render more.
    pub scene: Scene,
}

/// The whole `homer train` run for a configuration already loaded.
pub fn train(config: &Config, request: &TrainRequest) -> Result<TrainOutcome, PipelineError> {
    let mut report = RunReport::new("train", config);
    // What a killed earlier run left half-written (never under a final name) goes first; see
    // "Interrupted runs" in docs/DEVELOPMENT.md for what a rerun redoes.
    crate::fsutil::remove_stale_temps(&request.out);
    let (scene, mut input) = load_training_input(request, &mut report)?;
    if request.backend == Backend::Gs {
        super::points::choose_points(
            config,
            &mut input,
            Some(&request.out.join("points")),
            &mut report,
        )
        .context("choosing the initial points")?;
    }
    let what = match request.backend {
        Backend::Gs => "splat trainer",
        Backend::Nerf => "NeRF trainer",
    };
    let opts = training_options(config, request, what, &mut report)?;
    remove_if_prompted(config, request, &opts.device, &mut input, &mut report)?;
    let test_views = scene_input::views_from_scene(&scene, Split::Test, Default::default())
        .context("reading the test views")?;
    // SPIn-NeRF's test_label/ masks, when the scene has them, give the bbox scores.
    let test_masks = test_masks(&scene)?;
    tracing::info!(
        train = input.views.len(),
        test = test_views.len(),
        points = input.points.len(),
        "scene loaded"
    );
    crate::fsutil::ensure_dir(&request.out)?;
    let device = opts.device.record(request.device);
    let (model, mut metrics, history, summary) = match request.backend {
        Backend::Gs => train_splats(config, &input, &opts, &request.out, &mut report)?,
        Backend::Nerf => train_nerf(config, &input, &opts, &request.out, &mut report)?,
    };
    let render_dir = request.out.join("renders").join("test");
    report.stage("render test views", || {
        render_jobs(
            &model,
            &test_jobs(&test_views),
            config.gs.background,
            &render_dir,
        )
    })?;
    // One held-out view's depth for the report: a single frame, cheap beside the test renders,
    // into renders/depth/.
    if let Some(first) = test_jobs(&test_views).into_iter().next() {
        let depth_only = RenderOutputs {
            outputs: crate::render::outputs::Outputs::DEPTH,
            ..RenderOutputs::default()
        };
        let rendered = report.stage("render test depth", || {
            render_outputs(
                &model,
                &[first],
                config.gs.background,
                &request.out.join("renders"),
                &depth_only,
            )
        })?;
        report.metric("depth_preview", &rendered.depth);
    }
    // Scored as written (8-bit PNG), with one protocol and scorer for both backends.
    let scores = report
        .stage("score test views", || {
            score_test_renders(&test_views, &test_masks, &render_dir, &config.eval)
        })
        .context("scoring the test views")?;
    write_train_metrics(
        &request.out,
        &mut metrics,
        &scores,
        test_views.len(),
        &mut report,
    )?;
    if request.before_after {
        write_before_after(&model, &scene, config, &request.out, &mut report);
    } else {
        report.metric(
            "before_after_video",
            serde_json::json!({"skipped": "--no-video"}),
        );
    }
    report.metric("history", &history);
    report.write(&request.out.join("run.json"))?;
    super::pages::train_page(
        &request.out,
        &report,
        &scores,
        &test_views,
        &test_masks,
        &render_dir,
    )?;
    Ok(TrainOutcome {
        metrics,
        scores,
        test_views: test_views.len(),
        model,
        summary,
        device,
        scene,
    })
}

/// `out/before_after.mp4` (see [`before_after_video`]), recorded in the run record. The model and
/// its scores are already written: a failure here is a warning in the log and the record, not a
/// failed run.
fn write_before_after(
    model: &Model,
    scene: &Scene,
    config: &Config,
    out: &Path,
    report: &mut RunReport,
) {
    let path = out.join(BEFORE_AFTER_FILE);
    let made = report.stage("before/after video", || {
        before_after_video(model, scene, config.gs.background, &path, BEFORE_AFTER_FPS)
    });
    match made {
        Ok(info) => {
            tracing::info!(
                "{}: {} training views beside their renders ({:.1} ms a frame to encode)",
                path.display(),
                info.frames,
                1000.0 * info.encode_seconds / info.frames.max(1) as f64
            );
            report.metric("before_after_video", &info);
        }
        Err(e) => {
            tracing::warn!("no {}: {e}", path.display());
            report.metric(
                "before_after_video",
                serde_json::json!({"error": e.to_string()}),
            );
        }
    }
}

/// A trained model, its metrics so far, its step history and its summary line.
type Trained = (Model, serde_json::Value, serde_json::Value, String);

fn train_splats(
    config: &Config,
    input: &TrainInput,
    opts: &TrainOptions,
    out: &Path,
    report: &mut RunReport,
) -> Result<Trained, PipelineError> {
    let trained = report
        .stage("train", || gs::train_gs(input, &config.gs, opts))
        .context("training")?;
    let model_path = out.join("model.ply");
    report
        .stage("write model", || {
            crate::field::gs::ply::save(&trained.splats, &model_path)
        })
        .with_context(|| format!("writing {}", model_path.display()))?;
    // The same model as the viewers' compact file (about a tenth of the PLY), so a run's result
    // opens in SuperSplat or Spark without a `homer export` step. A run pruned to no splats has
    // no .spz (the format's readers refuse an empty file); its empty model.ply says so.
    let spz_path = out.join("model.spz");
    if !trained.splats.is_empty() {
        report
            .stage("write model.spz", || {
                export::save(
                    export::Format::Spz,
                    &trained.splats,
                    trained.sh_degree,
                    &spz_path,
                )
            })
            .with_context(|| format!("writing {}", spz_path.display()))?;
    }
    let metrics = serde_json::json!({
        "steps": trained.steps_done,
        "splats": trained.splats.len(),
        "mask_loss_views": trained.perceptual_views,
        "train_seconds": trained.seconds,
        "seconds_per_step": trained.seconds / (trained.steps_done - trained.resumed_from.unwrap_or(0)).max(1) as f64,
        "init": trained.init,
        "resumed_from": trained.resumed_from,
        "skipped_steps": trained.skipped_steps,
        "scene_scale": trained.scene_scale,
        "schedule": trained.schedule,
    });
    let summary = format!(
        "trained {} steps ({:.0} s), {} splats -> {}",
        trained.steps_done,
        trained.seconds,
        trained.splats.len(),
        out.display()
    );
    let history = serde_json::to_value(&trained.history)?;
    // On the device that trained the splats.
    let model = Model::Splats(
        trained.splats,
        trained.sh_degree,
        opts.device.device.clone(),
    );
    Ok((model, metrics, history, summary))
}

fn train_nerf(
    config: &Config,
    input: &TrainInput,
    opts: &TrainOptions,
    out: &Path,
    report: &mut RunReport,
) -> Result<Trained, PipelineError> {
    let cfg = &config.nerf;
    let trained = report
        .stage("train", || crate::train::nerf::train_nerf(input, cfg, opts))
        .context("training the NeRF")?;
    let model_path = out.join("model");
    report
        .stage("write model", || trained.model.save(&model_path))
        .with_context(|| format!("writing {}", model_path.display()))?;
    let trained_steps = trained.steps_done - trained.resumed_from.unwrap_or(0);
    let metrics = serde_json::json!({
        "backend": "nerf",
        "steps": trained.steps_done,
        "rays_per_batch": cfg.rays_per_batch,
        "train_seconds": trained.seconds,
        "seconds_per_step": trained.seconds / trained_steps.max(1) as f64,
        "step_times": trained.step_times,
        "resumed_from": trained.resumed_from,
        "skipped_steps": trained.skipped_steps,
    });
    let summary = format!(
        "trained the NeRF {} steps ({:.0} s) -> {}",
        trained.steps_done,
        trained.seconds,
        out.display()
    );
    let history = serde_json::to_value(&trained.history)?;
    let model = Model::Nerf(Box::new(trained.model), opts.device.device.clone());
    Ok((model, metrics, history, summary))
}

/// The run options: `out/checkpoint.bin`, `--resume`, a progress bar, and the device the request
/// resolves to, which goes into the run record.
fn training_options(
    config: &Config,
    request: &TrainRequest,
    what: &str,
    report: &mut RunReport,
) -> Result<TrainOptions, PipelineError> {
    let device: ComputeDevice = crate::compute::select(request.device)?;
    tracing::info!("{what} on {}", device.description);
    report.metric("device", device.record(request.device));
    let (mask_loss, lpips) = match request.backend {
        Backend::Gs => (config.gs.mask_loss, &config.gs.mask_lpips),
        Backend::Nerf => (config.nerf.mask_loss, &config.nerf.mask_lpips),
    };
    report.metric("mask_loss", mask_loss.name());
    // Loaded here, where the weights' folder is known; a missing file is an error naming it
    // (the loss was asked for), not a silent fallback to L1.
    let perceptual = if mask_loss.uses_lpips() {
        let dir = crate::eval::protocol::resolve_weights(&config.eval.lpips_weights_dir);
        let net = crate::eval::lpips::Lpips::load(&dir, lpips.net).with_context(|| {
            format!(
                "{}.mask_loss = {} needs the LPIPS weights",
                request.backend.section(),
                mask_loss.name()
            )
        })?;
        Some(std::sync::Arc::new(net))
    } else {
        None
    };
    Ok(TrainOptions {
        checkpoint: Some(request.out.join("checkpoint.bin")),
        resume: request.resume,
        show_progress: true,
        device,
        perceptual,
    })
}

/// The scene and its training views (with ignore masks when asked).
fn load_training_input(
    request: &TrainRequest,
    report: &mut RunReport,
) -> Result<(Scene, TrainInput), PipelineError> {
    let scene = report
        .stage("load scene", || {
            Scene::load(
                &request.scene,
                &LoadOptions {
                    image_folder: request.images.clone(),
                },
            )
        })
        .with_context(|| format!("loading the scene {}", request.scene.display()))?;
    let input = report
        .stage("load views", || {
            scene_input::train_input(
                &scene,
                scene_input::IgnoreMasks {
                    scene_masks: request.ignore_masks,
                    alpha: request.alpha_mask,
                },
            )
        })
        .context("reading the training views")?;
    Ok((scene, input))
}

/// With prompts, removes the objects from the training views in memory (see
/// [`remove_before_training`]).
fn remove_if_prompted(
    config: &Config,
    request: &TrainRequest,
    device: &ComputeDevice,
    input: &mut TrainInput,
    report: &mut RunReport,
) -> Result<(), PipelineError> {
    if let Some(prompts_path) = &request.prompts {
        let prompts = Prompts::load(prompts_path)?;
        remove_before_training(config, input, &prompts, device, &request.out, report)
            .with_context(|| format!("removing the objects of {}", prompts_path.display()))?;
    }
    Ok(())
}

/// Runs the removal on the training views (the prompted view must be one of them) and swaps the
/// inpainted images into `input` in memory (moving them out of the returned removal); the
/// removal's files go to `out/remove/`. With `inpaint.seen`, the first reconstruction trains on
/// `device` and the views' pixels it found seen by other views are ignored in training.
pub fn remove_before_training(
    config: &Config,
    input: &mut TrainInput,
    prompts: &Prompts,
    device: &ComputeDevice,
    out: &Path,
    report: &mut RunReport,
) -> Result<RemovalOutcome, PipelineError> {
    let names: Vec<String> = input.views.iter().map(|v| v.name.clone()).collect();
    if !names.contains(&prompts.view) {
        bail!(
            "the prompted view {} is not a training view (training views: {} …)",
            prompts.view,
            names.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        );
    }
    let images: Vec<_> = input.views.iter().map(|v| v.image.clone()).collect();
    let remove_dir = out.join("remove");
    let mut geometry = fill_geometry(input);
    super::points::complete_for_the_check(config, &images, &mut geometry, report)?;
    let mut outcome = remove_and_write(
        config,
        &images,
        &names,
        prompts,
        Some(&geometry),
        Some((input, device)),
        &remove_dir,
        report,
    )?;
    tracing::info!("{}", outcome.summary_line(&remove_dir));
    // The removal keeps the order it was given, so image v belongs to training view v.
    // Without what the hull added (`homm.posed.hull`): that region is in most views' masks by
    // construction, so the object's points are dropped by them; its halo is not, and the
    // points of what surrounds the object stay.
    let masks = &outcome.removal.masks;
    let undisputed: Vec<Mask> = match masks.disputed.is_empty() {
        true => masks.union_masks.clone(),
        false => (masks.union_masks.iter().zip(&masks.disputed))
            .map(|(m, d)| m.difference(d))
            .collect(),
    };
    let dropped = scene_input::drop_points_inside_masks(input, &undisputed);
    tracing::info!(
        dropped,
        kept = input.points.len(),
        "sparse points on the removed objects dropped"
    );
    report.metric("points_dropped_on_removed_objects", dropped);
    // From the prompted view only, as InFusion seeds from its one reference fill: every other
    // view's fill is a reprojection of it or invented afresh, and on a 360° capture the holes
    // of the far views straddle depth edges whose interpolated depths would float seeds in
    // front of the surface (dtu_scan24: white floaters; docs/BENCHMARKS.md).
    let fill = &outcome.removal.fill;
    let s = outcome.removal.masks.source_index;
    let source_hole = match &outcome.removal.seen {
        Some(seen) => outcome.removal.masks.union_masks[s].difference(&seen[s]),
        None => outcome.removal.masks.union_masks[s].clone(),
    };
    let seeds = crate::inpaint::depth::unproject_fill(
        &fill.images[s..=s],
        std::slice::from_ref(&source_hole),
        &fill.depths[s..=s],
        &geometry.cameras[s..=s],
        config.inpaint.depth.seed_points,
    );
    if !seeds.is_empty() {
        tracing::info!(
            seeds = seeds.len(),
            "points seeded from the fill at its depth"
        );
    }
    report.metric("points_seeded_from_fill", seeds.len());
    input.points.extend(seeds);
    // The pixels the fill replaced, for a trainer's `mask_loss`.
    let mut filled = crate::inpaint::remove::filled_masks(&outcome.removal, &config.inpaint);
    // What other views saw is trained from their photographs, not from this view's copy of the
    // first reconstruction.
    if let Some(seen) = outcome
        .removal
        .seen
        .as_ref()
        .filter(|_| config.inpaint.seen.ignore_seen)
    {
        input.ignore_also(seen)?;
    }
    // Fills each view invented on its own disagree with their neighbours' (`ignore_invented`).
    if config.inpaint.ignore_invented {
        let invented = fill.invented_outside(s);
        let ignored: usize = invented.iter().map(Mask::count).sum();
        tracing::info!(
            pixels = ignored,
            "pixels invented outside the prompted view ignored in training"
        );
        report.metric("ignored_invented_px", ignored);
        // Nor does an LPIPS `mask_loss` train them.
        for (filled, invented) in filled.iter_mut().zip(&invented) {
            *filled = filled.difference(invented);
        }
        input.ignore_also(&invented)?;
    }
    // Where the hull added to a view's mask, its segmentation disagreed with the other views:
    // neither the photograph nor the fill is trusted there (`homm.posed.hull`).
    let left_out = disputed_left_out(
        &outcome.removal.masks,
        config.homm.posed.hull.ignore_in_training,
    );
    if !left_out.is_empty() {
        let grown = leave_out_of_the_fills(&left_out, config.inpaint.mask_dilation_px, &mut filled);
        let ignored: usize = grown.iter().map(Mask::count).sum();
        tracing::info!(
            pixels = ignored,
            "pixels of views whose masks the hull completed ignored in training"
        );
        report.metric("ignored_disputed_px", ignored);
        input.ignore_also(&grown)?;
    }
    input.replace_with_fills(std::mem::take(&mut outcome.removal.fill.images), filled)?;
    Ok(outcome)
}

/// What `mode` leaves out of training of the views whose masks the hull completed: nothing
/// (an empty list), the pixels it added, or those views' whole holes (the others' masks empty).
fn disputed_left_out(masks: &MaskPropagation, mode: IgnoreDisputed) -> Vec<Mask> {
    match mode {
        IgnoreDisputed::None => Vec::new(),
        IgnoreDisputed::Added => masks.disputed.clone(),
        IgnoreDisputed::Hole => (masks.disputed.iter().zip(&masks.union_masks))
            .map(|(added, hole)| match added.is_empty() {
                true => Mask::new(hole.width(), hole.height()),
                false => hole.clone(),
            })
            .collect(),
    }
}

/// `region` grown as the holes were (`inpaint.mask_dilation_px`, so the fill's seam goes with
/// it), taken out of `filled` (an LPIPS `mask_loss` does not train it either); the grown masks,
/// for the trainer to ignore.
fn leave_out_of_the_fills(region: &[Mask], dilation_px: u32, filled: &mut [Mask]) -> Vec<Mask> {
    let grown: Vec<Mask> = region.iter().map(|m| m.dilated(dilation_px)).collect();
    for (filled, left_out) in filled.iter_mut().zip(&grown) {
        *filled = filled.difference(left_out);
    }
    grown
}

/// The training views' cameras and the points, as the depth-based fill takes them.
fn fill_geometry(input: &TrainInput) -> FillGeometry {
    FillGeometry {
        cameras: input
            .views
            .iter()
            .map(|v| PosedCamera {
                camera: v.camera.clone(),
                pose: v.cam_to_world,
            })
            .collect(),
        points: input.points.iter().map(|(p, _)| *p).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_mode_leaves_out_what_it_names_of_the_disputed_views() {
        let (w, h) = (30, 20);
        let hole = Mask::from_fn(w, h, |x, y| (5..20).contains(&x) && (4..16).contains(&y));
        let added = Mask::from_fn(w, h, |x, y| (17..20).contains(&x) && (4..16).contains(&y));
        let masks = MaskPropagation {
            view_names: vec!["a.png".into(), "b.png".into()],
            source_index: 0,
            object_masks: vec![vec![hole.clone()], vec![hole.clone()]],
            union_masks: vec![hole.clone(), hole.clone()],
            pair_homographies: vec![None],
            view_status: Vec::new(),
            posed: Vec::new(),
            disputed: vec![Mask::new(w, h), added.clone()],
        };
        assert!(disputed_left_out(&masks, IgnoreDisputed::None).is_empty());
        assert_eq!(
            disputed_left_out(&masks, IgnoreDisputed::Added),
            vec![Mask::new(w, h), added]
        );
        assert_eq!(
            disputed_left_out(&masks, IgnoreDisputed::Hole),
            vec![Mask::new(w, h), hole]
        );
        let undisputed = MaskPropagation {
            disputed: Vec::new(),
            ..masks
        };
        assert!(disputed_left_out(&undisputed, IgnoreDisputed::Hole).is_empty());
    }

    #[test]
    fn a_region_left_out_is_grown_like_the_holes_and_taken_out_of_the_fills() {
        let (w, h) = (40, 30);
        let region = Mask::from_fn(w, h, |x, y| (10..14).contains(&x) && (10..14).contains(&y));
        let hole = Mask::from_fn(w, h, |x, y| (5..30).contains(&x) && (5..25).contains(&y));
        let mut filled = vec![hole.clone(), hole.clone()];
        let regions = [region.clone(), Mask::new(w, h)];
        let grown = leave_out_of_the_fills(&regions, 2, &mut filled);
        assert_eq!(grown[0], region.dilated(2));
        assert_eq!(grown[0].count(), 8 * 8);
        assert!(grown[1].is_empty());
        assert_eq!(filled[0], hole.difference(&region.dilated(2)));
        assert_eq!(
            filled[1], hole,
            "a view with nothing left out keeps its fill"
        );
    }
}
