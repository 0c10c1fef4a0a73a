//! The splat training loop as a struct, after Brush's `SplatTrainer`: [`GsTrainer::new`] makes
//! the run's starting state (views as step targets, scene scale, schedule, splats and Adam
//! from the initialisation or a checkpoint), [`GsTrainer::step`] takes one optimisation step,
//! [`GsTrainer::refine`] densifies after it as the schedule plans, and [`GsTrainer::run`]
//! loops them with the step log and checkpoints. Splitting the loop so lets a caller (a bench,
//! a viewer) drive the steps itself; the order of the random draws and updates is the run's,
//! so a run is reproducible from its seed whichever way it is driven.
//!
//! On a GPU the splat groups and their Adam moments live on the device between steps
//! (`resident`, `device_stats`); the host copy (`splats`, `adam`, `densify`) is current as of
//! step `host_step`, refreshed where it is read: densification, checkpoints and the result.

use std::time::Instant;

use burn::tensor::Device;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::checkpoint::{self, Checkpoint};
use super::config::GsConfig;
use super::densify::{self, DensifyState, DeviceStats, RefineReport};
use super::init;
use super::schedule::Schedule;
use super::step::{self, LossTerms, StepOutput, StepTarget};
use super::{TrainError, Trained};
use crate::eval::lpips_loss::{PerceptualTarget, mask_loss_network, photometric_ignore};
use crate::eval::lpips_tensors::LpipsTensors;
use crate::field::gs::raster::RenderCamera;
use crate::field::gs::sh;
use crate::field::gs::splats::{Group, Splats};
use crate::train::adam::{self, AdamState};
use crate::train::guard::{DivergenceGuard, time_limit_reached};
use crate::train::log::{Curve, StepStats};
use crate::train::options::step_rng;
use crate::train::resident::ResidentParams;
use crate::train::{TrainInput, TrainOptions, TrainView};

/// A splat training run in progress.
pub struct GsTrainer<'a> {
    cfg: &'a GsConfig,
    opts: &'a TrainOptions,
    /// Where each step renders and differentiates (flex, or Cube with `--features gpu`).
    device: Device,
    views: Vec<StepTarget>,
    /// The LPIPS network of `cfg.mask_loss`, on the step's (autodiff) device.
    perceptual: Option<LpipsTensors>,
    scale: f32,
    schedule: Schedule,
    splats: Splats,
    adam: AdamState,
    densify: DensifyState,
    resident: Option<ResidentParams>,
    device_stats: Option<DeviceStats>,
    host_step: u64,
    rng: Pcg64,
    steps_done: u64,
    start_step: u64,
    init: String,
    guard: DivergenceGuard,
    curve: Curve,
    started: Instant,
}

/// One step's results: host gradients (CPU) or device-resident ones (GPU).
/// Both are boxed: they differ in size by hundreds of bytes (tensor handles are large).
enum StepResult {
    Host(Box<StepOutput>),
    Resident(Box<step::ResidentStep>),
}

