//! Each object's masks completed by what most views agree it occupies (`homm.posed.hull`).
//!
//! The check by the cameras (`posed`) compares a view's mask with one plane's carried mask and
//! segments it again when they disagree; the segmenter then decides. On views far from the
//! prompted one it can decide wrong in a way the plane cannot see: on the box benchmark's
//! dtu_scan24 phantom, views 000005 and 000019 leave the side face of the object out (3,800
//! pixels of it stay in the training images as if they were the scene) and 000038 half of it.
//! Such a view is wrong alone; the other views' masks agree on where the object is.
//!
//! **The hull** is that agreement made solid: points along the source camera's rays through the
//! source mask (a grid of the mask's pixels, each at `depth_steps` inverse depths across the
//! caller's near–far range), each kept when it falls inside the masks (grown by `tolerance_px`,
//! for their edges' noise) of at least `agreement` of the other views that see it in frame, and
//! seen by at least `min_views`. That is a visual hull that tolerates a minority of wrong masks,
//! which plain silhouette carving (every view must agree) does not. Each kept point is drawn into
//! every view as the square its grid cell covers there; what that adds to a view's mask, opened
//! by `open_px` so the edges' slivers do not count, is added when it reaches `min_added_share` of
//! the view's mask. Only added: a mask that runs past the hull (a region the segmenter joined to
//! the object) is left as it is, because removing too little leaves the object in the training
//! images, while removing too much only leaves a pixel to the fill.
//!
//! Why a kept point cannot grow a good mask much: every kept point lies inside the grown mask of
//! most views, so it lands outside a view's mask only where that view is among those that
//! disagree. With masks that agree (fern's phantom, forward-facing, where depth is poorly
//! determined and the hull is a long cone) nothing but edge slivers remains to add.
//! A view where something in front of the object hides part of it (rare in the captures this
//! serves) would get the hidden part added; the view's fill then paints over the occluder there.
//!
//! **Off by default.** On the box benchmark's dtu_scan24 it mends the masks (mean IoU 0.892 →
//! 0.919, worst 0.435 → 0.642) but not the trained box: what fills the added pixels is carried
//! from twenty views away or invented, and over three seeds the box's figures stay where they
//! were while one held-out view's edge got worse (docs/BENCHMARKS.md). It is there for
//! `homer masks` and `homer remove`, where every view is to lose the object.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::MaskPropagation;
use crate::geometry::PosedCamera;
use crate::image::{Mask, RgbImage};
use crate::models::segment_builtin::gmm::ColourModel;

/// Config section `[homm.posed.hull]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HullConfig {
    /// Complete the masks by the hull after the check by the cameras. Off: on the box
    /// benchmark it mends the masks but not the trained box (docs/BENCHMARKS.md).
    pub enabled: bool,
    /// A point is the object's when at least this share of the views that see it have it
    /// inside their (grown) mask.
    pub agreement: f64,
    /// ... and at least this many views see it.
    pub min_views: usize,
    /// The masks are grown by this many pixels for the vote (their edges are a pixel or two off).
    pub tolerance_px: u32,
    /// Depths sampled along each source ray (uniform in inverse depth over the near–far range).
    pub depth_steps: usize,
    /// The source mask's bounding box is sampled with at most this many pixels along its longer
    /// side.
    pub grid_side: u32,
    /// What the hull adds to a view is opened by this radius first (slivers along the edge).
    pub open_px: u32,
    /// ... and added only when it is at least this share of the view's mask.
    pub min_added_share: f64,
    /// Of what the hull adds, keep only the pixels whose colour the view's mask explains better
    /// than a band of `colour_band_px` around the hull does (see the module documentation).
    pub colour_check: bool,
    pub colour_band_px: u32,
    /// What of a view whose mask the hull completed is left out of training (`homer remove`
    /// still fills it): its segmentation disagreed with the other views, so neither its
    /// photograph there (the object, perhaps) nor its fill (carried from a view far away, or a
    /// guess) is trusted.
    pub ignore_in_training: IgnoreDisputed,
}

/// `homm.posed.hull.ignore_in_training`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum IgnoreDisputed {
    /// Everything trains as filled.
    None,
    /// The pixels the hull added.
    Added,
    /// The view's whole hole (all its objects' masks).
    Hole,
}

impl Default for HullConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            agreement: 0.8,
            min_views: 4,
            tolerance_px: 2,
            depth_steps: 128,
            grid_side: 96,
            open_px: 2,
            min_added_share: 0.02,
            colour_check: true,
            colour_band_px: 8,
            ignore_in_training: IgnoreDisputed::Added,
        }
    }
}

/// What the hull added to one view's mask of one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HullAddition {
    pub view: String,
    pub pixels: usize,
}

