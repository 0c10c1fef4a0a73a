//! The adaptive anchor circle: turning a coarse (warped) mask into a refined one.
//!
//! Prompts are the coarse mask's centroid (when it lies on the mask) and `circle_points` points
//! on a circle of radius r around it; the segmenter also gets the coarse mask itself and, when
//! it asks for them ([`PropagationPrompts`]: SAM does, the graph cut does not), the coarse
//! mask's box and a few background points just outside the coarse mask ([`outside_points`]).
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
use crate::models::segmenter::{PreparedImage, PropagationPrompts, SegmentError, SegmentPrompt};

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
    /// When the chosen mask runs along a side of the box prompt (one that is not the image
    /// border), that side is moved out by `box_grow` × the box's size and the chosen prompt is
    /// asked again, up to this many times. A box segmenter cannot give more than its box, and
    /// the box comes from the warped mask, so a part of the object that the previous view did
    /// not show (it turns into view, or was cut off) is otherwise never taken in. 0 = off.
    pub box_grow_rounds: usize,
    pub box_grow: f64,
    /// A side counts as touched when this fraction of the band of pixels just inside it is mask.
    pub box_touch: f64,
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
            box_grow_rounds: 2,
            box_grow: 0.2,
            box_touch: 0.15,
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
    /// How many times the box prompt was widened (see [`AnchorConfig::box_grow_rounds`]).
    pub box_grown: usize,
}

/// `count` points just outside `mask`, evenly spread by angle around its centroid: along each
/// ray from the centroid, `margin_px` beyond the mask's farthest pixel on that ray (so they lie
/// outside even a non-convex mask). Points that would leave the image are dropped.
pub fn outside_points(mask: &Mask, count: usize, margin_px: f64) -> Vec<[f32; 2]> {
    let Some((cx, cy)) = mask.centroid() else {
        return Vec::new();
    };
    let (w, h) = (mask.width() as f64, mask.height() as f64);
    let reach = w.hypot(h);
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        // Offset by half a step so the points sit between the axis-aligned box corners' rays.
        let t = std::f64::consts::TAU * (k as f64 + 0.5) / count as f64;
        let (dx, dy) = (t.cos(), t.sin());
        let mut last = 0.0;
        let mut d = 0.0;
        while d < reach {
            let (x, y) = (cx + d * dx, cy + d * dy);
            if mask.get(x.round() as i64, y.round() as i64) {
                last = d;
            }
            d += 1.0;
        }
        let d = last + margin_px.max(1.0);
        let (x, y) = (cx + 0.5 + d * dx, cy + 0.5 + d * dy);
        if x >= 0.0 && y >= 0.0 && x < w && y < h {
            out.push([x as f32, y as f32]);
        }
    }
    out
}

/// The extra prompts a segmenter asks for on a propagated view (see [`PropagationPrompts`]):
/// the box of `coarse` (if asked, or if `config.use_box`), and background points outside it.
pub fn extra_prompts(
    coarse: &Mask,
    style: &PropagationPrompts,
    config: &AnchorConfig,
) -> (Option<[f32; 4]>, Vec<[f32; 2]>) {
    let bbox = if config.use_box || style.box_from_coarse {
        coarse.bounding_box().map(|b| {
            let (mx, my) = (
                (style.box_margin * b.width() as f64) as f32,
                (style.box_margin * b.height() as f64) as f32,
            );
            let (w, h) = (coarse.width() as f32, coarse.height() as f32);
            let [x0, y0, x1, y1] = b.prompt_box();
            [
                (x0 - mx).max(0.0),
                (y0 - my).max(0.0),
                (x1 + mx).min(w),
                (y1 + my).min(h),
            ]
        })
    } else {
        None
    };
    let negative = if style.outside_points > 0 {
        let equivalent = (coarse.count() as f64 / std::f64::consts::PI).sqrt();
        outside_points(
            coarse,
            style.outside_points,
            (style.outside_margin * equivalent).max(3.0),
        )
    } else {
        Vec::new()
    };
    (bbox, negative)
}

/// The prompt for radius `r` (pixels) around `centre`.
pub fn circle_prompt(
    coarse: &Mask,
    centre: (f64, f64),
    r: f64,
    negative: &[[f32; 2]],
    bbox: Option<[f32; 4]>,
    inside_only: bool,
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
        let on_mask = !inside_only || coarse.get(x.floor() as i64, y.floor() as i64);
        if x >= 0.0 && y >= 0.0 && x < w && y < h && on_mask {
            positive.push([x as f32, y as f32]);
        }
    }
    let _ = config.use_box; // the box is decided by `extra_prompts`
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