impl<'a> GsTrainer<'a> {
    /// The run's starting state: checks the views, measures the scene, and initialises the
    /// splats (or loads them from `opts.checkpoint` with `opts.resume`).
    pub fn new(
        input: &TrainInput,
        cfg: &'a GsConfig,
        opts: &'a TrainOptions,
    ) -> Result<Self, TrainError> {
        input.check_views()?;
        let device = opts.device.device.clone();
        let perceptual = mask_loss_network(
            cfg.mask_loss,
            opts.perceptual.as_deref(),
            "gs",
            &device.clone().autodiff(),
        )?;
        let views: Vec<StepTarget> = input
            .views
            .iter()
            .map(|v| step_target(v, cfg, perceptual.as_ref(), &device.clone().autodiff()))
            .collect::<Result<_, TrainError>>()?;
        if perceptual.is_some() {
            let with = views.iter().filter(|v| v.perceptual.is_some()).count();
            tracing::info!(
                mask_loss = cfg.mask_loss.name(),
                views_with_fills = with,
                "filled pixels trained through LPIPS"
            );
        }
        let scale = init::run_scene_scale(input, cfg);
        let schedule = Schedule::new(cfg, cfg.steps);
        let (splats, adam, densify, start_step, init) = match opts.resume_path()? {
            Some(path) => {
                let ck = checkpoint::load(path)?;
                tracing::info!(
                    step = ck.step,
                    splats = ck.splats.len(),
                    "resuming from {}",
                    path.display()
                );
                if ck.planned_steps != cfg.steps {
                    let was = if ck.planned_steps == 0 {
                        "an unknown run length".to_string()
                    } else {
                        format!("{} steps", ck.planned_steps)
                    };
                    tracing::info!(
                        "the checkpoint was written for {was}; schedule recomputed for {}",
                        schedule.describe()
                    );
                }
                (
                    ck.splats,
                    ck.adam,
                    ck.densify,
                    ck.step,
                    "resumed from checkpoint".to_string(),
                )
            }
            None => {
                let mut rng = Pcg64::seed_from_u64(cfg.seed);
                let (s, how) = init::initial_splats(input, cfg, scale, &mut rng);
                tracing::info!(
                    splats = s.len(),
                    init = %how,
                    scene_scale = scale,
                    "initialised"
                );
                let adam = AdamState::zeros(&s.data, cfg.adam_eps);
                let densify = DensifyState::new(s.len());
                (s, adam, densify, 0, how)
            }
        };
        tracing::info!("schedule: {}", schedule.describe());
        let rng = step_rng(cfg.seed, start_step);
        let curve = Curve::new(
            "train gs",
            "training",
            cfg.steps,
            start_step,
            opts.show_progress,
        );
        let started = Instant::now();
        let resident = opts
            .device
            .is_gpu()
            .then(|| ResidentParams::upload(&splats.data, &adam, &device));
        let device_stats = resident
            .as_ref()
            .map(|_| DeviceStats::upload(&densify, &device));
        Ok(Self {
            cfg,
            opts,
            device,
            views,
            perceptual,
            scale,
            schedule,
            splats,
            adam,
            densify,
            resident,
            device_stats,
            host_step: start_step,
            rng,
            steps_done: start_step,
            start_step,
            init,
            guard: DivergenceGuard::new(cfg.max_bad_steps, "the learning rates"),
            curve,
            started,
        })
    }

