//! Image buffers, masks, and reading/writing them.
//!
//! Pixels are `f32` RGB in [0, 1] (`image::Rgb32FImage`) for all processing, because every stage
//! after loading (warps, blending, metrics, training) wants linear arithmetic without rounding.
//! Masks are their own type, a boolean per pixel, so "is this pixel removed" is never a threshold
//! chosen anew at each use. No model code lives here.

pub mod io;
pub mod mask;
pub mod sample;

pub use io::{ImageIoError, load_mask, load_rgb, save_mask, save_rgb};
pub use mask::{BoundingBox, Mask, rasterize_polygon};

/// The RGB image type used everywhere after loading: `f32` channels in [0, 1].
pub type RgbImage = ::image::Rgb32FImage;
