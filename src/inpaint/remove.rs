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
use crate::image::RgbImage;
use crate::models::matcher::Matcher;
use crate::models::segmenter::Segmenter;

/// Everything a removal produced, views in the order given.
#[derive(Clone, Debug)]
pub struct Removal {
    pub masks: MaskPropagation,
    /// `fill.images[v]`: view v without the objects; `fill.reports[v]`: where its pixels came from.
    pub fill: MultiViewFill,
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
    let mut masks = propagate_masks(images, view_names, prompts, matcher, segmenter, homm)?;
    if let Some(g) = geometry {
        masks.posed = check_where_posed(
            images, &g.cameras, &g.points, None, &mut masks, segmenter, homm,
        )?;
    }
    let masks_seconds = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let fill = if config.mask_dilation_px > 0 {
        let r = config.mask_dilation_px;
        let mut grown = masks.clone();
        grown.union_masks.iter_mut().for_each(|m| *m = m.dilated(r));
        for objects in &mut grown.object_masks {
            objects.iter_mut().for_each(|m| *m = m.dilated(r));
        }
        fill_views(&view_set(images, &grown, geometry), inpainter, config)?
    } else {
        fill_views(&view_set(images, &masks, geometry), inpainter, config)?
    };
    Ok(Removal {
        masks,
        fill,
        masks_seconds,
        inpaint_seconds: start.elapsed().as_secs_f64(),
    })
}