/// One object's hull: how many of its sampled points were kept, and what it added.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHull {
    pub sampled_points: usize,
    pub kept_points: usize,
    pub added: Vec<HullAddition>,
}

/// Completes every object's masks in `masks` by its hull (see the module documentation) over
/// the depths `near_far` of the source camera; `cameras` has one pinhole camera per view.
/// Returns one record per object (empty when the cameras do not match the views).
pub fn complete_by_hull(
    images: &[RgbImage],
    cameras: &[PosedCamera],
    near_far: (f64, f64),
    masks: &mut MaskPropagation,
    config: &HullConfig,
) -> Vec<ObjectHull> {
    let n = masks.view_names.len();
    if !config.enabled || cameras.len() != n || images.len() != n || n < 2 {
        return Vec::new();
    }
    let source = masks.source_index;
    let objects = masks.object_masks[source].len();
    let mut records = Vec::with_capacity(objects);
    for object in 0..objects {
        let voters: Vec<Mask> = (0..n)
            .map(|v| masks.object_masks[v][object].dilated(config.tolerance_px))
            .collect();
        let source_mask = &masks.object_masks[source][object];
        let cells = hull_cells(cameras, source, source_mask, near_far, &voters, config);
        let mut record = ObjectHull {
            sampled_points: cells.sampled,
            kept_points: cells.kept.len(),
            added: Vec::new(),
        };
        for v in (0..n).filter(|&v| v != source) {
            let mask = &masks.object_masks[v][object];
            let (w, h) = mask.dimensions();
            let hull = draw_cells(&cameras[source], &cameras[v], &cells, w, h);
            let mut added = hull.difference(mask);
            if config.colour_check {
                added = explained_by_mask_colours(&images[v], mask, &hull, &added, config);
            }
            let added = added
                .eroded(config.open_px)
                .dilated(config.open_px)
                .intersection(&added);
            let pixels = added.count();
            if pixels == 0 || (pixels as f64) < config.min_added_share * mask.count() as f64 {
                continue;
            }
            tracing::info!(
                "view {}: object {object}'s mask completed by {pixels} pixels the other views agree it covers",
                masks.view_names[v]
            );
            masks.object_masks[v][object] = mask.union(&added);
            if masks.disputed.len() != n {
                masks.disputed = (masks.union_masks.iter())
                    .map(|m| Mask::new(m.width(), m.height()))
                    .collect();
            }
            masks.disputed[v] = masks.disputed[v].union(&added);
            record.added.push(HullAddition {
                view: masks.view_names[v].clone(),
                pixels,
            });
        }
        records.push(record);
    }
    for v in 0..n {
        let (w, h) = masks.union_masks[v].dimensions();
        masks.union_masks[v] = masks.object_masks[v]
            .iter()
            .fold(Mask::new(w, h), |acc, m| acc.union(m));
    }
    records
}

/// Colour mixtures per side: a few shades of an object, a few of what surrounds it.
const COLOUR_COMPONENTS: usize = 5;

/// The pixels of `added` whose colour in `image` is likelier under a mixture fitted to the
/// view's mask (eroded a pixel: its edge mixes both sides) than under one fitted to a band of
/// `colour_band_px` around the mask and the hull together: the part of the hull that looks like
/// the object where this view shows it, not like what lies around it. Without samples on either
/// side, `added` is returned as it is.
fn explained_by_mask_colours(
    image: &RgbImage,
    mask: &Mask,
    hull: &Mask,
    added: &Mask,
    config: &HullConfig,
) -> Mask {
    let colours_in = |region: &Mask| -> Vec<[f32; 3]> {
        region
            .as_slice()
            .iter()
            .zip(image.pixels())
            .filter_map(|(&inside, p)| inside.then_some(p.0))
            .collect()
    };
    let both = mask.union(hull);
    let band = both
        .dilated(config.colour_band_px.max(1) + 1)
        .difference(&both.dilated(1));
    let (Some(object), Some(around)) = (
        ColourModel::fit(&colours_in(&mask.eroded(1)), COLOUR_COMPONENTS),
        ColourModel::fit(&colours_in(&band), COLOUR_COMPONENTS),
    ) else {
        return added.clone();
    };
    let (w, h) = added.dimensions();
    Mask::from_fn(w, h, |x, y| {
        added.get(x as i64, y as i64) && {
            let c = image.get_pixel(x, y).0;
            object.neg_log_likelihood(c) < around.neg_log_likelihood(c)
        }
    })
}

/// The kept points, as (source pixel, depth) with the grid's spacing.
struct HullCells {
    /// (u, v, depth): continuous source pixel coordinates of the cell's centre and its depth.
    kept: Vec<(f64, f64, f64)>,
    /// The grid's spacing in source pixels.
    stride: u32,
    sampled: usize,
}

