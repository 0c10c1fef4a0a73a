//! The splat trainer's configuration, section `[gs]` of the configuration file. Defaults are
//! gsplat's except the step count (7000 rather than 30 000: a CPU budget); the refinement
//! schedule is in absolute steps of a reference run (`schedule_steps`), and
//! `configs/fast.toml` scales it down for short runs (refine from step 100 to 60 % of the run
//! every 50 steps, reset opacity never).

use serde::{Deserialize, Serialize};

use crate::eval::lpips_loss::{MaskLoss, MaskLpipsConfig};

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
    /// What trains the filled pixels of a removal: `l1` (the photometric loss, as everywhere),
    /// `lpips` (LPIPS on a crop around them, the photometric loss only outside) or `l1+lpips`;
    /// see `eval::lpips_loss`. Needs the LPIPS weights (`eval.lpips_weights_dir`).
    pub mask_loss: MaskLoss,
    pub mask_lpips: MaskLpipsConfig,
    /// Weight of the mean opacity over all splats in the loss (3DGS-MCMC's `opacity_reg`,
    /// 0.01 there and here; 0 = off): splats that earn no opacity sink below `prune_opacity` and
    /// free their place under `max_splats`. On by default since both plain trainings and
    /// removals on fern and dtu_scan24 gained with it (docs/BENCHMARKS.md).
    pub opacity_reg: f32,
    /// Weight of the mean scale (world units) in the loss (3DGS-MCMC's `scale_reg`, 0.01; 0 = off).
    pub scale_reg: f32,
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
            mask_loss: MaskLoss::L1,
            opacity_reg: 0.01,
            scale_reg: 0.01,
            mask_lpips: MaskLpipsConfig::default(),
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
