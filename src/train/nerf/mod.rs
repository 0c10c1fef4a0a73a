//! The NeRF trainer: trains the field of `field::nerf` from posed views held in memory (the
//! same `TrainInput` the splat trainer takes, so `homer train --prompts` hands over the
//! inpainted views alike). [`train_nerf`] builds a [`NerfTrainer`] and runs it.
//!
//! Each step: `rays_per_batch` random pixels over all training views (`pool`; ignored pixels
//! never drawn), marched through the proposal samplers and the field (`render::march`) on
//! burn's autodiff device; loss = RGB MSE + `interlevel_mult` · interlevel +
//! `distortion_mult` · distortion; burn autodiff (the hash grids' backward is the custom op's);
//! Adam (eps 1e−15) on every tensor that received a gradient, with one learning rate decaying
//! exponentially from `lr` to `lr_final` over the run (`schedule`; on a GPU the parameters,
//! moments and update stay on the device, `train::resident`). The proposal fields get
//! gradients only on nerfacto's update steps (an interval rising from 1 to 5 over the
//! warm-up), otherwise they run as constants, which also skips their backward. The shared
//! guard skips a non-finite step and stops a run that keeps producing them. Checkpoints
//! (`checkpoint`: parameters, Adam moments, step) are written atomically and a resumed run
//! continues from the step saved.

pub mod checkpoint;
pub mod pool;
pub mod schedule;
pub mod trainer;

use std::path::PathBuf;

use serde::Serialize;

use crate::field::nerf::model::{ModelError, NerfModel};
use crate::field::nerf::{NerfConfig, NerfError};
use crate::train::{Diverged, InputError, NoCheckpoint, StepLog, TrainInput, TrainOptions};
pub use trainer::NerfTrainer;

#[derive(Debug, thiserror::Error)]
pub enum NerfTrainError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("no training pixels: every pixel of every training view is ignored")]
    NoPixels,
    #[error(transparent)]
    Diverged(#[from] Diverged),
    #[error(transparent)]
    NoCheckpoint(#[from] NoCheckpoint),
    #[error(
        "--resume: the checkpoint {path} was trained with another architecture or image count \
         ({problem}); train afresh or use its configuration"
    )]
    CheckpointMismatch { path: PathBuf, problem: String },
    #[error(transparent)]
    Nerf(#[from] NerfError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    NoPerceptualNetwork(#[from] crate::eval::lpips_loss::NoPerceptualNetwork),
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
    pub history: Vec<StepLog>,
    pub step_times: StepTimes,
}

/// Trains the NeRF on `input.views`.
pub fn train_nerf(
    input: &TrainInput,
    cfg: &NerfConfig,
    opts: &TrainOptions,
) -> Result<NerfTrained, NerfTrainError> {
    NerfTrainer::new(input, cfg, opts)?.run()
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
            filled: None,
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
            matches!(
                err,
                NerfTrainError::Diverged(Diverged {
                    step: 4,
                    count: 4,
                    ..
                })
            ),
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
        let err = train_nerf(&TrainInput::default(), &tiny(), &TrainOptions::default());
        assert!(
            matches!(err, Err(NerfTrainError::Input(InputError::NoViews))),
            "{err:?}"
        );
    }

    /// `nerf.mask_loss = lpips` takes the filled pixels out of the ray pool and trains them
    /// through the crop instead: the run steps, stays finite, and says which views had fills;
    /// without the network it is refused.
    #[test]
    fn the_lpips_mask_loss_trains_the_fill_through_its_crop() {
        use crate::eval::lpips::Lpips;
        use crate::eval::lpips_loss::MaskLoss;
        let cam = Camera::pinhole(1, 40, 36, 30.0, 30.0, 20.0, 18.0);
        let mut v = view(cam, 0.5);
        v.image = RgbImage::from_fn(40, 36, |x, y| {
            let s = if (x / 3 + y / 3) % 2 == 0 { 0.9 } else { 0.1 };
            ::image::Rgb([s, 0.4, 1.0 - s])
        });
        v.filled = Some(crate::image::Mask::from_fn(40, 36, |x, y| {
            (10..30).contains(&x) && (8..28).contains(&y)
        }));
        let input = TrainInput {
            views: vec![v],
            points: Vec::new(),
        };
        let full = super::pool::Pool::new(&input, false).unwrap();
        let outside = super::pool::Pool::new(&input, true).unwrap();
        assert_eq!(full.pairs.len() - outside.pairs.len(), 400);
        let cfg = NerfConfig {
            steps: 8,
            mask_loss: MaskLoss::Lpips,
            mask_lpips_every: 2,
            ..tiny()
        };
        let err = train_nerf(&input, &cfg, &TrainOptions::default()).unwrap_err();
        assert!(err.to_string().contains("nerf.mask_loss = lpips"), "{err}");
        let opts = TrainOptions {
            perceptual: Some(std::sync::Arc::new(Lpips::random_alex(7))),
            ..TrainOptions::default()
        };
        let trained = train_nerf(&input, &cfg, &opts).unwrap();
        assert_eq!(trained.model.steps, 8);
        assert!(trained.history.iter().all(|s| s.loss.is_finite()));
    }
}
