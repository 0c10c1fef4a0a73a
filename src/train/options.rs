//! Run-level options both trainers take (where checkpoints go, whether to resume, the device)
//! and the two decisions every run makes from them the same way: which checkpoint it resumes
//! from, and the random stream its steps draw from. They are outside the `[gs]` / `[nerf]`
//! configuration because they describe a run, not a model: the same configuration resumed
//! or moved to another device trains the same model.

use std::path::{Path, PathBuf};

use rand::SeedableRng;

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
    /// The LPIPS network a `mask_loss` with LPIPS trains through (loaded by the caller, which
    /// knows where the weights are); `None` with such a loss is an error at the start.
    pub perceptual: Option<std::sync::Arc<crate::eval::lpips::Lpips>>,
}

/// `--resume` without a checkpoint to resume from.
#[derive(Debug, thiserror::Error)]
#[error("--resume: no checkpoint at {0}")]
pub struct NoCheckpoint(pub PathBuf);

impl TrainOptions {
    /// The checkpoint this run resumes from; `None` starts afresh.
    pub fn resume_path(&self) -> Result<Option<&Path>, NoCheckpoint> {
        match (&self.checkpoint, self.resume) {
            (Some(path), true) if path.exists() => Ok(Some(path)),
            (Some(path), true) => Err(NoCheckpoint(path.clone())),
            (None, true) => Err(NoCheckpoint(PathBuf::from("(no checkpoint path given)"))),
            _ => Ok(None),
        }
    }
}

/// The random stream of the steps of a run that starts at `start_step` (views, pixels,
/// backgrounds, densification draws). A resumed run draws a different but reproducible stream
/// from the same seed; a fresh one's initialisation draws from `seed` itself.
pub fn step_rng(seed: u64, start_step: u64) -> rand_pcg::Pcg64 {
    rand_pcg::Pcg64::seed_from_u64(seed.wrapping_add(start_step.wrapping_mul(0x9E37_79B9)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resuming_needs_a_checkpoint_that_exists() {
        let fresh = TrainOptions::default();
        assert!(fresh.resume_path().unwrap().is_none());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("checkpoint.bin");
        let mut opts = TrainOptions {
            checkpoint: Some(path.clone()),
            resume: true,
            ..TrainOptions::default()
        };
        let err = opts.resume_path().unwrap_err().to_string();
        assert!(err.contains("checkpoint.bin"), "{err}");
        std::fs::write(&path, b"").unwrap();
        assert_eq!(opts.resume_path().unwrap(), Some(path.as_path()));
        opts.checkpoint = None;
        let err = opts.resume_path().unwrap_err().to_string();
        assert!(err.contains("no checkpoint path given"), "{err}");
    }
}
