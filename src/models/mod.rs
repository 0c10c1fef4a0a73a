//! Learned (and built-in stand-in) components behind small traits, so the pipeline stages never
//! know which implementation they run: matchers, segmenters, inpainters.

pub mod matcher;
pub mod matcher_builtin;
pub mod xfeat;
