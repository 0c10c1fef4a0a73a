//! The first reconstruction of `inpaint.seen`: splats trained with every view's masked pixels
//! ignored, so that what other views saw behind an object need not be invented.
//!
//! A removal for a training run has the views' cameras and the scene's points, so before the
//! fill it trains `inpaint.seen.steps` splat steps on the photographs with the masks (grown by
//! `margin_px`) ignored, renders each training view's colour and depth, and asks
//! [`inpaint::seen::seen_elsewhere`](crate::inpaint::seen::seen_elsewhere) which masked pixels
//! other views see. Those pixels get the reconstruction's colour in the images the inpainter
//! takes (real context for what is left to invent), and the final training ignores them in that
//! view, so the photographs that saw them train them. It lives here, not in `inpaint`, because it
//! trains: the inpainting library stays below the trainers.

use serde::Serialize;

use super::error::{Context, PipelineError};
use crate::compute::ComputeDevice;
use crate::config::Config;
use crate::eval::lpips_loss::MaskLoss;
use crate::geometry::PosedCamera;
use crate::image::{Mask, RgbImage};
use crate::inpaint::seen::seen_elsewhere;
use crate::train::gs::{SplatRenderer, train_gs};
use crate::train::{TrainInput, TrainOptions, scene_input};

/// The images the fill starts from and the pixels other views saw.
pub struct Revealed {
    /// Each training view with its seen pixels painted from the first reconstruction.
    pub images: Vec<RgbImage>,
    pub seen: Vec<Mask>,
    pub record: SeenRecord,
}

/// What the run record keeps of the first reconstruction (`metrics.inpaint_seen`).
#[derive(Clone, Debug, Serialize)]
pub struct SeenRecord {
    pub steps: u64,
    pub splats: usize,
    pub train_seconds: f64,
    pub masked_px: usize,
    pub seen_px: usize,
    /// `seen_px / masked_px`.
    pub fraction_seen: f64,
    /// Per view: name, masked pixels, seen pixels.
    pub views: Vec<(String, usize, usize)>,
}

/// Trains the first reconstruction on `input`'s photographs without `masks[v]` (one per view, in
/// `input`'s order) and returns what other views saw (see the module header).
pub fn reveal_seen(
    config: &Config,
    input: &TrainInput,
    masks: &[Mask],
    device: &ComputeDevice,
) -> Result<Revealed, PipelineError> {
    let seen_config = &config.inpaint.seen;
    let mut first = input.clone();
    for (view, mask) in first.views.iter_mut().zip(masks) {
        let grown = mask.dilated(seen_config.margin_px);
        view.ignore = Some(match &view.ignore {
            Some(ignored) => ignored.union(&grown),
            None => grown,
        });
        view.filled = None;
    }
    // Points on the object would be trained by no pixel and float in front of what is behind it.
    scene_input::drop_points_inside_masks(&mut first, masks);
    let mut gs = config.gs.clone();
    gs.steps = seen_config.steps;
    gs.mask_loss = MaskLoss::L1;
    let opts = TrainOptions {
        checkpoint: None,
        resume: false,
        show_progress: true,
        device: device.clone(),
        perceptual: None,
    };
    tracing::info!(
        steps = gs.steps,
        "inpaint.seen: the first reconstruction, masked pixels ignored"
    );
    let trained = train_gs(&first, &gs, &opts).context("training the first reconstruction")?;
    let renderer = SplatRenderer::new(&trained.splats, trained.sh_degree, &device.device);
    let mut colours = Vec::with_capacity(first.views.len());
    let mut depths = Vec::with_capacity(first.views.len());
    for view in &first.views {
        let what = || format!("rendering the first reconstruction at {}", view.name);
        colours.push(
            renderer
                .render(&view.camera, &view.cam_to_world, config.gs.background)
                .with_context(what)?,
        );
        depths.push(
            renderer
                .render_depth(&view.camera, &view.cam_to_world)
                .with_context(what)?,
        );
    }
    let cameras: Vec<PosedCamera> = first
        .views
        .iter()
        .map(|v| PosedCamera {
            camera: v.camera.clone(),
            pose: v.cam_to_world,
        })
        .collect();
    let seen = seen_elsewhere(&cameras, &depths, masks, seen_config);
    let images = input
        .views
        .iter()
        .zip(&colours)
        .zip(&seen)
        .map(|((view, render), seen)| {
            let mut image = view.image.clone();
            for (x, y, p) in image.enumerate_pixels_mut() {
                if seen.get(x as i64, y as i64) {
                    *p = *render.get_pixel(x, y);
                }
            }
            image
        })
        .collect();
    let views: Vec<(String, usize, usize)> = input
        .views
        .iter()
        .zip(masks)
        .zip(&seen)
        .map(|((view, mask), seen)| (view.name.clone(), mask.count(), seen.count()))
        .collect();
    let masked_px: usize = views.iter().map(|v| v.1).sum();
    let seen_px: usize = views.iter().map(|v| v.2).sum();
    let record = SeenRecord {
        steps: trained.steps_done,
        splats: trained.splats.len(),
        train_seconds: trained.seconds,
        masked_px,
        seen_px,
        fraction_seen: seen_px as f64 / masked_px.max(1) as f64,
        views,
    };
    tracing::info!(
        "inpaint.seen: {:.1} % of the masked pixels seen by other views ({} splats, {:.0} s)",
        100.0 * record.fraction_seen,
        record.splats,
        record.train_seconds
    );
    Ok(Revealed {
        images,
        seen,
        record,
    })
}