/// Refines `coarse` on a prepared image; `None` when the coarse mask is empty. `negative` and
/// `bbox` are given with every circle (see [`extra_prompts`]); with `inside_only`, circle points
/// off the coarse mask are left out.
pub fn refine(
    prepared: &dyn PreparedImage,
    coarse: &Mask,
    negative: &[[f32; 2]],
    bbox: Option<[f32; 4]>,
    inside_only: bool,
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
        let prompt = circle_prompt(
            coarse,
            centre,
            rel * equivalent,
            negative,
            bbox,
            inside_only,
            config,
        );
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
    let mut evaluations = cache.len();
    let Some((rel, cost, iou, mut mask)) = cache.into_iter().min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return Ok(None);
    };
    let mut grown = 0;
    if let Some(mut b) = bbox {
        for _ in 0..config.box_grow_rounds {
            let Some(wider) = grown_box(&mask, b, config) else {
                break;
            };
            let prompt = circle_prompt(
                coarse,
                centre,
                rel * equivalent,
                negative,
                Some(wider),
                inside_only,
                config,
            );
            let m = prepared.segment(&prompt)?;
            evaluations += 1;
            // The wider box must extend the mask, not swap it for something else (the
            // background the box now also holds).
            if m.count() <= mask.count() || m.iou(&mask) < 0.6 {
                break;
            }
            mask = m;
            b = wider;
            grown += 1;
        }
    }
    let iou = if grown > 0 { mask.iou(coarse) } else { iou };
    Ok(Some(AnchorResult {
        mask,
        radius_px: rel * equivalent,
        radius_rel: rel,
        cost,
        iou_coarse: iou,
        evaluations,
        box_grown: grown,
    }))
}