    /// One optimisation step: draws a training view (and the background, when it is random),
    /// renders it, differentiates the loss and, when the loss and every gradient are finite,
    /// applies Adam and adds the step to the densification statistics. `Ok(None)`: the step
    /// was skipped as non-finite.
    pub fn step(&mut self) -> Result<Option<StepStats>, TrainError> {
        let cfg = self.cfg;
        let degree = self
            .schedule
            .sh_degree(self.steps_done, cfg.sh_degree.min(sh::MAX_DEGREE));
        let index = self.rng.random_range(0..self.views.len());
        let view = &self.views[index];
        let background = if cfg.random_background {
            [
                self.rng.random::<f32>(),
                self.rng.random::<f32>(),
                self.rng.random::<f32>(),
            ]
        } else {
            cfg.background
        };
        let lrs = group_learning_rates(cfg, self.scale, self.steps_done + 1);
        let (resident, splats, device) = (&self.resident, &self.splats, &self.device);
        let terms = LossTerms {
            ssim_lambda: cfg.ssim_lambda,
            perceptual: self
                .perceptual
                .as_ref()
                .map(|net| (net, cfg.mask_lpips.weight)),
            opacity_reg: cfg.opacity_reg,
            scale_reg: cfg.scale_reg,
        };
        // A GPU step that fails (out of device memory, a lost device) panics inside wgpu; the
        // host copy is saved for `--resume` and the error says what did not fit.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match resident {
            Some(params) => Ok(StepResult::Resident(Box::new(
                step::resident_loss_and_gradients(
                    params,
                    splats.len(),
                    view,
                    degree,
                    background,
                    terms,
                    device,
                ),
            ))),
            None => step::loss_and_gradients(splats, view, degree, background, terms, device)
                .map(|out| StepResult::Host(Box::new(out))),
        }));
        let result = match outcome {
            Ok(result) => result?,
            Err(panic) if self.opts.device.is_gpu() => {
                self.save_checkpoint(self.host_step)?;
                return Err(TrainError::DeviceStep {
                    step: self.steps_done + 1,
                    splats: self.splats.len(),
                    width: view.camera.width,
                    height: view.camera.height,
                    device: self.opts.device.description.clone(),
                    reason: panic_message(panic.as_ref()),
                    checkpoint: self
                        .opts
                        .checkpoint
                        .clone()
                        .map(|path| (path, self.host_step)),
                });
            }
            Err(panic) => std::panic::resume_unwind(panic),
        };
        let (loss, psnr, finite) = match &result {
            StepResult::Host(out) => (
                out.loss,
                out.psnr,
                out.loss.is_finite() && out.grads.all_finite(),
            ),
            StepResult::Resident(out) => (out.loss, out.psnr, out.finite),
        };
        self.steps_done += 1;
        if !self.guard.admit(self.steps_done, finite, loss)? {
            return Ok(None);
        }
        match result {
            StepResult::Host(out) => {
                let grads = out.grads;
                self.densify
                    .accumulate(&grads.mean2d_norm, &grads.visible, &grads.radius2d);
                self.adam.step(&mut self.splats.data, &grads.data, &lrs);
            }
            StepResult::Resident(out) => {
                let out = *out;
                self.device_stats
                    .as_mut()
                    .expect("a resident step has device statistics")
                    .accumulate(out.densify_probe);
                let params = self
                    .resident
                    .as_mut()
                    .expect("a resident step has resident parameters");
                for (i, grad) in out.grads.into_iter().enumerate() {
                    let grad = grad.unwrap_or_else(|| params.zeros_like(i));
                    params.step(i, grad, lrs[i], self.adam.eps);
                }
            }
        }
        Ok(Some(StepStats { loss, psnr }))
    }

    /// Runs what the schedule plans after the step just taken (grow and prune, reset the
    /// opacities), if anything. The edits are made on the host copy: on a GPU the device's
    /// state comes down first and goes back up after.
    pub fn refine(&mut self) -> Option<RefineReport> {
        let index = self.steps_done.saturating_sub(1);
        let edits = self.schedule.refines_after(index) || self.schedule.resets_after(index);
        if edits {
            self.sync_host();
        }
        let refined = densify::refine(
            index,
            &self.schedule,
            self.cfg,
            self.scale,
            &mut self.splats,
            &mut self.adam,
            &mut self.densify,
            &mut self.rng,
        );
        if let (Some(params), true) = (self.resident.as_mut(), edits) {
            *params = ResidentParams::upload(&self.splats.data, &self.adam, &self.device);
            self.device_stats = Some(DeviceStats::upload(&self.densify, &self.device));
        }
        if let Some(r) = refined {
            tracing::debug!(
                step = self.steps_done,
                cloned = r.cloned,
                split = r.split,
                pruned = r.pruned,
                splats = self.splats.len(),
                "refined"
            );
        }
        refined
    }

    /// Steps until the configured count (or the time limit), refining, logging and writing
    /// checkpoints as configured; then the result.
    pub fn run(mut self) -> Result<Trained, TrainError> {
        let cfg = self.cfg;
        while self.steps_done < cfg.steps {
            if time_limit_reached(self.started, cfg.time_limit_s, self.steps_done) {
                break;
            }
            let Some(stats) = self.step()? else {
                continue;
            };
            self.refine();
            self.curve
                .record(self.steps_done, stats, Some(self.splats.len()));
            if cfg.checkpoint_every > 0 && self.steps_done.is_multiple_of(cfg.checkpoint_every) {
                self.sync_host();
                self.save_checkpoint(self.steps_done)?;
            }
        }
        self.finish()
    }

    /// Ends the run where it is: the host copy brought up to date, the final checkpoint.
    pub fn finish(mut self) -> Result<Trained, TrainError> {
        self.sync_host();
        self.save_checkpoint(self.steps_done)?;
        self.curve.finish(Some(self.splats.len()));
        let degree = self.schedule.sh_degree(
            self.steps_done.max(1) - 1,
            self.cfg.sh_degree.min(sh::MAX_DEGREE),
        );
        let perceptual_views = self.views.iter().filter(|v| v.perceptual.is_some()).count();
        Ok(Trained {
            perceptual_views,
            splats: self.splats,
            sh_degree: degree,
            steps_done: self.steps_done,
            resumed_from: (self.start_step > 0).then_some(self.start_step),
            skipped_steps: self.guard.skipped,
            scene_scale: self.scale,
            init: self.init,
            seconds: self.started.elapsed().as_secs_f64(),
            history: self.curve.history,
            schedule: self.schedule,
        })
    }

    /// Steps taken so far (with those of the checkpoint resumed from).
    pub fn steps_done(&self) -> u64 {
        self.steps_done
    }

    /// The splats as of the last host refresh (every step on the CPU; see [`Self::finish`]).
    pub fn splats(&self) -> &Splats {
        &self.splats
    }

    /// Brings the host copy up to the device's state (GPU runs; nothing to do on the CPU).
    fn sync_host(&mut self) {
        if let Some(params) = &self.resident {
            params.download(&mut self.splats.data, &mut self.adam);
            if let Some(stats) = &self.device_stats {
                stats.download(&mut self.densify);
            }
            self.host_step = self.steps_done;
        }
    }

    /// Writes the host copy as the checkpoint of step `step`, if the run writes checkpoints.
    fn save_checkpoint(&self, step: u64) -> Result<(), TrainError> {
        if let Some(path) = &self.opts.checkpoint {
            checkpoint::save(
                &Checkpoint {
                    step,
                    planned_steps: self.cfg.steps,
                    splats: self.splats.clone(),
                    adam: self.adam.clone(),
                    densify: self.densify.clone(),
                },
                path,
            )?;
        }
        Ok(())
    }
}

