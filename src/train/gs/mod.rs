//! Training a Gaussian splat model from posed views held in memory.
//!
//! The entry point, [`train_gs`], takes images, cameras, poses and optional ignore masks
//! directly (no files), so `homer train` can hand over views read from disk and the removal
//! pipeline its inpainted views alike. The loop: pick a training view, render through the
//! rasteriser's burn op, the photometric loss op, burn autodiff (both ops' backwards are
//! hand-written; see `step`), Adam with per-group learning rates (means decay to 0.01×),
//! densification, checkpoints. Non-finite losses or gradients skip the step with a warning;
//! too many in a row stop the run with an error rather than produce a garbage model.
//!
//! On a GPU (`--features gpu`, `TrainOptions::device`) the same loop keeps the parameter groups,
//! Adam's moments and the densification statistics on the device
//! (`step::resident_loss_and_gradients`, `densify::DeviceStats`) and brings them to the host only
//! for densification, checkpoints and the result; a step that fails there saves the last host
//! copy and says what did not fit.
//!
//! Defaults are gsplat's except the step count (7000 rather than 30 000: a CPU budget); the
//! refinement schedule is in absolute steps, and `configs/fast.toml` scales it down for short
//! runs (refine from step 100 to 60 % of the run every 50 steps, reset opacity never).

pub mod adam;
pub mod checkpoint;
pub mod densify;
pub mod loss;
#[cfg(feature = "gpu")]
pub mod loss_gpu;
pub mod loss_op;
pub mod render;
pub mod scene_input;
pub mod schedule;
pub mod step;

use std::path::PathBuf;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::compute::UnsupportedDevice;
use crate::field::gs::raster::{RasterError, RenderCamera};
use crate::field::gs::sh;
use crate::field::gs::splats::{self, Group, Splats};
use crate::field::nerf::resident::ResidentParams;
use crate::image::{Mask, RgbImage};
use crate::scene::{Camera, Pose};
use adam::Adam;
use checkpoint::{Checkpoint, CheckpointError};
use densify::{DensifyState, DeviceStats};
pub use render::{SplatRenderer, render_image};
use schedule::Schedule;
use step::{StepOutput, StepTarget};

/// Configuration section `[gs]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GsConfig {
    pub steps: u64,
    /// Where the initial splats come from: `auto` (the scene's sparse points, else points
    /// homer triangulates, see `points`), `sparse`, `triangulate`, `random`. The points are
    /// chosen when the training input is built ([`crate::points::resolve_points`]); training
    /// itself only tells points from none, and `random` ignores any it is given.
    pub init: crate::points::InitMode,
    /// Stop early after this many seconds of training (0 = no limit).
    pub time_limit_s: f64,
    pub seed: u64,
    pub sh_degree: u32,
    /// A new SH band is switched on every this many steps (of the reference schedule).
    pub sh_degree_interval: u64,
    pub ssim_lambda: f32,
    /// Means' learning rate, multiplied by the scene scale; decays to `lr_means_final` × itself.
    pub lr_means: f32,
    pub lr_means_final: f32,
    pub lr_scales: f32,
    pub lr_quats: f32,
    pub lr_opacities: f32,
    pub lr_sh0: f32,
    pub lr_shn: f32,
    pub adam_eps: f32,
    /// The run length `refine_*`, `reset_every` and `sh_degree_interval` are written for; a
    /// run of `steps` steps scales them by `steps / schedule_steps` (gsplat's `steps_scaler`).
    /// 0 takes them as absolute step counts. See `schedule`.
    pub schedule_steps: u64,
    /// The intervals (`refine_every`, `reset_every`, `sh_degree_interval`) scale with the run
    /// down to this fraction of their reference and no further (see `schedule`).
    pub min_interval_scale: f32,
    pub refine_start: u64,
    pub refine_stop: u64,
    pub refine_every: u64,
    /// Opacity reset period (0 = never).
    pub reset_every: u64,
    /// No refinement and no opacity reset in the last this many steps of a run (absolute,
    /// not scaled: recovering from a reset takes a number of steps, not a fraction of a run).
    pub recovery_steps: u64,
    pub grow_grad2d: f32,
    /// Splats larger than this × scene scale are split rather than cloned.
    pub grow_scale3d: f32,
    pub prune_opacity: f32,
    /// Splats larger than this × scene scale are pruned (after the first opacity reset); 0 turns
    /// this off, the default: gsplat's 0.1 pruned fern's background at every refinement after
    /// the reset at step 3000 and its training PSNR fell from 28.4 to 22.4 dB by step 4100,
    /// where without it it rose to 27.8 dB by 3300 (held-out 26.40 dB at 3400).
    pub prune_scale3d: f32,
    /// Splats whose projected radius exceeded this fraction of the larger image side in any
    /// view since the last refinement are pruned (gsplat's `prune_scale2d`); 0 turns it off.
    pub prune_scale2d: f32,
    /// How the scene scale (means' learning rate, grow/prune size thresholds) is measured:
    /// `cameras` = 1.1 × camera spread (gsplat), `depth` = also at least the views' median
    /// scene depth (forward-facing captures, whose depth dwarfs the camera spread).
    pub scene_scale: SceneScaleMode,
    pub max_splats: usize,
    pub init_opacity: f32,
    /// Splats sampled in the training frustums when the scene has no sparse points.
    pub init_random_count: usize,
    /// Depth range of the random initialisation, as fractions of the scene scale, used when a
    /// view has no near/far bounds.
    pub init_depth: [f32; 2],
    /// Starting from points, also start random splats (as `init_random_count` does, in
    /// proportion) along the rays of image cells of this many pixels that no point projects
    /// into: sparse points cover the textured parts of a capture, and a bare table or wall with
    /// no point on it otherwise has no splat to grow from. 0 turns it off.
    pub init_fill_cell_px: u32,
    /// A random background colour each step (penalises transparency), else `background`.
    pub random_background: bool,
    pub background: [f32; 3],
    /// Consecutive non-finite steps tolerated before the run stops.
    pub max_bad_steps: u32,
    /// Write a checkpoint every this many steps (0 = only at the end).
    pub checkpoint_every: u64,
}

