//! Metrics and the evaluation protocol.
//!
//! `metrics` holds the per-image measures (PSNR, SSIM as scikit-image computes it, their bbox and
//! masked variants, mask IoU); the protocol that walks test views and aggregates them builds on it.

pub mod metrics;

pub use metrics::{MetricError, mask_iou, psnr, psnr_in_box, psnr_masked, ssim, ssim_in_box};