/// A view as the step takes it; its camera must suit the rasteriser. With an LPIPS
/// `mask_loss`, its filled pixels get a perceptual target (and, for `lpips`, leave the
/// photometric loss).
fn step_target(
    view: &TrainView,
    cfg: &GsConfig,
    perceptual: Option<&LpipsTensors>,
    device: &Device,
) -> Result<StepTarget, TrainError> {
    let camera = RenderCamera::new(&view.camera, &view.cam_to_world).map_err(|source| {
        TrainError::Camera {
            view: view.name.clone(),
            source,
        }
    })?;
    view.check_sizes()?;
    let fills = view.filled.as_ref().filter(|_| perceptual.is_some());
    let dropped = fills.filter(|_| cfg.mask_loss.drops_fills_from_photometric());
    let ignore = photometric_ignore(view.ignore.as_ref(), dropped);
    let mut target = StepTarget::new(camera, view.image.as_raw().clone(), ignore, device);
    if let (Some(net), Some(filled)) = (perceptual, fills) {
        target.perceptual = PerceptualTarget::new(net, &target.image, filled, &cfg.mask_lpips);
    }
    Ok(target)
}

/// Each group's learning rate for the `step`-th update (the means' decays over the run).
fn group_learning_rates(cfg: &GsConfig, scale: f32, step: u64) -> [f32; 6] {
    let mut lrs = [0.0f32; 6];
    lrs[Group::Means.index()] =
        adam::exponential_lr(cfg.lr_means * scale, cfg.lr_means_final, step, cfg.steps);
    lrs[Group::LogScales.index()] = cfg.lr_scales;
    lrs[Group::Quats.index()] = cfg.lr_quats;
    lrs[Group::OpacityLogits.index()] = cfg.lr_opacities;
    lrs[Group::ShDc.index()] = cfg.lr_sh0;
    lrs[Group::ShRest.index()] = cfg.lr_shn;
    lrs
}