fn hull_cells(
    cameras: &[PosedCamera],
    source: usize,
    source_mask: &Mask,
    (near, far): (f64, f64),
    voters: &[Mask],
    config: &HullConfig,
) -> HullCells {
    let empty = HullCells {
        kept: Vec::new(),
        stride: 1,
        sampled: 0,
    };
    let Some(b) = source_mask.bounding_box() else {
        return empty;
    };
    if !(near > 0.0 && far > near) || config.depth_steps == 0 {
        return empty;
    }
    let side = (b.x1 - b.x0 + 1).max(b.y1 - b.y0 + 1);
    let stride = side.div_ceil(config.grid_side.max(1)).max(1);
    let columns: Vec<(u32, u32)> = (b.y0..=b.y1)
        .step_by(stride as usize)
        .flat_map(|y| (b.x0..=b.x1).step_by(stride as usize).map(move |x| (x, y)))
        .filter(|&(x, y)| source_mask.get(x as i64, y as i64))
        .collect();
    let steps = config.depth_steps;
    let depth_at = |i: usize| {
        let t = if steps == 1 {
            0.5
        } else {
            i as f64 / (steps - 1) as f64
        };
        1.0 / ((1.0 - t) / near + t / far)
    };
    let cam = &cameras[source];
    let kept: Vec<(f64, f64, f64)> = columns
        .par_iter()
        .flat_map_iter(|&(x, y)| {
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            (0..steps).filter_map(move |i| {
                let depth = depth_at(i);
                let point = cam.unproject(u, v, depth);
                let (mut seen, mut inside) = (0usize, 0usize);
                for (j, other) in cameras.iter().enumerate() {
                    if j == source {
                        continue;
                    }
                    let Some((px, py, z)) = other.project(&point) else {
                        continue;
                    };
                    let (w, h) = voters[j].dimensions();
                    if z <= 0.0 || px < 0.0 || py < 0.0 || px >= w as f64 || py >= h as f64 {
                        continue;
                    }
                    seen += 1;
                    if voters[j].get(px as i64, py as i64) {
                        inside += 1;
                    }
                }
                let agreed = seen >= config.min_views.max(1)
                    && inside as f64 >= config.agreement * seen as f64;
                agreed.then_some((u, v, depth))
            })
        })
        .collect();
    HullCells {
        kept,
        stride,
        sampled: columns.len() * steps,
    }
}

