//! Image buffers, masks, reading/writing them, and pairing mask folders with views.
//!
//! Pixels are `f32` RGB in [0, 1] (`image::Rgb32FImage`) for all processing, because every stage
//! after loading (warps, blending, metrics, training) wants linear arithmetic without rounding.
//! Masks are their own type, a boolean per pixel, so "is this pixel removed" is never a threshold
//! chosen anew at each use. No model code lives here.

pub mod depth;
pub mod io;
pub mod mask;
pub mod pairing;
pub mod sample;
#[cfg(test)]
pub(crate) mod test_files;
#[cfg(test)]
pub(crate) mod test_images;

pub use io::{
    ImageInfo, ImageIoError, image_info, is_image_file, load_mask, load_rgb, load_rgba,
    orientation_name, save_mask, save_rgb,
};
pub use mask::{BoundingBox, Mask, rasterize_polygon};
pub use pairing::{MaskPairing, MaskTarget, PairedBy, pair_masks};

/// The RGB image type used everywhere after loading: `f32` channels in [0, 1].
pub type RgbImage = ::image::Rgb32FImage;