impl Default for GsConfig {
    fn default() -> Self {
        Self {
            steps: 7000,
            init: crate::points::InitMode::Auto,
            time_limit_s: 0.0,
            seed: 0,
            sh_degree: 3,
            sh_degree_interval: 1000,
            ssim_lambda: 0.2,
            lr_means: 1.6e-4,
            lr_means_final: 0.01,
            lr_scales: 5e-3,
            lr_quats: 1e-3,
            lr_opacities: 5e-2,
            lr_sh0: 2.5e-3,
            lr_shn: 2.5e-3 / 20.0,
            adam_eps: 1e-15,
            schedule_steps: 30_000,
            min_interval_scale: 0.25,
            refine_start: 500,
            refine_stop: 15_000,
            refine_every: 100,
            reset_every: 3000,
            recovery_steps: 500,
            grow_grad2d: 2e-4,
            grow_scale3d: 0.01,
            prune_opacity: 0.005,
            prune_scale3d: 0.0,
            prune_scale2d: 0.0,
            scene_scale: SceneScaleMode::Cameras,
            max_splats: 400_000,
            init_opacity: 0.1,
            init_random_count: 20_000,
            init_depth: [0.05, 1.5],
            init_fill_cell_px: 16,
            random_background: false,
            background: [0.0, 0.0, 0.0],
            max_bad_steps: 20,
            checkpoint_every: 1000,
        }
    }
}

/// See [`GsConfig::scene_scale`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneScaleMode {
    Cameras,
    Depth,
}

/// One posed image to train on (or to evaluate against).
#[derive(Clone, Debug)]
pub struct TrainView {
    pub name: String,
    pub image: RgbImage,
    pub camera: Camera,
    pub cam_to_world: Pose,
    /// Pixels to ignore (set = ignored), e.g. the removed objects' masks.
    pub ignore: Option<Mask>,
    pub near_far: Option<(f64, f64)>,
}

/// Views plus the scene's sparse points (position, RGB in [0, 1]), possibly none.
#[derive(Clone, Debug, Default)]
pub struct TrainInput {
    pub views: Vec<TrainView>,
    pub points: Vec<([f32; 3], [f32; 3])>,
}

impl TrainInput {
    /// Swaps in replacement images (e.g. `homer remove`'s inpainted views, `Removal::fill.images`,
    /// in the same view order), keeping cameras and poses; every size must match its camera.
    pub fn replace_images(&mut self, images: Vec<RgbImage>) -> Result<(), TrainError> {
        if images.len() != self.views.len() {
            return Err(TrainError::ImageCount {
                views: self.views.len(),
                images: images.len(),
            });
        }
        for (view, image) in self.views.iter_mut().zip(images) {
            view.image = image;
            prepare(view)?;
        }
        Ok(())
    }
}

/// Run-level options that are not part of the model's configuration.
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// Where checkpoints go; `None` writes none.
    pub checkpoint: Option<PathBuf>,
    /// Continue from `checkpoint` (an error if it does not exist).
    pub resume: bool,
    pub show_progress: bool,
    /// Where each step's tensors live (flex, or the GPU with `--features gpu`).
    pub device: crate::compute::ComputeDevice,
}

