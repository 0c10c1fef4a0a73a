//! The NeRF training loop as a struct, in the shape of the splat trainer: [`NerfTrainer::new`]
//! makes the run's starting state (the pixel pool, the architecture, the model and Adam from
//! a fresh initialisation or a checkpoint), [`NerfTrainer::step`] takes one optimisation step
//! and [`NerfTrainer::run`] loops it with the step log and checkpoints. The NeRF has nothing
//! to refine between steps: its size is fixed by the architecture.
//!
//! On the CPU the parameters and moments are host vectors and each step brings the gradients
//! back for the host Adam; on a GPU they stay on the device (`resident`) and a step reads back
//! only the loss and a finiteness flag, the host copy refreshed for checkpoints and the result.

use std::time::{Duration, Instant};

use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::checkpoint::NerfCheckpoint;
use super::pool::Pool;
use super::schedule::{ProposalUpdates, learning_rate};
use super::{NerfTrainError, NerfTrained, StepTimes};
use crate::compute::tensor_values;
use crate::eval::lpips_loss::{PerceptualTarget, mask_loss_network};
use crate::eval::lpips_tensors::LpipsTensors;
use crate::eval::metrics::psnr_from_mse;
use crate::field::nerf::field::{Architecture, FieldTensors};
use crate::field::nerf::model::NerfModel;
use crate::field::nerf::render::{self, Rays};
use crate::field::nerf::sampler::{self, SceneNorm};
use crate::field::nerf::{NerfConfig, NerfError, volume};
use crate::train::adam::AdamState;
use crate::train::guard::{DivergenceGuard, time_limit_reached};
use crate::train::log::{Curve, StepStats};
use crate::train::options::step_rng;
use crate::train::resident::ResidentParams;
use crate::train::{TrainInput, TrainOptions};

/// A NeRF training run in progress.
pub struct NerfTrainer<'a> {
    input: &'a TrainInput,
    cfg: &'a NerfConfig,
    opts: &'a TrainOptions,
    device: Device,
    /// `device` with autodiff, where each step's forward runs.
    ad: Device,
    pool: Pool,
    /// The LPIPS network of `cfg.mask_loss`, on `ad`, and the views' fill crops it compares.
    perceptual: Option<LpipsTensors>,
    fill_targets: Vec<(u32, PerceptualTarget)>,
    model: NerfModel,
    adam: AdamState,
    resident: Option<ResidentParams>,
    rng: Pcg64,
    proposals: ProposalUpdates,
    guard: DivergenceGuard,
    curve: Curve,
    /// Wall time of the applied steps' phases: sample and forward, backward, optimiser.
    times: [Duration; 3],
    timed_steps: u64,
    steps_done: u64,
    start_step: u64,
    started: Instant,
}

impl<'a> NerfTrainer<'a> {
    /// The run's starting state: checks the views and the device, builds the architecture and
    /// initialises the model (or loads it from `opts.checkpoint` with `opts.resume`).
    pub fn new(
        input: &'a TrainInput,
        cfg: &'a NerfConfig,
        opts: &'a TrainOptions,
    ) -> Result<Self, NerfTrainError> {
        input.check_views()?;
        let device = opts.device.device.clone();
        crate::compute::check_device(&device).map_err(NerfError::from)?;
        let ad = device.clone().autodiff();
        let perceptual = mask_loss_network(cfg.mask_loss, opts.perceptual.as_deref(), "nerf", &ad)?;
        let drop_fills = perceptual.is_some() && cfg.mask_loss.drops_fills_from_photometric();
        let pool = Pool::new(input, drop_fills)?;
        let fill_targets = fill_targets(input, perceptual.as_ref(), cfg, &ad);
        if perceptual.is_some() {
            tracing::info!(
                mask_loss = cfg.mask_loss.name(),
                views_with_fills = fill_targets.len(),
                every = cfg.mask_lpips_every,
                "filled pixels trained through LPIPS"
            );
        }
        let num_images = input.views.len();
        let arch = Architecture::new(cfg, num_images)?;
        let (model, adam, start_step) = match opts.resume_path()? {
            Some(path) => {
                let ck = NerfCheckpoint::load(path)?;
                let same = ck.model.arch.specs == arch.specs;
                if !same || ck.model.num_images != num_images {
                    return Err(NerfTrainError::CheckpointMismatch {
                        path: path.to_path_buf(),
                        problem: format!(
                            "{} images and {} tensors there, {num_images} images and {} tensors \
                             here",
                            ck.model.num_images,
                            ck.model.arch.specs.len(),
                            arch.specs.len()
                        ),
                    });
                }
                tracing::info!(step = ck.model.steps, "resuming from {}", path.display());
                let step = ck.model.steps;
                let (mut model, mut adam) = (ck.model, ck.adam);
                // Schedules and Adam's ε follow the configuration given now (e.g. more steps);
                // the frame stays the one the field was trained in (the checkpoint's norm), so
                // its record keeps the `center` that made it.
                let trained_in = model.config.center;
                if trained_in != cfg.center {
                    tracing::warn!(
                        "nerf.center = {:?} ignored on resume: the checkpoint was trained centred \
                         on {trained_in:?}",
                        cfg.center
                    );
                }
                model.config = cfg.clone();
                model.config.center = trained_in;
                adam.eps = cfg.adam_eps;
                (model, adam, step)
            }
            None => {
                let poses: Vec<_> = input.views.iter().map(|v| v.cam_to_world).collect();
                let norm = SceneNorm::centred(&poses, cfg.center);
                let mut rng = Pcg64::seed_from_u64(cfg.seed);
                let params = arch.init(&mut rng, cfg.appearance_init_std);
                let adam = AdamState::zeros(&params, cfg.adam_eps);
                let model = NerfModel {
                    config: cfg.clone(),
                    arch: arch.clone(),
                    norm,
                    num_images,
                    steps: 0,
                    params,
                };
                (model, adam, 0)
            }
        };
        let rng = step_rng(cfg.seed, start_step);
        let curve = Curve::new(
            "train nerf",
            "training nerf",
            cfg.steps,
            start_step,
            opts.show_progress,
        );
        let resident = opts
            .device
            .is_gpu()
            .then(|| ResidentParams::upload(&model.params, &adam, &device));
        Ok(Self {
            input,
            cfg,
            opts,
            device,
            ad,
            pool,
            perceptual,
            fill_targets,
            model,
            adam,
            resident,
            rng,
            proposals: ProposalUpdates::default(),
            guard: DivergenceGuard::new(cfg.max_bad_steps, "nerf.lr"),
            curve,
            times: [Duration::ZERO; 3],
            timed_steps: 0,
            steps_done: start_step,
            start_step,
            started: Instant::now(),
        })
    }

