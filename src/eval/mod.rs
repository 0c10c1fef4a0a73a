//! Metrics and the evaluation protocol.
//!
//! `metrics` holds the per-image measures (PSNR, SSIM as scikit-image computes it, their bbox and
//! masked variants, mask IoU). `lpips` and `inception` are the two perceptual networks (burn, on
//! the flex CPU device), with their weights read by `pickle` (no Python at run time); `fid` turns
//! Inception features into FID and KID; `protocol` walks test views and aggregates everything
//! (full image and mask bbox) for `homer eval`, `homer train` and `homer demo`.

pub mod fid;
pub mod inception;
pub mod lpips;
pub mod lpips_loss;
pub mod lpips_tensors;
pub mod metrics;
pub mod nn;
pub mod pickle;
pub mod protocol;
#[cfg(test)]
mod reference_tests;

pub use metrics::{MetricError, mask_iou, psnr, psnr_in_box, psnr_masked, ssim, ssim_in_box};
pub use nn::{ModelError, SETUP_HINT};
pub use protocol::{
    EvalConfig, EvalScores, PerceptualModels, ScoreError, SetScore, ViewPair, ViewScores, Want,
    score_render_files, score_views,
};
