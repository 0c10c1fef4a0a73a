//! Training a field from posed views held in memory: the contract both trainers share, and one
//! folder per trainer.
//!
//! - `input`: the views and sparse points trained on ([`TrainInput`], [`TrainView`]) and the
//!   checks every trainer makes of them; `scene_input` builds them from a scene;
//! - `options`: run-level options ([`TrainOptions`]: checkpoint, resume, device), the resume
//!   decision and the steps' random stream;
//! - `log`: the step log ([`StepLog`], the moving-average curve, bar and history);
//! - `guard`: the divergence guard ([`Diverged`]) and the time limit;
//! - `adam`: the one Adam state ([`AdamState`]) and its host update; `resident`: its
//!   device-resident form with the parameters, for GPU runs;
//! - `gs`: the Gaussian splat trainer (`gs::train_gs`, `gs::GsTrainer`);
//! - `nerf`: the NeRF trainer (`nerf::train_nerf`, `nerf::NerfTrainer`).
//!
//! A trainer is a struct built from the input, configuration and options, with a `step`
//! method (one optimisation step) and, for the splats, `refine` (densification after it); its
//! `run` loops them with the shared guard, log and checkpoints. The fields themselves (the
//! splat rasteriser and its op, the NeRF's encoding, MLPs and model file) are in `field/`,
//! which knows nothing of training: this module imports `field`, never the other way round.

pub mod adam;
pub mod gs;
pub mod guard;
pub mod input;
pub mod log;
pub mod nerf;
pub mod options;
pub mod resident;
pub mod scene_input;

pub use adam::AdamState;
pub use guard::Diverged;
pub use input::{InputError, TrainInput, TrainView};
pub use log::StepLog;
pub use options::{NoCheckpoint, TrainOptions};
