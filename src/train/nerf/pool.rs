//! The NeRF's training pixels: each step draws its rays uniformly from every (view, pixel)
//! pair not ignored, so a view's share of the batch follows its usable pixels and a masked
//! object is never a target. The pairs are listed once per run (a few bytes per pixel), which
//! makes each draw one random index. With `nerf.mask_loss = lpips` the filled pixels are left
//! out too: the LPIPS term trains them instead.

use super::NerfTrainError;
use crate::eval::lpips_loss::photometric_ignore;
use crate::field::nerf::render;
use crate::train::TrainInput;

/// Training pixels: per view its target colours, and the (view, pixel) pairs that may be drawn.
pub struct Pool {
    pub targets: Vec<Vec<f32>>,
    pub pairs: Vec<(u32, u32)>,
}

impl Pool {
    /// The pool of `input`'s views; each must have a pinhole camera, sizes that agree, and
    /// together at least one pixel not ignored (nor filled, with `drop_fills`).
    pub fn new(input: &TrainInput, drop_fills: bool) -> Result<Self, NerfTrainError> {
        let mut targets = Vec::new();
        let mut pairs = Vec::new();
        for (vi, view) in input.views.iter().enumerate() {
            render::check_camera(&view.camera, &view.name)?;
            view.check_sizes()?;
            let (w, h) = view.image.dimensions();
            let filled = view.filled.as_ref().filter(|_| drop_fills);
            let ignore = photometric_ignore(view.ignore.as_ref(), filled);
            for p in 0..(w * h) {
                if ignore.as_ref().is_none_or(|m| !m[p as usize]) {
                    pairs.push((vi as u32, p));
                }
            }
            targets.push(view.image.as_raw().clone());
        }
        if pairs.is_empty() {
            return Err(NerfTrainError::NoPixels);
        }
        Ok(Self { targets, pairs })
    }

    /// The RGB target of pixel `p` of view `view`.
    pub fn target(&self, view: u32, p: u32) -> &[f32] {
        let p = p as usize;
        &self.targets[view as usize][p * 3..p * 3 + 3]
    }
}
