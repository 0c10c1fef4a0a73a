//! The adaptive anchor circle: turning a coarse (warped) mask into a refined one.
//!
//! Prompts are the coarse mask's centroid (when it lies on the mask) and `circle_points` points
//! on a circle of radius r around it; the segmenter also gets the coarse mask itself and its box.
//! r is chosen to minimise `α(1 − IoU(M, MW)) + β·SC(M, MW)` where M is the segmenter's answer
//! and MW the coarse mask.
//!
//! Search: the cost is a step function of r (the mask changes only when a point crosses a pixel
//! or an edge), so derivatives carry no information and a local method alone can stall on a
//! plateau. A coarse grid over [r_min, r_max] (relative to the coarse mask's equivalent radius
//! √(area/π)) finds the best basin; golden-section search refines inside the grid cell pair
//! around the best grid point. Every evaluation is cached, and with the defaults (5 grid points,
//! 3 refinements) a view costs about 9 prompts of a prepared image.

use serde::{Deserialize, Serialize};

use crate::geometry::{ShapeContextParams, shape_context_distance};
use crate::image::Mask;
use crate::models::segmenter::{PreparedImage, SegmentError, SegmentPrompt};

/// Parameters of the radius search (part of `HommConfig`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnchorConfig {
    /// Weight of (1 − IoU) in the cost.
    pub alpha: f64,
    /// Weight of the shape-context distance in the cost.
    pub beta: f64,
    /// Smallest and largest radius, as fractions of the coarse mask's equivalent radius.
    pub radius_min: f64,
    pub radius_max: f64,
    /// Points on the circle.
    pub circle_points: usize,
    /// Grid evaluations before refining.
    pub grid_steps: usize,
    /// Golden-section iterations after the grid.
    pub refine_steps: usize,
    /// Give the segmenter the coarse mask's bounding box too.
    pub use_box: bool,
    /// Descriptor of the shape term.
    pub shape_context: ShapeContextParams,
}

impl Default for AnchorConfig {
    fn default() -> Self {
        Self {
            alpha: 1.0,
            beta: 0.5,
            radius_min: 0.1,
            radius_max: 0.9,
            circle_points: 8,
            grid_steps: 5,
            refine_steps: 3,
            use_box: false,
            shape_context: ShapeContextParams::default(),
        }
    }
}

/// The chosen refinement.
#[derive(Clone, Debug)]
pub struct AnchorResult {
    pub mask: Mask,
    /// Chosen radius in pixels.
    pub radius_px: f64,
    /// Chosen radius relative to the equivalent radius.
    pub radius_rel: f64,
    pub cost: f64,
    pub iou_coarse: f64,
    pub evaluations: usize,
}

/// The prompt for radius `r` (pixels) around `centre`.
pub fn circle_prompt(
    coarse: &Mask,
    centre: (f64, f64),
    r: f64,
    negative: &[[f32; 2]],
    config: &AnchorConfig,
) -> SegmentPrompt {
    let (w, h) = (coarse.width() as f64, coarse.height() as f64);
    let mut positive = Vec::with_capacity(config.circle_points + 1);
    // Centroid from Mask::centroid is in pixel indices; prompts use continuous coordinates.
    let (cx, cy) = (centre.0 + 0.5, centre.1 + 0.5);
    if coarse.get(centre.0.round() as i64, centre.1.round() as i64) {
        positive.push([cx as f32, cy as f32]);
    }
    for k in 0..config.circle_points {
        let t = std::f64::consts::TAU * k as f64 / config.circle_points.max(1) as f64;
        let (x, y) = (cx + r * t.cos(), cy + r * t.sin());
        if x >= 0.0 && y >= 0.0 && x < w && y < h {
            positive.push([x as f32, y as f32]);
        }
    }
    let bbox = if config.use_box {
        coarse.bounding_box().map(|b| {
            [
                b.x0 as f32,
                b.y0 as f32,
                b.x1 as f32 + 1.0,
                b.y1 as f32 + 1.0,
            ]
        })
    } else {
        None
    };
    SegmentPrompt {
        positive,
        negative: negative.to_vec(),
        bbox,
        coarse: Some(coarse.clone()),
    }
}

/// The search's cost of answer `m` against the coarse mask.
pub fn anchor_cost(m: &Mask, coarse: &Mask, config: &AnchorConfig) -> (f64, f64) {
    let iou = m.iou(coarse);
    // An empty answer has no contour: shape_context_distance charges it the worst value, 1.
    let sc = shape_context_distance(m, coarse, &config.shape_context);
    (config.alpha * (1.0 - iou) + config.beta * sc, iou)
}

/// Refines `coarse` on a prepared image; `None` when the coarse mask is empty.
pub fn refine(
    prepared: &dyn PreparedImage,
    coarse: &Mask,
    negative: &[[f32; 2]],
    config: &AnchorConfig,
) -> Result<Option<AnchorResult>, SegmentError> {
    let Some(centre) = coarse.centroid() else {
        return Ok(None);
    };
    let equivalent = (coarse.count() as f64 / std::f64::consts::PI).sqrt();
    let mut cache: Vec<(f64, f64, f64, Mask)> = Vec::new(); // (relative r, cost, iou, mask)
    let eval = |rel: f64, cache: &mut Vec<(f64, f64, f64, Mask)>| -> Result<f64, SegmentError> {
        if let Some(hit) = cache.iter().find(|c| (c.0 - rel).abs() < 1e-9) {
            return Ok(hit.1);
        }
        let prompt = circle_prompt(coarse, centre, rel * equivalent, negative, config);
        let m = prepared.segment(&prompt)?;
        let (cost, iou) = anchor_cost(&m, coarse, config);
        cache.push((rel, cost, iou, m));
        Ok(cost)
    };
    let (lo, hi) = (
        config.radius_min.min(config.radius_max),
        config.radius_max.max(config.radius_min),
    );
    let steps = config.grid_steps.max(1);
    let grid: Vec<f64> = if steps == 1 {
        vec![0.5 * (lo + hi)]
    } else {
        (0..steps)
            .map(|i| lo + (hi - lo) * i as f64 / (steps - 1) as f64)
            .collect()
    };
    let mut best = 0usize;
    let mut best_cost = f64::INFINITY;
    for (i, &r) in grid.iter().enumerate() {
        let c = eval(r, &mut cache)?;
        if c < best_cost {
            best_cost = c;
            best = i;
        }
    }
    if steps > 1 && config.refine_steps > 0 {
        let (mut a, mut b) = (
            grid[best.saturating_sub(1)],
            grid[(best + 1).min(steps - 1)],
        );
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
        let (mut f1, mut f2) = (eval(x1, &mut cache)?, eval(x2, &mut cache)?);
        for _ in 1..config.refine_steps {
            if f1 <= f2 {
                b = x2;
                x2 = x1;
                f2 = f1;
                x1 = b - g * (b - a);
                f1 = eval(x1, &mut cache)?;
            } else {
                a = x1;
                x1 = x2;
                f1 = f2;
                x2 = a + g * (b - a);
                f2 = eval(x2, &mut cache)?;
            }
        }
    }
    let evaluations = cache.len();
    let Some((rel, cost, iou, mask)) = cache.into_iter().min_by(|a, b| a.1.total_cmp(&b.1)) else {
        return Ok(None);
    };
    Ok(Some(AnchorResult {
        mask,
        radius_px: rel * equivalent,
        radius_rel: rel,
        cost,
        iou_coarse: iou,
        evaluations,
    }))
}