/// `bbox` with every side the mask runs along (and that is not the image border) moved out,
/// or `None` when no side is touched. See [`AnchorConfig::box_grow_rounds`].
fn grown_box(mask: &Mask, bbox: [f32; 4], config: &AnchorConfig) -> Option<[f32; 4]> {
    let (w, h) = (mask.width() as f32, mask.height() as f32);
    let [x0, y0, x1, y1] = bbox;
    let (bw, bh) = (x1 - x0, y1 - y0);
    if bw < 4.0 || bh < 4.0 {
        return None;
    }
    const BAND: f32 = 3.0;
    // Fraction of mask pixels in the band [xa, xb) × [ya, yb) (pixel centres).
    let filled = |xa: f32, xb: f32, ya: f32, yb: f32| -> f64 {
        let (xs, xe) = (xa.max(0.0) as i64, (xb.min(w)).ceil() as i64);
        let (ys, ye) = (ya.max(0.0) as i64, (yb.min(h)).ceil() as i64);
        let (mut hit, mut all) = (0usize, 0usize);
        for y in ys..ye {
            for x in xs..xe {
                all += 1;
                hit += usize::from(mask.get(x, y));
            }
        }
        if all == 0 {
            0.0
        } else {
            hit as f64 / all as f64
        }
    };
    let touched = |f: f64| f >= config.box_touch;
    let (gx, gy) = (config.box_grow as f32 * bw, config.box_grow as f32 * bh);
    let left = x0 > 1.0 && touched(filled(x0, x0 + BAND, y0, y1));
    let right = x1 < w - 1.0 && touched(filled(x1 - BAND, x1, y0, y1));
    let top = y0 > 1.0 && touched(filled(x0, x1, y0, y0 + BAND));
    let bottom = y1 < h - 1.0 && touched(filled(x0, x1, y1 - BAND, y1));
    if !(left || right || top || bottom) {
        return None;
    }
    Some([
        if left { (x0 - gx).max(0.0) } else { x0 },
        if top { (y0 - gy).max(0.0) } else { y0 },
        if right { (x1 + gx).min(w) } else { x1 },
        if bottom { (y1 + gy).min(h) } else { y1 },
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_points_lie_outside_even_a_concave_mask() {
        // A "C" shape: the centroid's rays cross the gap.
        let mask = Mask::from_fn(200, 200, |x, y| {
            let (dx, dy) = (x as f64 - 100.0, y as f64 - 100.0);
            let r = dx.hypot(dy);
            (40.0..60.0).contains(&r) && dx < 30.0
        });
        let pts = outside_points(&mask, 8, 5.0);
        assert_eq!(pts.len(), 8);
        // Along its ray a point is 5 px past the mask; where the ray leaves the mask at a grazing
        // angle the point is nearer than that to the boundary, but never on it.
        let near = mask.dilated(1);
        for p in &pts {
            let (x, y) = (p[0].floor() as i64, p[1].floor() as i64);
            assert!(!near.get(x, y), "{p:?} lies on or next to the mask");
        }
        // Points at the image border are dropped rather than clamped onto it.
        let edge = Mask::from_fn(50, 50, |x, _| x < 45);
        assert!(outside_points(&edge, 8, 10.0).len() < 8);
    }

    #[test]
    fn extra_prompts_follow_the_segmenter_style() {
        let coarse = Mask::from_fn(100, 80, |x, y| {
            (20..60).contains(&x) && (10..50).contains(&y)
        });
        let none = extra_prompts(
            &coarse,
            &PropagationPrompts::default(),
            &AnchorConfig::default(),
        );
        assert_eq!(none, (None, vec![]));
        let style = PropagationPrompts {
            box_from_coarse: true,
            outside_points: 4,
            outside_margin: 0.1,
            box_margin: 0.0,
            points_inside_coarse: true,
        };
        let (bbox, neg) = extra_prompts(&coarse, &style, &AnchorConfig::default());
        assert_eq!(bbox, Some([20.0, 10.0, 60.0, 50.0]));
        assert_eq!(neg.len(), 4);
    }

    /// A box segmenter: the true object, cut to the prompt's box (what a box-prompted SAM does
    /// with an object that extends past its box).
    struct BoxCut(Mask);

    impl PreparedImage for BoxCut {
        fn segment(&self, prompt: &SegmentPrompt) -> Result<Mask, SegmentError> {
            let [x0, y0, x1, y1] = prompt.bbox.unwrap_or([0.0, 0.0, 1e9, 1e9]);
            Ok(Mask::from_fn(self.0.width(), self.0.height(), |x, y| {
                let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
                self.0.get(x as i64, y as i64) && fx >= x0 && fx < x1 && fy >= y0 && fy < y1
            }))
        }
    }

    #[test]
    fn a_mask_cut_off_by_its_box_gets_a_wider_box() {
        // The object runs from x = 20 to 140; the warped mask saw only up to x = 90.
        let truth = Mask::from_fn(200, 120, |x, y| {
            (20..140).contains(&x) && (30..90).contains(&y)
        });
        let coarse = Mask::from_fn(200, 120, |x, y| {
            (20..90).contains(&x) && (30..90).contains(&y)
        });
        let the_box = [10.0, 20.0, 95.0, 100.0];
        let bbox = Some(the_box);
        let seg = BoxCut(truth.clone());
        let off = AnchorConfig {
            box_grow_rounds: 0,
            ..AnchorConfig::default()
        };
        let cut = refine(&seg, &coarse, &[], bbox, true, &off)
            .unwrap()
            .unwrap();
        assert_eq!(cut.box_grown, 0);
        assert!(cut.mask.iou(&truth) < 0.65, "{}", cut.mask.iou(&truth));
        let on = AnchorConfig::default();
        let r = refine(&seg, &coarse, &[], bbox, true, &on)
            .unwrap()
            .unwrap();
        assert_eq!(r.box_grown, 2, "{r:?}");
        assert!(
            r.mask.iou(&truth) > cut.mask.iou(&truth) + 0.2,
            "{}",
            r.mask.iou(&truth)
        );
        let b = r.mask.bounding_box().unwrap();
        // Two rounds: 95 → 112 → 132.4, so the object up to x = 131 (of 139).
        assert_eq!((b.x0, b.y0, b.x1, b.y1), (20, 30, 131, 89));
        // Only the touched side moves, by box_grow × the box's width.
        let g = grown_box(&cut.mask, the_box, &on).unwrap();
        assert_eq!(g, [10.0, 20.0, 95.0 + 0.2 * 85.0, 100.0]);
        // A mask well inside its box asks for nothing.
        let small = Mask::from_fn(200, 120, |x, y| {
            (40..60).contains(&x) && (40..60).contains(&y)
        });
        assert_eq!(grown_box(&small, [18.0, 28.0, 92.0, 92.0], &on), None);
        // A side at the image border is not moved.
        let edge = Mask::from_fn(200, 120, |x, y| x < 50 && (30..90).contains(&y));
        let g = grown_box(&edge, [0.0, 28.0, 50.0, 92.0], &on).unwrap();
        assert_eq!(g[0], 0.0);
        assert!(g[2] > 50.0);
    }
}
