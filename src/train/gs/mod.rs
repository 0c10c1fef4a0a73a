//! The Gaussian splat trainer.
//!
//! [`train_gs`] builds a [`GsTrainer`] and runs it. Each step picks a training view, renders
//! it through the rasteriser's burn op, scores it with the photometric loss op and runs burn
//! autodiff through both hand-written backwards (`step`), then Adam with per-group learning
//! rates (the means' decays to 0.01×, `trainer::group_learning_rates`); after it,
//! densification (`densify`) as the refinement schedule (`schedule`) plans, and checkpoints
//! (`checkpoint`). The shared guard skips non-finite steps and stops a run that keeps
//! producing them.
//!
//! On a GPU (`--features gpu`, `TrainOptions::device`) the same loop keeps the parameter groups,
//! Adam's moments and the densification statistics on the device
//! (`step::resident_loss_and_gradients`, `densify::DeviceStats`) and brings them to the host only
//! for densification, checkpoints and the result; a step that fails there saves the last host
//! copy and says what did not fit.
//!
//! - `config`: the `[gs]` section; `init`: the scene scale and the initial splats;
//! - `trainer`: the loop ([`GsTrainer`]: `step`, `refine`, `run`);
//! - `step`: one step's forward and backward; `loss`, `loss_op`, `loss_gpu`: the photometric
//!   loss (CPU reference, burn op, CubeCL kernels);
//! - `schedule`, `densify`: when and how the splat set is refined;
//! - `checkpoint`: the resumable training state;
//! - `render`: a trained splat set's images ([`SplatRenderer`]).

pub mod checkpoint;
pub mod config;
pub mod densify;
pub mod init;
pub mod loss;
#[cfg(feature = "gpu")]
pub mod loss_gpu;
pub mod loss_op;
pub mod render;
pub mod schedule;
pub mod step;
pub mod trainer;

use std::path::PathBuf;

use crate::compute::UnsupportedDevice;
use crate::field::gs::raster::RasterError;
use crate::field::gs::splats::Splats;
use crate::train::{Diverged, InputError, NoCheckpoint, StepLog, TrainInput, TrainOptions};
use checkpoint::CheckpointError;
pub use config::{GsConfig, SceneScaleMode};
pub use render::{SplatRenderer, render_image};
use schedule::Schedule;
pub use trainer::GsTrainer;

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
    /// Views whose fill the LPIPS term of `gs.mask_loss` trained (0 with `l1`).
    pub perceptual_views: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("view {view}: {source}")]
    Camera { view: String, source: RasterError },
    #[error(transparent)]
    Diverged(#[from] Diverged),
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
    #[error(transparent)]
    NoCheckpoint(#[from] NoCheckpoint),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Device(#[from] UnsupportedDevice),
    #[error(transparent)]
    NoPerceptualNetwork(#[from] crate::eval::lpips_loss::NoPerceptualNetwork),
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

/// Trains a Gaussian splat model on `input.views`.
pub fn train_gs(
    input: &TrainInput,
    cfg: &GsConfig,
    opts: &TrainOptions,
) -> Result<Trained, TrainError> {
    GsTrainer::new(input, cfg, opts)?.run()
}
