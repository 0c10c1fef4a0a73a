//! A nerfacto-style hash-grid NeRF on burn (flex CPU backend + autodiff).
//!
//! - `hash`: instant-ngp's multiresolution hash encoding, CPU kernels (rayon);
//! - `op`: that encoding as a burn custom op with a hand-written backward (scatter-add);
//! - `field`: the density/colour MLPs and the proposal density fields, burn tensor code;
//! - `sampler`: pose normalisation, rays, L∞ contraction, lin-disp and PDF sampling (host);
//! - `volume`: volume rendering, interlevel and distortion losses, burn tensor code;
//! - `model`: the `OUT/model` file (header JSON + raw f32 tensors, versioned), also the
//!   checkpoint container;
//! - `render`: a trained model's image for any pinhole camera.
//!
//! The training loop (Adam, schedules, NaN/Inf guards, resumable checkpoints) is
//! `train::nerf`: the field knows nothing of training.
//!
//! Defaults are nerfacto's (`nerfstudio/models/nerfacto.py`); `configs/fast.toml` shrinks
//! tables, samples and rays for CPU runs. Departures, each for the CPU budget or simplicity:
//! the learning rate decays exponentially to `lr_final` over the run rather than over
//! nerfacto's fixed 200 000 steps; appearance codes start small (`appearance_init_std`); no
//! camera-pose optimisation; dense grid levels clamp corners at the border instead of wrapping.

pub mod field;
pub mod hash;
#[cfg(feature = "gpu")]
pub mod hash_gpu;
pub mod model;
pub mod op;
pub mod render;
pub mod sampler;
pub mod volume;

use serde::{Deserialize, Serialize};

use crate::eval::lpips_loss::{MaskLoss, MaskLpipsConfig};

/// Configuration section `[nerf]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NerfConfig {
    pub steps: u64,
    /// Stop early after this many seconds of training (0 = no limit).
    pub time_limit_s: f64,
    pub seed: u64,
    pub rays_per_batch: usize,
    /// What trains the filled pixels of a removal (`l1`: the batch's squared error, as
    /// everywhere; `lpips`, `l1+lpips`: see `eval::lpips_loss`): with LPIPS, every
    /// `mask_lpips_every` steps a view's fill crop is rendered whole, at the pooled resolution,
    /// and its LPIPS added to the step's loss. Left out of a model file at their defaults, so
    /// files written before they existed read and write back byte for byte.
    #[serde(skip_serializing_if = "MaskLoss::is_l1")]
    pub mask_loss: MaskLoss,
    #[serde(skip_serializing_if = "MaskLpipsConfig::is_default")]
    pub mask_lpips: MaskLpipsConfig,
    #[serde(skip_serializing_if = "is_default_lpips_every")]
    pub mask_lpips_every: u64,
    /// Rays rendered at once when rendering whole images.
    pub render_chunk: usize,
    /// Main hash grid.
    pub levels: usize,
    pub features_per_level: usize,
    pub log2_table: u32,
    pub base_res: u32,
    pub max_res: u32,
    pub hidden: usize,
    pub geo_features: usize,
    pub color_hidden: usize,
    pub appearance_dim: usize,
    /// Standard deviation of the initial per-image appearance codes. nerfacto's (torch's
    /// default) is 1; here 0.01, because with 1 the colour MLP keys on the codes' random
    /// directions early and the mean code that renders held-out views comes out grey
    /// (measured on a 64×48 test scene after 150 steps: 15.6 dB on a training view with the
    /// mean code, 20.9 dB with that view's own).
    pub appearance_init_std: f32,
    /// Proposal density fields: one per entry of `proposal_max_res`.
    pub proposal_levels: usize,
    pub proposal_log2_table: u32,
    pub proposal_max_res: Vec<u32>,
    pub proposal_hidden: usize,
    /// Samples per ray drawn for each proposal level, then for the field.
    pub proposal_samples: Vec<usize>,
    pub field_samples: usize,
    /// Where the normalised frame's origin goes (see [`sampler::Center`]). Left out of saved
    /// files at its default, so models and checkpoints of earlier versions keep their bytes.
    #[serde(skip_serializing_if = "is_default_center")]
    pub center: sampler::Center,
    pub near: f32,
    pub far: f32,
    pub histogram_padding: f32,
    pub anneal_slope: f32,
    pub anneal_steps: u64,
    pub proposal_warmup: u64,
    pub proposal_update_every: u64,
    pub interlevel_mult: f32,
    pub distortion_mult: f32,
    pub lr: f32,
    pub lr_final: f32,
    pub adam_eps: f32,
    /// Consecutive non-finite steps tolerated before the run stops.
    pub max_bad_steps: u32,
    /// Write a checkpoint every this many steps (0 = only at the end).
    pub checkpoint_every: u64,
}

