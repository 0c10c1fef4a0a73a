//! Learned (and built-in stand-in) components behind small traits, so the pipeline stages never
//! know which implementation they run: matchers, segmenters, inpainters.
//!
//! Each trait has a built-in implementation that needs no weights and, where an ONNX export is
//! supplied, one running it through ONNX Runtime (`onnx`).

pub mod loftr;
pub mod matcher;
pub mod matcher_builtin;
pub mod onnx;
/// Tiny ONNX graphs written by hand, for the model tests (no weights needed).
#[cfg(test)]
pub(crate) mod onnx_testing;
pub mod sam;
pub mod sam2;
pub mod segment_builtin;
pub mod segmenter;
pub mod select;
pub mod xfeat;

pub use select::{
    BuiltMatcher, BuiltSegmenter, ModelChoice, ModelError, build_matcher, build_points_matcher,
    build_segmenter,
};
