//! Training the NeRF from posed views held in memory (the same `TrainInput` the splat trainer
//! takes, so `homer train --prompts` hands over the inpainted views alike).
//!
//! Each step: `rays_per_batch` random pixels over all training views (ignored pixels never
//! drawn), marched through the proposal samplers and the field (`render::march`) on burn's
//! autodiff-flex device; loss = RGB MSE + `interlevel_mult` · interlevel + `distortion_mult` ·
//! distortion; burn autodiff (the hash grids' backward is the custom op's); Adam (eps 1e−15)
//! on every tensor that received a gradient, with one learning rate decaying exponentially
//! from `lr` to `lr_final` over the run (on a GPU the parameters, moments and update stay on
//! the device, `resident.rs`). The proposal fields get gradients only on nerfacto's
//! update steps (an interval rising from 1 to 5 over the warm-up), otherwise they run as
//! constants, which also skips their backward. A non-finite loss or gradient skips the step;
//! more than `max_bad_steps` in a row stop the run with an error. Checkpoints (parameters,
//! Adam moments, step) are written atomically and a resumed run continues from the step saved.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use burn::tensor::{Tensor, TensorData};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::field::{Architecture, FieldTensors};
use super::model::{AdamState, ModelError, NerfCheckpoint, NerfModel};
use super::render::{self, Rays};
use super::resident::ResidentParams;
use super::sampler::{self, SceneNorm};
use super::{NerfConfig, NerfError, volume};
use crate::compute::tensor_values;
use crate::train::loss::psnr_from_mse;
use crate::train::{TrainInput, TrainOptions, adam};