const DEFAULT_LPIPS_EVERY: u64 = 4;

fn is_default_center(center: &sampler::Center) -> bool {
    *center == sampler::Center::default()
}

fn is_default_lpips_every(every: &u64) -> bool {
    *every == DEFAULT_LPIPS_EVERY
}

impl Default for NerfConfig {
    fn default() -> Self {
        Self {
            steps: 5000,
            time_limit_s: 0.0,
            seed: 0,
            rays_per_batch: 4096,
            mask_loss: MaskLoss::L1,
            mask_lpips: MaskLpipsConfig::default(),
            mask_lpips_every: DEFAULT_LPIPS_EVERY,
            render_chunk: 4096,
            levels: 16,
            features_per_level: 2,
            log2_table: 19,
            base_res: 16,
            max_res: 2048,
            hidden: 64,
            geo_features: 15,
            color_hidden: 64,
            appearance_dim: 32,
            appearance_init_std: 0.01,
            proposal_levels: 5,
            proposal_log2_table: 17,
            proposal_max_res: vec![128, 256],
            proposal_hidden: 16,
            proposal_samples: vec![256, 96],
            field_samples: 48,
            center: sampler::Center::Poses,
            near: 0.05,
            far: 1000.0,
            histogram_padding: 0.01,
            anneal_slope: 10.0,
            anneal_steps: 1000,
            proposal_warmup: 5000,
            proposal_update_every: 5,
            interlevel_mult: 1.0,
            distortion_mult: 0.002,
            lr: 1e-2,
            lr_final: 1e-4,
            adam_eps: 1e-15,
            max_bad_steps: 20,
            checkpoint_every: 1000,
        }
    }
}

impl NerfConfig {
    pub fn validate(&self) -> Result<(), NerfError> {
        let bad = |m: String| Err(NerfError::Config(m));
        if self.proposal_samples.len() != self.proposal_max_res.len() {
            return bad(format!(
                "nerf.proposal_samples has {} entries but nerf.proposal_max_res {}: one each per \
                 proposal field",
                self.proposal_samples.len(),
                self.proposal_max_res.len()
            ));
        }
        if self.rays_per_batch == 0 || self.render_chunk == 0 || self.field_samples == 0 {
            return bad(
                "nerf.rays_per_batch, render_chunk and field_samples must be positive".into(),
            );
        }
        if self.proposal_samples.contains(&0) {
            return bad("nerf.proposal_samples must be positive".into());
        }
        if !(self.near > 0.0 && self.far > self.near) {
            return bad(format!(
                "nerf.near ({}) and far ({}) need 0 < near < far",
                self.near, self.far
            ));
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum NerfError {
    #[error("invalid NeRF configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Grid(#[from] hash::GridError),
    #[error(
        "view {view}: camera model {model} is not supported by the NeRF (pinhole cameras only; \
         undistort the images first)"
    )]
    CameraModel { view: String, model: String },
    #[error(transparent)]
    Device(#[from] crate::compute::UnsupportedDevice),
}
