//! The `Matcher` trait: point correspondences between two images, the input of HoMM's
//! homography estimation.
//!
//! Coordinates are continuous pixels of the full-resolution images given (pixel centres at
//! integer + 0.5), whatever resolution an implementation works at internally, so
//! `geometry::estimate_homography` can consume them directly.

use std::path::PathBuf;

use crate::image::RgbImage;

/// One correspondence: `a` in the first image, `b` in the second, `score` higher = more reliable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    pub a: [f32; 2],
    pub b: [f32; 2],
    pub score: f32,
}

#[derive(Debug, thiserror::Error)]
pub enum MatcherError {
    #[error("matcher weights not found at {path}: {hint}")]
    WeightsMissing { path: PathBuf, hint: String },
    #[error("cannot read matcher weights {path}: {message}")]
    BadWeights { path: PathBuf, message: String },
    #[error("image too small for matching: {width}×{height} (at least {min}×{min} needed)")]
    ImageTooSmall { width: u32, height: u32, min: u32 },
    #[error("matcher failed: {0}")]
    Inference(String),
}

pub trait Matcher: Send + Sync {
    /// A short name for logs and run reports.
    fn name(&self) -> &str;
    /// Correspondences from `a` to `b`, best first is not required.
    fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError>;
}