/// A sample of the training curve.
#[derive(Clone, Debug, Serialize)]
pub struct StepLog {
    pub step: u64,
    pub loss: f32,
    pub psnr: f32,
    pub splats: usize,
}

/// The outcome of a run.
#[derive(Clone, Debug)]
pub struct Trained {
    pub splats: Splats,
    /// SH degree in use at the end.
    pub sh_degree: u32,
    pub steps_done: u64,
    pub resumed_from: Option<u64>,
    pub skipped_steps: u64,
    pub scene_scale: f32,
    /// How the splats were initialised (or "resumed from checkpoint").
    pub init: String,
    pub seconds: f64,
    pub history: Vec<StepLog>,
    /// The refinement schedule this run used (recomputed for the run's length on resume).
    pub schedule: Schedule,
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("no training views")]
    NoViews,
    #[error("{images} replacement images for {views} views")]
    ImageCount { views: usize, images: usize },
    #[error("view {view}: {source}")]
    Camera { view: String, source: RasterError },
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
         gradient; lower the learning rates or check the input images"
    )]
    Diverged { step: u64, count: u32 },
    #[error(transparent)]
    Placement(#[from] crate::compute::DeviceError),
    #[error(
        "step {step} failed on {device} with {splats} splats at {width}×{height}: {reason}; lower \
         gs.max_splats or the image size, or train with --device cpu{}",
        resume_hint(checkpoint)
    )]
    DeviceStep {
        step: u64,
        splats: usize,
        width: usize,
        height: usize,
        device: String,
        reason: String,
        /// Where the host copy was saved, and its step.
        checkpoint: Option<(PathBuf, u64)>,
    },
    #[error("--resume: no checkpoint at {0}")]
    NoCheckpoint(PathBuf),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Device(#[from] UnsupportedDevice),
}

fn resume_hint(checkpoint: &Option<(PathBuf, u64)>) -> String {
    match checkpoint {
        Some((path, step)) => format!(
            " (step {step} is saved in {}; --resume goes on from there)",
            path.display()
        ),
        None => String::new(),
    }
}

