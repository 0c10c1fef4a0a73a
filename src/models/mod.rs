//! Learned (and built-in stand-in) components behind small traits, so the pipeline stages never
//! know which implementation they run: matchers and segmenters (the inpainters are `inpaint`'s).
//! Which one a configuration asks for is decided by the factories in `pipeline::models`.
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
pub mod xfeat;