    /// One optimisation step: draws a batch of rays, marches them, differentiates the loss
    /// and, when the loss and every gradient are finite, applies Adam to every tensor that
    /// received a gradient. `Ok(None)`: the step was skipped as non-finite.
    pub fn step(&mut self) -> Result<Option<StepStats>, NerfTrainError> {
        let cfg = self.cfg;
        let step = self.steps_done;
        let t0 = Instant::now();
        let update = self.proposals.due(step, cfg);
        let anneal = sampler::anneal(step, cfg.anneal_slope, cfg.anneal_steps);
        let r = cfg.rays_per_batch;
        let mut rays = Rays {
            origins: Vec::with_capacity(r),
            dirs: Vec::with_capacity(r),
            images: Some(Vec::with_capacity(r)),
        };
        let mut target = Vec::with_capacity(r * 3);
        for _ in 0..r {
            let (vi, p) = self.pool.pairs[self.rng.random_range(0..self.pool.pairs.len())];
            let view = &self.input.views[vi as usize];
            let w = view.camera.width;
            let (x, y) = (p % w, p / w);
            let (o, d) = self.model.norm.ray(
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
            target.extend_from_slice(self.pool.target(vi, p));
        }
        // Every `mask_lpips_every` steps one view's fill crop rides along, rendered whole at
        // the pooled resolution after the batch's rays.
        let crop = self.perceptual_crop_due(step);
        if let Some(k) = crop {
            let (vi, pt) = &self.fill_targets[k];
            let view = &self.input.views[*vi as usize];
            for (x, y) in pt.pooled_pixel_centres() {
                let (o, d) = self.model.norm.ray(&view.camera, &view.cam_to_world, x, y);
                rays.origins.push(o);
                rays.dirs.push(d);
                if let Some(images) = rays.images.as_mut() {
                    images.push(*vi);
                }
            }
        }
        let track = |i| update || !Architecture::is_proposal_param(i);
        let leaves = match &self.resident {
            Some(r) => FieldTensors::from_leaves(&self.model.arch, r.leaves(track)),
            None => FieldTensors::new(&self.model.arch, &self.model.params, &self.ad, track),
        };
        let marched = render::march(
            &self.model.arch,
            cfg,
            &leaves,
            &rays,
            anneal,
            Some(&mut self.rng),
            &self.ad,
        );
        let target = Tensor::<2>::from_data(TensorData::new(target, [r, 3]), &self.ad);
        let rgb = marched.rgb;
        let total_rays = rgb.dims()[0];
        let diff = rgb.clone().narrow(0, 0, r) - target;
        let mse = (diff.clone() * diff).mean();
        let mse_value = tensor_values(mse.clone().detach())[0];
        let mut loss = mse;
        if let (Some(k), Some(net)) = (crop, &self.perceptual) {
            let pt = &self.fill_targets[k].1;
            let (h, w) = pt.pooled_size();
            let pooled = rgb.narrow(0, r, total_rays - r).reshape([h, w, 3]);
            loss = loss + pt.loss_on_pooled(net, pooled) * cfg.mask_lpips.weight;
        }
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
        let (grads_finite, grad_values) = match &self.resident {
            Some(_) => {
                let probe = ResidentParams::non_finite_probe(&tensor_grads, &self.device);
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
        self.steps_done += 1;
        let step = self.steps_done;
        self.model.steps = step;
        let finite = loss_value.is_finite() && grads_finite;
        if !self.guard.admit(step, finite, loss_value)? {
            return Ok(None);
        }
        let lr = learning_rate(cfg, step);
        if let Some(r) = self.resident.as_mut() {
            for (i, g) in tensor_grads.into_iter().enumerate() {
                if let Some(g) = g {
                    r.step(i, g, lr, self.adam.eps);
                }
            }
        }
        for (i, g) in grad_values.iter().enumerate() {
            if let Some(g) = g {
                self.adam.step_tensor(i, &mut self.model.params[i], g, lr);
            }
        }
        let t3 = Instant::now();
        self.times[0] += t1 - t0;
        self.times[1] += t2 - t1;
        self.times[2] += t3 - t2;
        self.timed_steps += 1;
        Ok(Some(StepStats {
            loss: loss_value,
            psnr: psnr_from_mse(mse_value as f64) as f32,
        }))
    }

    /// Which fill crop (index into `fill_targets`) the step after `step` steps renders, if any.
    fn perceptual_crop_due(&mut self, step: u64) -> Option<usize> {
        let every = self.cfg.mask_lpips_every;
        if self.perceptual.is_none() || self.fill_targets.is_empty() || every == 0 {
            return None;
        }
        step.is_multiple_of(every)
            .then(|| self.rng.random_range(0..self.fill_targets.len()))
    }

    /// Steps until the configured count (or the time limit), logging and writing checkpoints
    /// as configured; then the result.
    pub fn run(mut self) -> Result<NerfTrained, NerfTrainError> {
        let cfg = self.cfg;
        while self.steps_done < cfg.steps {
            if time_limit_reached(self.started, cfg.time_limit_s, self.steps_done) {
                break;
            }
            let Some(stats) = self.step()? else {
                continue;
            };
            self.curve.record(self.steps_done, stats, None);
            if cfg.checkpoint_every > 0 && self.steps_done.is_multiple_of(cfg.checkpoint_every) {
                self.sync_host();
                self.save_checkpoint()?;
            }
        }
        self.finish()
    }

    /// Ends the run where it is: the host copy brought up to date, the final checkpoint.
    pub fn finish(mut self) -> Result<NerfTrained, NerfTrainError> {
        self.sync_host();
        self.save_checkpoint()?;
        self.curve.finish(None);
        let per = |d: Duration| d.as_secs_f64() / self.timed_steps.max(1) as f64;
        let step_times = StepTimes {
            sample_and_forward: per(self.times[0]),
            backward: per(self.times[1]),
            optimizer: per(self.times[2]),
        };
        Ok(NerfTrained {
            model: self.model,
            steps_done: self.steps_done,
            resumed_from: (self.start_step > 0).then_some(self.start_step),
            skipped_steps: self.guard.skipped,
            seconds: self.started.elapsed().as_secs_f64(),
            history: self.curve.history,
            step_times,
        })
    }

    /// Steps taken so far (with those of the checkpoint resumed from).
    pub fn steps_done(&self) -> u64 {
        self.steps_done
    }

    /// Brings the host copy up to the device's state (GPU runs; nothing to do on the CPU).
    fn sync_host(&mut self) {
        if let Some(r) = &self.resident {
            r.download(&mut self.model.params, &mut self.adam);
        }
    }

    /// Writes the host copy as a checkpoint, if the run writes checkpoints.
    fn save_checkpoint(&self) -> Result<(), NerfTrainError> {
        if let Some(path) = &self.opts.checkpoint {
            NerfCheckpoint {
                model: self.model.clone(),
                adam: self.adam.clone(),
            }
            .save(path)?;
        }
        Ok(())
    }
}

/// The views with fills, each with its crop and the fill's LPIPS features (none without a
/// network).
fn fill_targets(
    input: &TrainInput,
    net: Option<&LpipsTensors>,
    cfg: &NerfConfig,
    ad: &Device,
) -> Vec<(u32, PerceptualTarget)> {
    let Some(net) = net else {
        return Vec::new();
    };
    input
        .views
        .iter()
        .enumerate()
        .filter_map(|(vi, view)| {
            let filled = view.filled.as_ref()?;
            let (w, h) = view.image.dimensions();
            let image = Tensor::<3>::from_data(
                TensorData::new(view.image.as_raw().clone(), [h as usize, w as usize, 3]),
                ad,
            );
            PerceptualTarget::new(net, &image, filled, &cfg.mask_lpips).map(|t| (vi as u32, t))
        })
        .collect()
}