/// The text of a caught panic (wgpu reports device errors, out-of-memory included, by panicking).
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = panic.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = panic.downcast_ref::<String>() {
        s.clone()
    } else {
        "the device reported an error".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::Diverged;
    use crate::train::gs::train_gs;
    use crate::train::input::tests::view;
    use std::path::PathBuf;

    #[test]
    fn a_failed_device_step_names_what_did_not_fit_and_where_to_resume() {
        let panic = std::panic::catch_unwind(|| {
            panic!("Out of memory: could not allocate 1073741824 bytes");
        })
        .unwrap_err();
        let err = TrainError::DeviceStep {
            step: 4200,
            splats: 812_345,
            width: 1008,
            height: 567,
            device: "NVIDIA H100 (Vulkan)".into(),
            reason: panic_message(panic.as_ref()),
            checkpoint: Some((PathBuf::from("/out/checkpoint.bin"), 4000)),
        };
        let text = err.to_string();
        for part in [
            "step 4200 failed",
            "step 4000 is saved",
            "812345 splats",
            "1008×567",
            "could not allocate 1073741824 bytes",
            "/out/checkpoint.bin",
            "--resume",
        ] {
            assert!(text.contains(part), "{part:?} missing from {text:?}");
        }
    }

    #[test]
    fn persistent_non_finite_losses_stop_the_run() {
        let mut v = view(16, 12);
        v.image
            .pixels_mut()
            .for_each(|p| *p = ::image::Rgb([f32::NAN, 0.5, 0.5]));
        v.near_far = Some((1.0, 3.0));
        let input = TrainInput {
            views: vec![v],
            points: Vec::new(),
        };
        let cfg = GsConfig {
            steps: 50,
            init_random_count: 50,
            max_bad_steps: 3,
            checkpoint_every: 0,
            ..GsConfig::default()
        };
        let err = train_gs(&input, &cfg, &TrainOptions::default()).unwrap_err();
        assert!(
            matches!(
                err,
                TrainError::Diverged(Diverged {
                    step: 4,
                    count: 4,
                    ..
                })
            ),
            "{err}"
        );
        assert!(err.to_string().contains("non-finite"));
    }

    /// The three mask losses build the step target as their names say: `l1` as ever, `lpips`
    /// with the filled pixels out of the photometric loss and a crop around them, `l1+lpips`
    /// with the crop and the photometric loss everywhere; an LPIPS loss without the network is
    /// refused before any step.
    #[test]
    fn mask_losses_shape_the_step_targets() {
        use crate::eval::lpips::Lpips;
        use crate::eval::lpips_loss::MaskLoss;
        let mut v = view(48, 40);
        v.near_far = Some((1.0, 3.0));
        v.filled = Some(crate::image::Mask::from_fn(48, 40, |x, y| {
            (10..20).contains(&x) && (12..22).contains(&y)
        }));
        let lpips = Lpips::random_alex(2);
        let device = Device::flex().autodiff();
        let net = LpipsTensors::new(&lpips, &device);
        let filled_count =
            |t: &StepTarget| t.ignore.as_ref().map(|m| m.iter().filter(|i| **i).count());
        for (loss, ignored, cropped) in [
            (MaskLoss::L1, None, false),
            (MaskLoss::Lpips, Some(100), true),
            (MaskLoss::L1Lpips, None, true),
        ] {
            let cfg = GsConfig {
                mask_loss: loss,
                ..GsConfig::default()
            };
            let perceptual = loss.uses_lpips().then_some(&net);
            let t = step_target(&v, &cfg, perceptual, &device).unwrap();
            assert_eq!(filled_count(&t), ignored, "{loss:?}");
            assert_eq!(t.perceptual.is_some(), cropped, "{loss:?}");
        }
        let input = TrainInput {
            views: vec![v],
            points: Vec::new(),
        };
        let cfg = GsConfig {
            mask_loss: MaskLoss::Lpips,
            ..GsConfig::default()
        };
        let err = train_gs(&input, &cfg, &TrainOptions::default()).unwrap_err();
        assert!(err.to_string().contains("gs.mask_loss = lpips"), "{err}");
    }

    /// A few steps with the LPIPS term in the loss train and stay finite, and the term moves
    /// the render of the filled region towards its fill.
    #[test]
    fn training_with_the_lpips_term_runs() {
        use crate::eval::lpips::Lpips;
        use crate::eval::lpips_loss::MaskLoss;
        let mut v = view(48, 40);
        v.near_far = Some((1.0, 3.0));
        v.image.enumerate_pixels_mut().for_each(|(x, y, p)| {
            let stripe = if (x / 4 + y / 4) % 2 == 0 { 0.8 } else { 0.2 };
            *p = ::image::Rgb([stripe, 0.5, 1.0 - stripe]);
        });
        v.filled = Some(crate::image::Mask::from_fn(48, 40, |x, y| {
            (12..36).contains(&x) && (10..30).contains(&y)
        }));
        let input = TrainInput {
            views: vec![v],
            points: Vec::new(),
        };
        let cfg = GsConfig {
            steps: 30,
            init_random_count: 300,
            checkpoint_every: 0,
            mask_loss: MaskLoss::L1Lpips,
            ..GsConfig::default()
        };
        let opts = TrainOptions {
            perceptual: Some(std::sync::Arc::new(Lpips::random_alex(5))),
            ..TrainOptions::default()
        };
        let trained = train_gs(&input, &cfg, &opts).unwrap();
        assert_eq!(trained.steps_done, 30);
        assert_eq!(trained.skipped_steps, 0);
        let first = trained.history.first().unwrap().loss;
        let last = trained.history.last().unwrap().loss;
        assert!(last.is_finite() && last < first, "loss {first} → {last}");
    }
}
