//! The segmenter interface: an image plus a prompt (points, box, coarse mask) in, a mask out.
//!
//! HoMM prompts the same view many times while it searches the anchor-circle radius, so a
//! segmenter first *prepares* an image (SAM2 runs its image encoder there, the built-in one
//! computes its working-resolution image and edge weights) and then answers prompts cheaply.
//! Coordinates are continuous pixel coordinates of the full image (pixel centres at +0.5).

use crate::image::{Mask, RgbImage};

/// What the user (or HoMM) tells the segmenter about the object.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SegmentPrompt {
    /// Points on the object.
    pub positive: Vec<[f32; 2]>,
    /// Points that must stay outside the mask (background / "keep" points).
    pub negative: Vec<[f32; 2]>,
    /// `[x0, y0, x1, y1]` around the object, continuous pixel coordinates.
    pub bbox: Option<[f32; 4]>,
    /// A rough mask of the object (a warped mask, a rasterised polygon); same size as the image.
    pub coarse: Option<Mask>,
}

impl SegmentPrompt {
    /// True when the prompt says nothing about where the object is.
    pub fn is_empty(&self) -> bool {
        self.positive.is_empty()
            && self.bbox.is_none()
            && self.coarse.as_ref().is_none_or(Mask::is_empty)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    #[error("coarse mask is {got:?} but the image is {expected:?}")]
    CoarseSize {
        got: (u32, u32),
        expected: (u32, u32),
    },
    #[error("image is empty (0 pixels)")]
    EmptyImage,
    #[error("ONNX model: {0}")]
    Onnx(#[from] crate::models::onnx::OnnxError),
    #[error("model output `{name}`: {problem}")]
    BadOutput { name: String, problem: String },
    #[error("prompt {what} lies outside the {}×{} image", size.0, size.1)]
    PromptOutside { what: String, size: (u32, u32) },
}

/// How HoMM should prompt a segmenter on propagated views, besides the anchor-circle points:
/// promptable networks (SAM) do best with the warped mask's box and a few background points
/// just outside it; the built-in graph cut takes the coarse mask itself and needs neither.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PropagationPrompts {
    /// Give the box of the warped (coarse) mask.
    pub box_from_coarse: bool,
    /// Background points placed just outside the warped mask, evenly around it.
    pub outside_points: usize,
    /// Their distance outside the mask, as a fraction of its equivalent radius √(area/π).
    pub outside_margin: f64,
    /// The box grown on every side by this fraction of its width / height.
    pub box_margin: f64,
    /// Drop anchor-circle points that fall outside the warped mask (a positive point on the
    /// background tells a promptable network to take the background in).
    pub points_inside_coarse: bool,
}

/// An image a segmenter has prepared; prompt it as often as needed.
pub trait PreparedImage: Send + Sync {
    fn segment(&self, prompt: &SegmentPrompt) -> Result<Mask, SegmentError>;
}

/// A promptable segmenter (SAM or SAM2 through ONNX, or the built-in graph cut).
pub trait Segmenter: Send + Sync {
    fn name(&self) -> &str;
    /// Does the per-image work once (encoders, colour conversions).
    fn prepare<'a>(
        &'a self,
        image: &'a RgbImage,
    ) -> Result<Box<dyn PreparedImage + 'a>, SegmentError>;
    /// Extra prompts HoMM should give on propagated views (none by default).
    fn propagation_prompts(&self) -> PropagationPrompts {
        PropagationPrompts::default()
    }
    /// One-shot convenience: prepare, then prompt once.
    fn segment(&self, image: &RgbImage, prompt: &SegmentPrompt) -> Result<Mask, SegmentError> {
        self.prepare(image)?.segment(prompt)
    }
}

/// Checks the coarse mask of `prompt` against the image size, the common input check of all
/// segmenters.
pub fn check_prompt(image: &RgbImage, prompt: &SegmentPrompt) -> Result<(), SegmentError> {
    if image.width() == 0 || image.height() == 0 {
        return Err(SegmentError::EmptyImage);
    }
    if let Some(c) = &prompt.coarse
        && c.dimensions() != image.dimensions()
    {
        return Err(SegmentError::CoarseSize {
            got: c.dimensions(),
            expected: image.dimensions(),
        });
    }
    Ok(())
}