/// One step's results: host gradients (CPU) or device-resident ones (GPU).
/// Both are boxed: they differ in size by hundreds of bytes (tensor handles are large).
enum StepResult {
    Host(Box<StepOutput>),
    Resident(Box<step::ResidentStep>),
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

/// The splat Adam in the per-tensor form `ResidentParams` keeps (one tensor per group, all
/// updated together, so one step count).
fn nerf_adam(adam: &Adam) -> crate::field::nerf::model::AdamState {
    crate::field::nerf::model::AdamState {
        m: adam.m.to_vec(),
        v: adam.v.to_vec(),
        t: vec![adam.t; Group::ALL.len()],
    }
}

/// Refreshes the host copy of a device-resident splat set and its moments.
fn download_resident(params: &ResidentParams, splats: &mut Splats, adam: &mut Adam) {
    // The host moments are about to be overwritten: move them out rather than copy them.
    let mut state = crate::field::nerf::model::AdamState {
        m: adam.m.iter_mut().map(std::mem::take).collect(),
        v: adam.v.iter_mut().map(std::mem::take).collect(),
        t: vec![adam.t; Group::ALL.len()],
    };
    params.download(&mut splats.data, &mut state);
    for (i, (m, v)) in state.m.into_iter().zip(state.v).enumerate() {
        adam.m[i] = m;
        adam.v[i] = v;
    }
    adam.t = state.t[0];
}

fn download_stats(stats: &Option<DeviceStats>, densify: &mut DensifyState) {
    if let Some(stats) = stats {
        stats.download(densify);
    }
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

/// The scene scale gsplat uses: 1.1 × the largest distance of a camera centre from their mean.
pub fn scene_scale(views: &[TrainView]) -> f32 {
    let centers: Vec<[f64; 3]> = views
        .iter()
        .map(|v| {
            let c = v.cam_to_world.translation;
            [c.x, c.y, c.z]
        })
        .collect();
    let n = centers.len().max(1) as f64;
    let mean = [0, 1, 2].map(|k| centers.iter().map(|c| c[k]).sum::<f64>() / n);
    let max = centers
        .iter()
        .map(|c| {
            ((c[0] - mean[0]).powi(2) + (c[1] - mean[1]).powi(2) + (c[2] - mean[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    // A single camera (or all at one spot) has no extent: fall back to unit scale.
    if max > 1e-9 { (1.1 * max) as f32 } else { 1.0 }
}

/// A scene scale that also fits forward-facing captures: at least 1.1 × the median distance of
/// the scene's content from the camera centres' mean (from the sparse points when there are
/// any, else from each view's near/far bounds as √(near·far)), never below the camera-spread
/// scale. On LLFF-style captures the depth (tens to hundreds of units) dwarfs the camera
/// spread, and a camera-spread scale makes every grown splat "large" (split, never cloned) and
/// the means' learning rate too small to move far splats.
pub fn depth_aware_scene_scale(input: &TrainInput) -> f32 {
    let cameras = scene_scale(&input.views);
    let n = input.views.len().max(1) as f64;
    let mean = input
        .views
        .iter()
        .fold(nalgebra::Vector3::zeros(), |acc, v| {
            acc + v.cam_to_world.translation
        })
        / n;
    let mut depths: Vec<f64> = if input.points.is_empty() {
        input
            .views
            .iter()
            .filter_map(|v| v.near_far)
            .filter(|&(near, far)| near > 0.0 && far > near && far.is_finite())
            .map(|(near, far)| (near * far).sqrt())
            .collect()
    } else {
        input
            .points
            .iter()
            .map(|(p, _)| {
                let p = nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                (p - mean).norm()
            })
            .filter(|d| d.is_finite())
            .collect()
    };
    if depths.is_empty() {
        return cameras;
    }
    depths.sort_by(f64::total_cmp);
    let median = depths[depths.len() / 2];
    cameras.max((1.1 * median) as f32)
}

/// Random splats along the rays of random training pixels, coloured by those pixels; used when
/// the scene has no sparse points. Sampling in the frustums (rather than a cube around the
/// scene) puts every initial splat where some view can see and correct it.
fn random_frustum_init(
    input: &TrainInput,
    cfg: &GsConfig,
    scale: f32,
    rng: &mut impl Rng,
) -> Splats {
    let (points, colors) =
        frustum_samples(input, cfg, scale, cfg.init_random_count, rng, |_, _| true);
    splats::from_points(&points, &colors, cfg.init_opacity, rng)
}

/// `count` points along the rays of random training pixels for which `wanted(view, (x, y))`
/// holds (at random depths within the view's bounds), coloured by those pixels. Gives up after
/// 20 × `count` draws, so a predicate that holds almost nowhere yields fewer points.
fn frustum_samples(
    input: &TrainInput,
    cfg: &GsConfig,
    scale: f32,
    count: usize,
    rng: &mut impl Rng,
    wanted: impl Fn(usize, (u32, u32)) -> bool,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut points = Vec::with_capacity(count);
    let mut colors = Vec::with_capacity(count);
    let mut draws = 0usize;
    while points.len() < count && draws < count.saturating_mul(20) {
        draws += 1;
        let index = rng.random_range(0..input.views.len());
        let view = &input.views[index];
        let (w, h) = view.image.dimensions();
        let (u, v) = (
            rng.random_range(0.0..w as f64),
            rng.random_range(0.0..h as f64),
        );
        let pixel = ((u as u32).min(w - 1), (v as u32).min(h - 1));
        if !wanted(index, pixel) {
            continue;
        }
        let (near, far) = view.near_far.unwrap_or((
            (cfg.init_depth[0] * scale) as f64,
            (cfg.init_depth[1] * scale) as f64,
        ));
        let depth = rng.random_range(near..far.max(near + 1e-6));
        let dir = view.camera.unproject_pinhole(u, v);
        let p = view
            .cam_to_world
            .camera_to_world(&nalgebra::Point3::from(dir * depth));
        points.push([p.x as f32, p.y as f32, p.z as f32]);
        let px = view.image.get_pixel(pixel.0, pixel.1);
        colors.push([px[0], px[1], px[2]]);
    }
    (points, colors)
}

/// Per view, which `cell × cell` image cells at least one of `points` projects into (in front
/// of the camera), row-major; and the fraction of cells covered over all views.
fn point_coverage(input: &TrainInput, points: &[[f32; 3]], cell: u32) -> (Vec<Vec<bool>>, f64) {
    use rayon::prelude::*;
    let grids: Vec<Vec<bool>> = input
        .views
        .par_iter()
        .map(|view| {
            let (w, h) = view.image.dimensions();
            let (gw, gh) = (w.div_ceil(cell) as usize, h.div_ceil(cell) as usize);
            let mut grid = vec![false; gw * gh];
            for p in points {
                let world = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                let Some((u, v)) = view
                    .camera
                    .project_pinhole(&view.cam_to_world.world_to_camera(&world))
                else {
                    continue;
                };
                if u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64 {
                    grid[(v as u32 / cell) as usize * gw + (u as u32 / cell) as usize] = true;
                }
            }
            grid
        })
        .collect();
    let total: usize = grids.iter().map(Vec::len).sum();
    let covered: usize = grids.iter().map(|g| g.iter().filter(|&&c| c).count()).sum();
    (grids, covered as f64 / total.max(1) as f64)
}

fn initial_splats(
    input: &TrainInput,
    cfg: &GsConfig,
    scale: f32,
    rng: &mut impl Rng,
) -> (Splats, String) {
    if input.points.is_empty() || cfg.init == crate::points::InitMode::Random {
        return (
            random_frustum_init(input, cfg, scale, rng),
            "random in the training frustums".to_string(),
        );
    }
    let mut pts: Vec<&([f32; 3], [f32; 3])> = input.points.iter().collect();
    if pts.len() > cfg.max_splats {
        // Partial Fisher–Yates: a uniform subset under the cap.
        for i in 0..cfg.max_splats {
            let j = rng.random_range(i..pts.len());
            pts.swap(i, j);
        }
        pts.truncate(cfg.max_splats);
    }
    let mut positions: Vec<[f32; 3]> = pts.iter().map(|p| p.0).collect();
    let mut colors: Vec<[f32; 3]> = pts.iter().map(|p| p.1).collect();
    let mut how = "sparse points".to_string();
    if cfg.init_fill_cell_px > 0 {
        let cell = cfg.init_fill_cell_px;
        let (grids, covered) = point_coverage(input, &positions, cell);
        let want = ((1.0 - covered) * cfg.init_random_count as f64).round() as usize;
        let room = cfg.max_splats.saturating_sub(positions.len());
        let (fill, fill_colors) =
            frustum_samples(input, cfg, scale, want.min(room), rng, |view, (x, y)| {
                let gw = input.views[view].image.width().div_ceil(cell);
                !grids[view][((y / cell) * gw + x / cell) as usize]
            });
        how = format!(
            "{} sparse points (covering {:.1} % of the {cell}-px image cells) + {} random in \
             the uncovered cells",
            positions.len(),
            100.0 * covered,
            fill.len()
        );
        positions.extend(fill);
        colors.extend(fill_colors);
    }
    (
        splats::from_points(&positions, &colors, cfg.init_opacity, rng),
        how,
    )
}

fn prepare(view: &TrainView) -> Result<PreparedView, TrainError> {
    let camera = RenderCamera::new(&view.camera, &view.cam_to_world).map_err(|source| {
        TrainError::Camera {
            view: view.name.clone(),
            source,
        }
    })?;
    let (w, h) = view.image.dimensions();
    if (w, h) != (view.camera.width, view.camera.height) {
        return Err(TrainError::ImageSize {
            view: view.name.clone(),
            image_w: w,
            image_h: h,
            camera_w: view.camera.width,
            camera_h: view.camera.height,
        });
    }
    let ignore = match &view.ignore {
        None => None,
        Some(m) if m.dimensions() == (w, h) => Some(m.as_slice().to_vec()),
        Some(m) => {
            return Err(TrainError::MaskSize {
                view: view.name.clone(),
                mask_w: m.width(),
                mask_h: m.height(),
                image_w: w,
                image_h: h,
            });
        }
    };
    Ok(PreparedView {
        camera,
        target: view.image.as_raw().clone(),
        ignore,
    })
}

struct PreparedView {
    camera: RenderCamera,
    target: Vec<f32>,
    ignore: Option<Vec<bool>>,
}

/// Trains a Gaussian splat model on `input.views`.
pub fn train_gs(
    input: &TrainInput,
    cfg: &GsConfig,
    opts: &TrainOptions,
) -> Result<Trained, TrainError> {
    if input.views.is_empty() {
        return Err(TrainError::NoViews);
    }
    // Each step renders and differentiates on this device (flex, or Cube with `--features gpu`).
    let device = opts.device.device.clone();
    let views: Vec<StepTarget> = input
        .views
        .iter()
        .map(|v| {
            let p = prepare(v)?;
            Ok(StepTarget::new(
                p.camera,
                p.target,
                p.ignore,
                &device.clone().autodiff(),
            ))
        })
        .collect::<Result<_, TrainError>>()?;
    let scale = match cfg.scene_scale {
        SceneScaleMode::Cameras => scene_scale(&input.views),
        SceneScaleMode::Depth => depth_aware_scene_scale(input),
    };
    let schedule = Schedule::new(cfg, cfg.steps);
    let (mut splats, mut adam, mut densify, start_step, init) =
        match (&opts.checkpoint, opts.resume) {
            (Some(path), true) => {
                if !path.exists() {
                    return Err(TrainError::NoCheckpoint(path.clone()));
                }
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
            (None, true) => {
                return Err(TrainError::NoCheckpoint(PathBuf::from(
                    "(no checkpoint path given)",
                )));
            }
            _ => {
                let mut rng = rand_pcg::Pcg64::seed_from_u64(cfg.seed);
                let (s, how) = initial_splats(input, cfg, scale, &mut rng);
                tracing::info!(
                    splats = s.len(),
                    init = %how,
                    scene_scale = scale,
                    "initialised"
                );
                let n = s.len();
                (s, Adam::new(n, cfg.adam_eps), DensifyState::new(n), 0, how)
            }
        };
    tracing::info!("schedule: {}", schedule.describe());
    // A resumed run draws a different but reproducible random stream from the same seed.
    let mut rng =
        rand_pcg::Pcg64::seed_from_u64(cfg.seed.wrapping_add(start_step.wrapping_mul(0x9E37_79B9)));
    let bar = opts.show_progress.then(|| {
        let b = crate::progress::bar(cfg.steps, "train gs");
        b.set_position(start_step);
        b
    });
    let started = Instant::now();
    let mut history = Vec::new();
    let mut skipped = 0u64;
    let mut bad_run = 0u32;
    let mut step = start_step;
    let (mut ema_loss, mut ema_psnr) = (f32::NAN, f32::NAN);
    let save_checkpoint = |step: u64,
                           splats: &Splats,
                           adam: &Adam,
                           densify: &DensifyState|
     -> Result<(), TrainError> {
        if let Some(path) = &opts.checkpoint {
            checkpoint::save(
                &Checkpoint {
                    step,
                    planned_steps: cfg.steps,
                    splats: splats.clone(),
                    adam: adam.clone(),
                    densify: densify.clone(),
                },
                path,
            )?;
        }
        Ok(())
    };
    // On a GPU the splat groups and their Adam moments live on the device between steps; the
    // host copy (`splats`, `adam`) is current as of step `host_step`.
    let mut resident = opts
        .device
        .is_gpu()
        .then(|| ResidentParams::upload(&splats.data, &nerf_adam(&adam), &device));
    // With them, the densification statistics; the host's `densify` is current as of `host_step`.
    let mut device_stats = resident
        .as_ref()
        .map(|_| DeviceStats::upload(&densify, &device));
    let mut host_step = step;
    while step < cfg.steps {
        if cfg.time_limit_s > 0.0 && started.elapsed().as_secs_f64() > cfg.time_limit_s {
            tracing::warn!(
                step,
                "time limit of {} s reached; stopping early",
                cfg.time_limit_s
            );
            break;
        }
        let degree = schedule.sh_degree(step, cfg.sh_degree.min(sh::MAX_DEGREE));
        let view = &views[rng.random_range(0..views.len())];
        let background = if cfg.random_background {
            [
                rng.random::<f32>(),
                rng.random::<f32>(),
                rng.random::<f32>(),
            ]
        } else {
            cfg.background
        };
        let lrs = group_learning_rates(cfg, scale, step + 1);
        // A GPU step that fails (out of device memory, a lost device) panics inside wgpu; the
        // host copy is saved for `--resume` and the error says what did not fit.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match &resident {
            Some(params) => Ok(StepResult::Resident(Box::new(
                step::resident_loss_and_gradients(
                    params,
                    splats.len(),
                    view,
                    degree,
                    background,
                    cfg.ssim_lambda,
                    &device,
                ),
            ))),
            None => step::loss_and_gradients(
                &splats,
                view,
                degree,
                background,
                cfg.ssim_lambda,
                &device,
            )
            .map(|out| StepResult::Host(Box::new(out))),
        }));
        let result = match outcome {
            Ok(result) => result?,
            Err(panic) if opts.device.is_gpu() => {
                save_checkpoint(host_step, &splats, &adam, &densify)?;
                return Err(TrainError::DeviceStep {
                    step: step + 1,
                    splats: splats.len(),
                    width: view.camera.width,
                    height: view.camera.height,
                    device: opts.device.description.clone(),
                    reason: panic_message(panic.as_ref()),
                    checkpoint: opts.checkpoint.clone().map(|path| (path, host_step)),
                });
            }
            Err(panic) => std::panic::resume_unwind(panic),
        };
        let (loss_value, psnr, finite) = match &result {
            StepResult::Host(out) => (
                out.loss,
                out.psnr,
                out.loss.is_finite() && out.grads.all_finite(),
            ),
            StepResult::Resident(out) => (out.loss, out.psnr, out.finite),
        };
        step += 1;
        if !finite {
            skipped += 1;
            bad_run += 1;
            tracing::warn!(
                step,
                loss = loss_value,
                "non-finite loss or gradient: step skipped"
            );
            if bad_run > cfg.max_bad_steps {
                return Err(TrainError::Diverged {
                    step,
                    count: bad_run,
                });
            }
            continue;
        }
        bad_run = 0;
        match result {
            StepResult::Host(out) => {
                let grads = out.grads;
                densify.accumulate(&grads.mean2d_norm, &grads.visible, &grads.radius2d);
                adam.step(&mut splats.data, &grads.data, &lrs);
            }
            StepResult::Resident(out) => {
                let out = *out;
                device_stats
                    .as_mut()
                    .expect("a resident step has device statistics")
                    .accumulate(out.densify_probe);
                let params = resident
                    .as_mut()
                    .expect("a resident step has resident parameters");
                for (i, grad) in out.grads.into_iter().enumerate() {
                    let grad = grad.unwrap_or_else(|| params.zeros_like(i));
                    params.step(i, grad, lrs[i], adam.eps);
                }
            }
        }
        let edits_splats = schedule.refines_after(step - 1) || schedule.resets_after(step - 1);
        if let (Some(params), true) = (&resident, edits_splats) {
            download_resident(params, &mut splats, &mut adam);
            download_stats(&device_stats, &mut densify);
            host_step = step;
        }
        let refined = densify::refine(
            step - 1,
            &schedule,
            cfg,
            scale,
            &mut splats,
            &mut adam,
            &mut densify,
            &mut rng,
        );
        if let (Some(params), true) = (resident.as_mut(), edits_splats) {
            *params = ResidentParams::upload(&splats.data, &nerf_adam(&adam), &device);
            device_stats = Some(DeviceStats::upload(&densify, &device));
        }
        if let Some(r) = refined {
            tracing::debug!(
                step,
                cloned = r.cloned,
                split = r.split,
                pruned = r.pruned,
                splats = splats.len(),
                "refined"
            );
        }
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
                b.set_message(format!(
                    "loss {ema_loss:.4} psnr {ema_psnr:.2} splats {}",
                    splats.len()
                ));
            }
            if step.is_multiple_of(100) {
                // The bar is hidden off a terminal; the log is what batch runs show.
                tracing::info!(
                    step,
                    loss = ema_loss,
                    psnr = ema_psnr,
                    splats = splats.len(),
                    "training"
                );
            }
            history.push(StepLog {
                step,
                loss: ema_loss,
                psnr: ema_psnr,
                splats: splats.len(),
            });
        }
        if cfg.checkpoint_every > 0 && step.is_multiple_of(cfg.checkpoint_every) {
            if let Some(params) = &resident {
                download_resident(params, &mut splats, &mut adam);
                download_stats(&device_stats, &mut densify);
                host_step = step;
            }
            save_checkpoint(step, &splats, &adam, &densify)?;
        }
    }
    if let Some(params) = &resident {
        download_resident(params, &mut splats, &mut adam);
        download_stats(&device_stats, &mut densify);
    }
    save_checkpoint(step, &splats, &adam, &densify)?;
    if let Some(b) = &bar {
        b.finish_with_message(format!(
            "loss {ema_loss:.4} psnr {ema_psnr:.2} splats {}",
            splats.len()
        ));
    }
    let degree = schedule.sh_degree(step.max(1) - 1, cfg.sh_degree.min(sh::MAX_DEGREE));
    Ok(Trained {
        splats,
        sh_degree: degree,
        steps_done: step,
        resumed_from: (start_step > 0).then_some(start_step),
        skipped_steps: skipped,
        scene_scale: scale,
        init,
        seconds: started.elapsed().as_secs_f64(),
        history,
        schedule,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(w: u32, h: u32) -> TrainView {
        TrainView {
            name: "v.png".into(),
            image: RgbImage::new(w, h),
            camera: Camera::pinhole(1, w, h, 10.0, 10.0, w as f64 / 2.0, h as f64 / 2.0),
            cam_to_world: Pose::identity(),
            ignore: None,
            near_far: None,
        }
    }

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
    fn replacement_images_must_match_count_and_size() {
        let mut input = TrainInput {
            views: vec![view(8, 6), view(8, 6)],
            points: Vec::new(),
        };
        assert!(matches!(
            input.replace_images(vec![RgbImage::new(8, 6)]),
            Err(TrainError::ImageCount { .. })
        ));
        let err = input
            .replace_images(vec![RgbImage::new(8, 6), RgbImage::new(4, 4)])
            .unwrap_err()
            .to_string();
        assert!(err.contains("4×4") && err.contains("8×6"), "{err}");
        let mut white = RgbImage::new(8, 6);
        white.pixels_mut().for_each(|p| *p = ::image::Rgb([1.0; 3]));
        input.replace_images(vec![white.clone(), white]).unwrap();
        assert_eq!(input.views[1].image.get_pixel(3, 3)[0], 1.0);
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
            matches!(err, TrainError::Diverged { step: 4, count: 4 }),
            "{err}"
        );
        assert!(err.to_string().contains("non-finite"));
    }

    #[test]
    fn depth_aware_scale_follows_the_scene_depth_never_below_the_cameras() {
        let at = |x: f64, near_far| {
            let mut v = view(8, 6);
            v.cam_to_world.translation = nalgebra::Vector3::new(x, 0.0, 0.0);
            v.near_far = near_far;
            v
        };
        // Cameras 2 apart (camera scale 1.1), content ~40 away: the depth wins.
        let mut input = TrainInput {
            views: vec![at(-1.0, Some((10.0, 160.0))), at(1.0, Some((10.0, 160.0)))],
            points: Vec::new(),
        };
        assert!((depth_aware_scene_scale(&input) - 1.1 * 40.0).abs() < 1e-3);
        // Points, when there are any, decide instead of the bounds (median distance 5).
        input.points = [3.0f32, 5.0, 7.0]
            .iter()
            .map(|&z| ([0.0, 0.0, z], [0.5; 3]))
            .collect();
        assert!((depth_aware_scene_scale(&input) - 5.5).abs() < 1e-5);
        // Content closer than the camera spread: the camera scale stays.
        input.points = vec![([0.0, 0.0, 0.1], [0.5; 3])];
        assert!((depth_aware_scene_scale(&input) - 1.1).abs() < 1e-6);
        // Nothing to measure depth from: the camera scale.
        let bare = TrainInput {
            views: vec![at(-1.0, None), at(1.0, None)],
            points: Vec::new(),
        };
        assert!((depth_aware_scene_scale(&bare) - 1.1).abs() < 1e-6);
    }

    #[test]
    fn starting_from_points_fills_only_the_cells_no_point_covers() {
        // One 64×48 view looking down +z; points at depth 2 cover the left half of its image.
        let mut v = view(64, 48);
        v.camera = Camera::pinhole(1, 64, 48, 40.0, 40.0, 32.0, 24.0);
        v.near_far = Some((1.0, 3.0));
        let points: Vec<([f32; 3], [f32; 3])> = (0..32)
            .flat_map(|x| (0..48).map(move |y| (x, y)))
            .map(|(x, y)| {
                let (u, w) = (x as f64 + 0.5, y as f64 + 0.5);
                let d = v.camera.unproject_pinhole(u, w) * 2.0;
                ([d.x as f32, d.y as f32, d.z as f32], [0.5; 3])
            })
            .collect();
        let input = TrainInput {
            views: vec![v.clone()],
            points: points.clone(),
        };
        let cfg = GsConfig {
            init_random_count: 400,
            ..GsConfig::default()
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let (splats, how) = initial_splats(&input, &cfg, 1.0, &mut rng);
        let fill = splats.len() - points.len();
        // Half the cells are uncovered: half the random budget.
        assert_eq!(fill, 200, "{how}");
        assert!(
            how.contains("50.0 %") && how.contains("200 random"),
            "{how}"
        );
        for i in points.len()..splats.len() {
            let m = splats.mean(i);
            let p = nalgebra::Point3::new(m[0] as f64, m[1] as f64, m[2] as f64);
            let (u, _) = v.camera.project_pinhole(&p).unwrap();
            assert!(
                u >= 32.0 - 1e-3,
                "fill splat {i} projects to u = {u}, a covered cell"
            );
            assert!(
                (1.0..=3.0 + 1e-3).contains(&p.z),
                "depth {} outside near/far",
                p.z
            );
        }
        // Off: the points alone.
        let off = GsConfig {
            init_fill_cell_px: 0,
            ..cfg
        };
        let (splats, how) = initial_splats(&input, &off, 1.0, &mut rng);
        assert_eq!(
            (splats.len(), how.as_str()),
            (points.len(), "sparse points")
        );
    }

    #[test]
    fn scene_scale_follows_camera_spread() {
        let mut a = view(8, 6);
        let mut b = view(8, 6);
        a.cam_to_world.translation = nalgebra::Vector3::new(-1.0, 0.0, 0.0);
        b.cam_to_world.translation = nalgebra::Vector3::new(1.0, 0.0, 0.0);
        assert!((scene_scale(&[a, b]) - 1.1).abs() < 1e-6);
        assert_eq!(scene_scale(&[view(8, 6)]), 1.0);
    }
}