/// The kept cells drawn into `target`'s frame: each as the square its grid cell's width covers
/// there (at least a pixel), so neighbouring cells leave no gaps.
fn draw_cells(
    source: &PosedCamera,
    target: &PosedCamera,
    cells: &HullCells,
    w: u32,
    h: u32,
) -> Mask {
    let mut out = Mask::new(w, h);
    let step = cells.stride as f64;
    for &(u, v, depth) in &cells.kept {
        let Some((x, y, z)) = target.project(&source.unproject(u, v, depth)) else {
            continue;
        };
        if z <= 0.0 {
            continue;
        }
        let reach = [(step, 0.0), (0.0, step)]
            .iter()
            .filter_map(|&(du, dv)| {
                let (xn, yn, _) = target.project(&source.unproject(u + du, v + dv, depth))?;
                Some((xn - x).hypot(yn - y))
            })
            .fold(1.0f64, f64::max);
        let half = 0.5 * reach.min(64.0);
        let (x0, x1) = ((x - half).floor().max(0.0), (x + half).ceil().min(w as f64));
        let (y0, y1) = ((y - half).floor().max(0.0), (y + half).ceil().min(h as f64));
        if x0 >= x1 || y0 >= y1 {
            continue;
        }
        for py in y0 as u32..y1 as u32 {
            for px in x0 as u32..x1 as u32 {
                out.set(px, py, true);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::homm::posed::tests::{camera, render};

    /// Seven views along an arc of the red ball in front of the block wall (the check's scene),
    /// every mask exact but `broken`'s, which lost the ball's left half.
    fn capture(broken: &[usize]) -> (Vec<RgbImage>, Vec<PosedCamera>, Vec<Mask>, MaskPropagation) {
        let cameras: Vec<PosedCamera> = (0..7).map(|i| camera(-1.2 + 0.4 * i as f64)).collect();
        let (images, truths): (Vec<_>, Vec<_>) = cameras.iter().map(render).unzip();
        let object_masks: Vec<Vec<Mask>> = truths
            .iter()
            .enumerate()
            .map(|(v, t)| {
                if !broken.contains(&v) {
                    return vec![t.clone()];
                }
                let (cx, _) = t.centroid().unwrap();
                let (w, h) = t.dimensions();
                vec![Mask::from_fn(w, h, |x, y| {
                    t.get(x as i64, y as i64) && x as f64 >= cx
                })]
            })
            .collect();
        let masks = MaskPropagation {
            view_names: (0..7).map(|i| format!("v{i}.png")).collect(),
            source_index: 3,
            union_masks: object_masks.iter().map(|m| m[0].clone()).collect(),
            object_masks,
            pair_homographies: vec![None; 6],
            view_status: Vec::new(),
            posed: Vec::new(),
            disputed: Vec::new(),
        };
        (images, cameras, truths, masks)
    }

    fn on() -> HullConfig {
        HullConfig {
            enabled: true,
            ..HullConfig::default()
        }
    }

    /// The wall is at depth 6; the ball (centre 3.5, radius 0.5) is looked for from half of it
    /// to twice it, as `posed::depth_range` would give.
    const NEAR_FAR: (f64, f64) = (3.0, 12.0);

    #[test]
    fn a_view_that_lost_half_the_object_gets_it_back_and_exact_views_are_left_alone() {
        let (images, cameras, truths, mut masks) = capture(&[1]);
        let before = masks.object_masks.clone();
        let iou_before = before[1][0].iou(&truths[1]);
        assert!(iou_before < 0.6, "the broken mask: IoU {iou_before:.3}");
        let records = complete_by_hull(&images, &cameras, NEAR_FAR, &mut masks, &on());
        assert_eq!(records.len(), 1);
        let record = &records[0];
        assert!(record.kept_points > 0 && record.kept_points < record.sampled_points);
        assert_eq!(record.added.len(), 1, "{record:?}");
        assert_eq!(record.added[0].view, "v1.png");
        let iou_after = masks.object_masks[1][0].iou(&truths[1]);
        assert!(
            iou_after > 0.9,
            "view 1: IoU {iou_before:.3} -> {iou_after:.3} against the ball"
        );
        assert_eq!(masks.union_masks[1], masks.object_masks[1][0]);
        assert_eq!(masks.disputed.len(), 7);
        assert_eq!(masks.disputed[1].count(), record.added[0].pixels);
        assert!(masks.disputed[1].intersection(&before[1][0]).is_empty());
        for v in (0..7).filter(|&v| v != 1) {
            assert_eq!(masks.object_masks[v], before[v], "view {v} was exact");
            assert!(masks.disputed[v].is_empty());
        }
    }

    /// What the vote's tolerance buys: plain silhouette carving (every view must agree) lets
    /// the broken view carve away the very half it lost, and gives it nothing back.
    #[test]
    fn carving_that_needs_every_view_cannot_restore_a_lost_part() {
        let (images, cameras, _, mut masks) = capture(&[1]);
        let before = masks.object_masks.clone();
        let carving = HullConfig {
            agreement: 1.0,
            ..on()
        };
        let records = complete_by_hull(&images, &cameras, NEAR_FAR, &mut masks, &carving);
        assert!(records[0].added.is_empty(), "{:?}", records[0].added);
        assert_eq!(masks.object_masks, before);
        assert!(masks.disputed.is_empty());
    }

    /// Of what a hull adds, the part coloured like the object stays and the part coloured like
    /// its surroundings goes: a red disc on blue whose mask lost a wedge, and a hull that covers
    /// the wedge and a ring of the background around the disc.
    #[test]
    fn the_colour_check_keeps_what_looks_like_the_object() {
        let (w, h) = (120u32, 100u32);
        let disc = Mask::from_fn(w, h, |x, y| (x as f64 - 60.0).hypot(y as f64 - 50.0) < 25.0);
        let image = RgbImage::from_fn(w, h, |x, y| {
            let shade = ((x * 7 + y * 3) % 5) as f32 * 0.02;
            if disc.get(x as i64, y as i64) {
                ::image::Rgb([0.8 + shade, 0.15, 0.1 + shade])
            } else {
                ::image::Rgb([0.15 + shade, 0.3, 0.75 - shade])
            }
        });
        let wedge = Mask::from_fn(w, h, |x, y| disc.get(x as i64, y as i64) && x < 50);
        let mask = disc.difference(&wedge);
        let hull = disc.dilated(6);
        let added = hull.difference(&mask);
        let kept = explained_by_mask_colours(&image, &mask, &hull, &added, &HullConfig::default());
        let wedge_kept = kept.intersection(&wedge).count() as f64 / wedge.count() as f64;
        let ring = added.difference(&disc);
        let ring_kept = kept.intersection(&ring).count() as f64 / ring.count() as f64;
        assert!(wedge_kept > 0.95, "wedge kept {wedge_kept:.3}");
        assert!(ring_kept < 0.05, "ring kept {ring_kept:.3}");
    }
}