#[derive(Debug, thiserror::Error)]
pub enum NerfTrainError {
    #[error("no training views")]
    NoViews,
    #[error("no training pixels: every pixel of every training view is ignored")]
    NoPixels,
    #[error("view {view}: image is {image_w}×{image_h} but its camera is {camera_w}×{camera_h}")]
    ImageSize {
        view: String,
        image_w: u32,
        image_h: u32,
        camera_w: u32,
        camera_h: u32,
    },
    #[error("view {view}: ignore mask is {mask_w}×{mask_h}, image is {image_w}×{image_h}")]
    MaskSize {
        view: String,
        mask_w: u32,
        mask_h: u32,
        image_w: u32,
        image_h: u32,
    },
    #[error(
        "training diverged: {count} consecutive steps up to step {step} had a non-finite loss or \
         gradient; lower nerf.lr or check the input images"
    )]
    Diverged { step: u64, count: u32 },
    #[error("--resume: no checkpoint at {0}")]
    NoCheckpoint(PathBuf),
    #[error(
        "--resume: the checkpoint {path} was trained with another architecture or image count \
         ({problem}); train afresh or use its configuration"
    )]
    CheckpointMismatch { path: PathBuf, problem: String },
    #[error(transparent)]
    Nerf(#[from] NerfError),
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// A sample of the training curve.
#[derive(Clone, Debug, Serialize)]
pub struct NerfStepLog {
    pub step: u64,
    pub loss: f32,
    pub psnr: f32,
}

/// Mean wall time per step of each phase, seconds.
#[derive(Clone, Debug, Default, Serialize)]
pub struct StepTimes {
    pub sample_and_forward: f64,
    pub backward: f64,
    pub optimizer: f64,
}

/// The outcome of a run.
#[derive(Clone, Debug)]
pub struct NerfTrained {
    pub model: NerfModel,
    pub steps_done: u64,
    pub resumed_from: Option<u64>,
    pub skipped_steps: u64,
    pub seconds: f64,
    pub history: Vec<NerfStepLog>,
    pub step_times: StepTimes,
}

/// Training pixels: per view its target colours, and the (view, pixel) pairs that may be drawn.
struct Pool {
    targets: Vec<Vec<f32>>,
    pairs: Vec<(u32, u32)>,
}

fn pool(input: &TrainInput) -> Result<Pool, NerfTrainError> {
    let mut targets = Vec::new();
    let mut pairs = Vec::new();
    for (vi, view) in input.views.iter().enumerate() {
        render::check_camera(&view.camera, &view.name)?;
        let (w, h) = view.image.dimensions();
        if (w, h) != (view.camera.width, view.camera.height) {
            return Err(NerfTrainError::ImageSize {
                view: view.name.clone(),
                image_w: w,
                image_h: h,
                camera_w: view.camera.width,
                camera_h: view.camera.height,
            });
        }
        if let Some(m) = &view.ignore
            && m.dimensions() != (w, h)
        {
            return Err(NerfTrainError::MaskSize {
                view: view.name.clone(),
                mask_w: m.width(),
                mask_h: m.height(),
                image_w: w,
                image_h: h,
            });
        }
        let ignore = view.ignore.as_ref().map(|m| m.as_slice());
        for p in 0..(w * h) {
            if ignore.is_none_or(|m| !m[p as usize]) {
                pairs.push((vi as u32, p));
            }
        }
        targets.push(view.image.as_raw().clone());
    }
    if pairs.is_empty() {
        return Err(NerfTrainError::NoPixels);
    }
    Ok(Pool { targets, pairs })
}

/// Learning rate at `step`: exponential from `lr` to `lr_final` over `steps`.
fn learning_rate(cfg: &NerfConfig, step: u64) -> f32 {
    let frac = if cfg.steps == 0 {
        1.0
    } else {
        (step as f32 / cfg.steps as f32).min(1.0)
    };
    cfg.lr * (cfg.lr_final / cfg.lr).powf(frac)
}

/// Trains the NeRF on `input.views`.
pub fn train_nerf(
    input: &TrainInput,
    cfg: &NerfConfig,
    opts: &TrainOptions,
) -> Result<NerfTrained, NerfTrainError> {
    if input.views.is_empty() {
        return Err(NerfTrainError::NoViews);
    }
    let pool = pool(input)?;
    let device = opts.device.device.clone();
    crate::compute::check_device(&device).map_err(NerfError::from)?;
    let ad = device.clone().autodiff();
    let num_images = input.views.len();
    let arch = Architecture::new(cfg, num_images)?;
    let poses: Vec<_> = input.views.iter().map(|v| v.cam_to_world).collect();
    let norm = SceneNorm::from_poses(&poses);
    let (mut model, mut adam_state, start_step) = match (&opts.checkpoint, opts.resume) {
        (Some(path), true) => {
            if !path.exists() {
                return Err(NerfTrainError::NoCheckpoint(path.clone()));
            }
            let ck = NerfCheckpoint::load(path)?;
            let same = ck.model.arch.specs == arch.specs;
            if !same || ck.model.num_images != num_images {
                return Err(NerfTrainError::CheckpointMismatch {
                    path: path.clone(),
                    problem: format!(
                        "{} images and {} tensors there, {num_images} images and {} tensors here",
                        ck.model.num_images,
                        ck.model.arch.specs.len(),
                        arch.specs.len()
                    ),
                });
            }
            tracing::info!(step = ck.model.steps, "resuming from {}", path.display());
            let step = ck.model.steps;
            let mut model = ck.model;
            // Schedules follow the configuration given now (e.g. more steps).
            model.config = cfg.clone();
            (model, ck.adam, step)
        }
        (None, true) => {
            return Err(NerfTrainError::NoCheckpoint(PathBuf::from(
                "(no checkpoint path given)",
            )));
        }
        _ => {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(cfg.seed);
            let params = arch.init(&mut rng, cfg.appearance_init_std);
            let adam = AdamState::zeros(&params);
            (
                NerfModel {
                    config: cfg.clone(),
                    arch: arch.clone(),
                    norm,
                    num_images,
                    steps: 0,
                    params,
                },
                adam,
                0,
            )
        }
    };
    let mut rng =
        rand_pcg::Pcg64::seed_from_u64(cfg.seed.wrapping_add(start_step.wrapping_mul(0x9E37_79B9)));
    let bar = opts.show_progress.then(|| {
        let b = crate::progress::bar(cfg.steps, "train nerf");
        b.set_position(start_step);
        b
    });
    let save = |model: &NerfModel, adam: &AdamState| -> Result<(), NerfTrainError> {
        if let Some(path) = &opts.checkpoint {
            NerfCheckpoint {
                model: model.clone(),
                adam: adam.clone(),
            }
            .save(path)?;
        }
        Ok(())
    };
    let mut resident = opts
        .device
        .is_gpu()
        .then(|| ResidentParams::upload(&model.params, &adam_state, &device));
    let started = Instant::now();
    let mut times = [Duration::ZERO; 3];
    let mut history = Vec::new();
    let (mut skipped, mut bad_run, mut timed_steps) = (0u64, 0u32, 0u64);
    let mut since_update = 0u64;
    let (mut ema_loss, mut ema_psnr) = (f32::NAN, f32::NAN);
    let mut step = start_step;
    let r = cfg.rays_per_batch;
    while step < cfg.steps {
        if cfg.time_limit_s > 0.0 && started.elapsed().as_secs_f64() > cfg.time_limit_s {
            tracing::warn!(
                step,
                "time limit of {} s reached; stopping early",
                cfg.time_limit_s
            );
            break;
        }
        let t0 = Instant::now();
        since_update += 1;
        let interval =
            sampler::update_interval(step, cfg.proposal_warmup, cfg.proposal_update_every);
        let update = since_update as f64 > interval || step < 10;
        if update {
            since_update = 0;
        }
        let anneal = sampler::anneal(step, cfg.anneal_slope, cfg.anneal_steps);
        let mut rays = Rays {
            origins: Vec::with_capacity(r),
            dirs: Vec::with_capacity(r),
            images: Some(Vec::with_capacity(r)),
        };
        let mut target = Vec::with_capacity(r * 3);
        for _ in 0..r {
            let (vi, p) = pool.pairs[rng.random_range(0..pool.pairs.len())];
            let view = &input.views[vi as usize];
            let w = view.camera.width;
            let (x, y) = (p % w, p / w);
            let (o, d) = model.norm.ray(
                &view.camera,
                &view.cam_to_world,
                x as f64 + 0.5,
                y as f64 + 0.5,
            );
            rays.origins.push(o);
            rays.dirs.push(d);
            if let Some(images) = rays.images.as_mut() {
                images.push(vi);
            }
            target
                .extend_from_slice(&pool.targets[vi as usize][p as usize * 3..p as usize * 3 + 3]);
        }
        let track = |i| update || !Architecture::is_proposal_param(i);
        let leaves = match &resident {
            Some(r) => FieldTensors::from_leaves(&model.arch, r.leaves(track)),
            None => FieldTensors::new(&model.arch, &model.params, &ad, track),
        };
        let marched = render::march(
            &model.arch,
            cfg,
            &leaves,
            &rays,
            anneal,
            Some(&mut rng),
            &ad,
        );
        let target = Tensor::<2>::from_data(TensorData::new(target, [r, 3]), &ad);
        let diff = marched.rgb - target;
        let mse = (diff.clone() * diff).mean();
        let mse_value = tensor_values(mse.clone().detach())[0];
        let mut loss = mse;
        if update && cfg.interlevel_mult != 0.0 {
            let fine_w = tensor_values(marched.fine_weights.clone().detach());
            for (bins, w) in &marched.proposals {
                loss = loss
                    + volume::interlevel(&marched.fine, &fine_w, bins, w.clone())
                        * cfg.interlevel_mult;
            }
        }
        if cfg.distortion_mult != 0.0 {
            loss = loss
                + volume::distortion(marched.fine_weights, &marched.fine) * cfg.distortion_mult;
        }
        let loss_value = tensor_values(loss.clone().detach())[0];
        let t1 = Instant::now();
        let grads = loss.backward();
        let tensor_grads: Vec<Option<Tensor<1>>> =
            leaves.params.iter().map(|p| p.grad(&grads)).collect();
        // On the device only a finiteness flag comes back; on the CPU the gradients themselves.
        let (grads_finite, grad_values) = match &resident {
            Some(_) => {
                let probe = ResidentParams::non_finite_probe(&tensor_grads, &device);
                (tensor_values(probe)[0].is_finite(), Vec::new())
            }
            None => {
                let values: Vec<Option<Vec<f32>>> = tensor_grads
                    .iter()
                    .map(|g| g.clone().map(tensor_values))
                    .collect();
                let ok = values
                    .iter()
                    .flatten()
                    .all(|g| g.iter().all(|v| v.is_finite()));
                (ok, values)
            }
        };
        let t2 = Instant::now();
        step += 1;
        model.steps = step;
        let finite = loss_value.is_finite() && grads_finite;
        if !finite {
            skipped += 1;
            bad_run += 1;
            tracing::warn!(
                step,
                loss = loss_value,
                "non-finite loss or gradient: step skipped"
            );
            if bad_run > cfg.max_bad_steps {
                return Err(NerfTrainError::Diverged {
                    step,
                    count: bad_run,
                });
            }
            continue;
        }
        bad_run = 0;
        let lr = learning_rate(cfg, step);
        if let Some(r) = resident.as_mut() {
            for (i, g) in tensor_grads.into_iter().enumerate() {
                if let Some(g) = g {
                    r.step(i, g, lr, cfg.adam_eps);
                }
            }
        }
        for (i, g) in grad_values.iter().enumerate() {
            if let Some(g) = g {
                adam_state.t[i] += 1;
                adam::update(
                    &mut model.params[i],
                    &mut adam_state.m[i],
                    &mut adam_state.v[i],
                    g,
                    lr,
                    cfg.adam_eps,
                    adam_state.t[i],
                );
            }
        }
        let t3 = Instant::now();
        times[0] += t1 - t0;
        times[1] += t2 - t1;
        times[2] += t3 - t2;
        timed_steps += 1;
        let psnr = psnr_from_mse(mse_value as f64) as f32;
        ema_loss = if ema_loss.is_nan() {
            loss_value
        } else {
            0.9 * ema_loss + 0.1 * loss_value
        };
        ema_psnr = if ema_psnr.is_nan() {
            psnr
        } else {
            0.9 * ema_psnr + 0.1 * psnr
        };
        if step.is_multiple_of(10) || step == cfg.steps {
            if let Some(b) = &bar {
                b.set_position(step);
                b.set_message(format!("loss {ema_loss:.4} psnr {ema_psnr:.2}"));
            }
            if step.is_multiple_of(100) {
                tracing::info!(step, loss = ema_loss, psnr = ema_psnr, "training nerf");
            }
            history.push(NerfStepLog {
                step,
                loss: ema_loss,
                psnr: ema_psnr,
            });
        }
        if cfg.checkpoint_every > 0 && step.is_multiple_of(cfg.checkpoint_every) {
            if let Some(r) = &resident {
                r.download(&mut model.params, &mut adam_state);
            }
            save(&model, &adam_state)?;
        }
    }
    if let Some(r) = &resident {
        r.download(&mut model.params, &mut adam_state);
    }
    save(&model, &adam_state)?;
    if let Some(b) = &bar {
        b.finish_with_message(format!("loss {ema_loss:.4} psnr {ema_psnr:.2}"));
    }
    let per = |d: Duration| d.as_secs_f64() / timed_steps.max(1) as f64;
    Ok(NerfTrained {
        model,
        steps_done: step,
        resumed_from: (start_step > 0).then_some(start_step),
        skipped_steps: skipped,
        seconds: started.elapsed().as_secs_f64(),
        history,
        step_times: StepTimes {
            sample_and_forward: per(times[0]),
            backward: per(times[1]),
            optimizer: per(times[2]),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::RgbImage;
    use crate::scene::{Camera, CameraModel, Pose};
    use crate::train::TrainView;

    fn tiny() -> NerfConfig {
        NerfConfig {
            steps: 40,
            rays_per_batch: 32,
            checkpoint_every: 0,
            max_bad_steps: 3,
            ..crate::field::nerf::model::tests::tiny_config()
        }
    }

    fn view(camera: Camera, fill: f32) -> TrainView {
        let mut image = RgbImage::new(16, 12);
        image
            .pixels_mut()
            .for_each(|p| *p = ::image::Rgb([fill, 0.5, 0.5]));
        TrainView {
            name: "v.png".into(),
            image,
            camera,
            cam_to_world: Pose::identity(),
            ignore: None,
            near_far: None,
        }
    }

    #[test]
    fn persistent_non_finite_losses_stop_the_run() {
        let cam = Camera::pinhole(1, 16, 12, 10.0, 10.0, 8.0, 6.0);
        let input = TrainInput {
            views: vec![view(cam, f32::NAN)],
            points: Vec::new(),
        };
        let err = train_nerf(&input, &tiny(), &TrainOptions::default()).unwrap_err();
        assert!(
            matches!(err, NerfTrainError::Diverged { step: 4, count: 4 }),
            "{err}"
        );
    }

    #[test]
    fn distorted_cameras_and_fully_ignored_views_are_refused() {
        let mut cam = Camera::pinhole(1, 16, 12, 10.0, 10.0, 8.0, 6.0);
        cam.model = CameraModel::OpenCv;
        cam.params = vec![10.0, 10.0, 8.0, 6.0, 0.1, 0.0, 0.0, 0.0];
        let input = TrainInput {
            views: vec![view(cam, 0.5)],
            points: Vec::new(),
        };
        let err = train_nerf(&input, &tiny(), &TrainOptions::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("v.png") && err.contains("OPENCV"), "{err}");
        let mut v = view(Camera::pinhole(1, 16, 12, 10.0, 10.0, 8.0, 6.0), 0.5);
        v.ignore = Some(crate::image::Mask::from_fn(16, 12, |_, _| true));
        let input = TrainInput {
            views: vec![v],
            points: Vec::new(),
        };
        let err = train_nerf(&input, &tiny(), &TrainOptions::default()).unwrap_err();
        assert!(matches!(err, NerfTrainError::NoPixels), "{err}");
    }
}
