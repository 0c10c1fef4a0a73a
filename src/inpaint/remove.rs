//! The remove pipeline as one library call: HoMM masks from the prompts, then the multi-view
//! fill. `homer remove` is a thin wrapper over [`remove`]; trainers take the [`Removal`] in
//! memory (inpainted views, masks, per-view report) without touching the disk.

use std::time::Instant;

use super::{
    FillGeometry, InpaintConfig, InpaintError, Inpainter, MultiViewFill, ViewSet, fill_views,
};
use crate::homm::{
    HommConfig, HommError, MaskPropagation, Prompts, check_where_posed, propagate_masks,
};
use crate::image::{Mask, RgbImage};
use crate::models::matcher::Matcher;
use crate::models::segmenter::Segmenter;

/// Everything a removal produced, views in the order given.
#[derive(Clone, Debug)]
pub struct Removal {
    pub masks: MaskPropagation,
    /// `fill.images[v]`: view v without the objects; `fill.reports[v]`: where its pixels came from.
    pub fill: MultiViewFill,
    /// With `inpaint.seen`: each view's masked pixels that other views saw, left to their
    /// photographs rather than filled (the fill keeps the first reconstruction's colours there).
    pub seen: Option<Vec<Mask>>,
    pub masks_seconds: f64,
    pub inpaint_seconds: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum RemoveError {
    #[error("mask propagation: {0}")]
    Masks(#[from] HommError),
    #[error("inpainting: {0}")]
    Inpaint(#[from] InpaintError),
}

/// The multi-view fill's view of HoMM's result (and of the views' cameras and the scene's
/// points, when the caller has them).
pub fn view_set<'a>(
    images: &'a [RgbImage],
    masks: &'a MaskPropagation,
    geometry: Option<&'a FillGeometry>,
) -> ViewSet<'a> {
    ViewSet {
        geometry,
        images,
        view_names: &masks.view_names,
        source_index: masks.source_index,
        object_masks: &masks.object_masks,
        union_masks: &masks.union_masks,
        pair_homographies: &masks.pair_homographies,
    }
}

/// Removes the prompted objects from every view: masks (HoMM), then inpainting. `geometry`
/// (cameras in the order of `images`, and points) lets `propagation = "depth"` work.
#[allow(clippy::too_many_arguments)]
pub fn remove(
    images: &[RgbImage],
    view_names: &[String],
    prompts: &Prompts,
    matcher: &dyn Matcher,
    segmenter: &dyn Segmenter,
    inpainter: &dyn Inpainter,
    homm: &HommConfig,
    config: &InpaintConfig,
    geometry: Option<&FillGeometry>,
) -> Result<Removal, RemoveError> {
    let start = Instant::now();
    let masks = remove_masks(
        images, view_names, prompts, matcher, segmenter, homm, geometry,
    )?;
    let masks_seconds = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let fill = fill_masked(images, &masks, None, inpainter, config, geometry)?;
    Ok(Removal {
        masks,
        fill,
        seen: None,
        masks_seconds,
        inpaint_seconds: start.elapsed().as_secs_f64(),
    })
}

/// The removal's first half: HoMM's masks from the prompts, checked by the cameras where
/// `geometry` gives them (`homm.posed`).
pub fn remove_masks(
    images: &[RgbImage],
    view_names: &[String],
    prompts: &Prompts,
    matcher: &dyn Matcher,
    segmenter: &dyn Segmenter,
    homm: &HommConfig,
    geometry: Option<&FillGeometry>,
) -> Result<MaskPropagation, HommError> {
    let mut masks = propagate_masks(images, view_names, prompts, matcher, segmenter, homm)?;
    if let Some(g) = geometry {
        masks.posed = check_where_posed(
            images, &g.cameras, &g.points, None, &mut masks, segmenter, homm,
        )?;
    }
    Ok(masks)
}

/// The removal's second half: every view's masks (grown by `inpaint.mask_dilation_px`) filled,
/// except the pixels of `seen[v]` (what other views saw, `inpaint::seen`), which keep
/// `images`' colours.
pub fn fill_masked(
    images: &[RgbImage],
    masks: &MaskPropagation,
    seen: Option<&[Mask]>,
    inpainter: &dyn Inpainter,
    config: &InpaintConfig,
    geometry: Option<&FillGeometry>,
) -> Result<MultiViewFill, InpaintError> {
    if config.mask_dilation_px == 0 && seen.is_none() {
        return fill_views(&view_set(images, masks, geometry), inpainter, config);
    }
    let mut holes = masks.clone();
    for (v, m) in holes.union_masks.iter_mut().enumerate() {
        *m = hole(m, v, seen, config);
    }
    for (v, objects) in holes.object_masks.iter_mut().enumerate() {
        objects
            .iter_mut()
            .for_each(|m| *m = hole(m, v, seen, config));
    }
    fill_views(&view_set(images, &holes, geometry), inpainter, config)
}

/// The pixels each view's fill replaced: its masks grown by `inpaint.mask_dilation_px`, less what
/// other views saw.
pub fn filled_masks(removal: &Removal, config: &InpaintConfig) -> Vec<Mask> {
    let seen = removal.seen.as_deref();
    (removal.masks.union_masks.iter().enumerate())
        .map(|(v, m)| hole(m, v, seen, config))
        .collect()
}

/// What the fill replaces of view `v`'s `mask`: the mask grown by `inpaint.mask_dilation_px`,
/// less the view's seen pixels.
fn hole(mask: &Mask, v: usize, seen: Option<&[Mask]>, config: &InpaintConfig) -> Mask {
    let grown = mask.dilated(config.mask_dilation_px);
    match seen.and_then(|s| s.get(v)) {
        Some(s) => grown.difference(s),
        None => grown,
    }
}
