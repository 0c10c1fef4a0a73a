//! The multi-view fill: every view's masked pixels, filled in the order that wastes least.
//!
//! For each view, cheapest-to-trust first:
//! 1. **Real background from other views** (beyond the paper, switch `background_from_views`):
//!    another view whose unmasked pixels land in this view's mask through the composed pair
//!    homographies shows what really was behind the object. Candidates are judged by how well
//!    they agree with this view on a ring just outside the mask (a misaligned or differently
//!    exposed view disagrees there), the best-agreeing ones fill first. Candidates are the views
//!    1, 2, 4, 8, … steps away on both sides: near views are best aligned, far ones see behind
//!    the object from further aside, and the doubling keeps the number of warps logarithmic.
//! 2. **Warping-based propagation** (the paper, `propagation = "warp"`, alias `"homography"`):
//!    the previous view's inpainted result, warped through the pair homography, fills what is
//!    still empty, so the invented content is consistent from view to view. Views go outward
//!    from the source view in both directions; every `key_view_every` views one is inpainted
//!    afresh instead, so warping error does not accumulate. With `propagation = "depth"` and the
//!    views' cameras and the scene's points given ([`FillGeometry`]), every warp (this one and
//!    step 1's) goes through the depth of the hidden surface instead ([`super::depth`]), and the
//!    source view's fill is carried to each view directly, then the previous view's: no error
//!    accumulates, so no key views; a view whose hole has too few points around it keeps the
//!    homography path. A carrier whose whole view, carried the same way, disagrees with this view
//!    on the ring around the hole (`depth.carry_max_ring_error`) is refused: from this side the
//!    hole's surface is not the one the carrier's fill lies on, and its fill would land as a smear.
//!    Carried fills are read bicubically by default (`carried_fill_interpolation`): bilinear
//!    resampling would average away a third of the fill's finest texture at every carry.
//! 3. **The inpainter** invents what is left. In the source view and key views the objects are
//!    removed one after another (`source_mode = "sequential"`) or in one pass (`"merged"`).
//!
//! Pasted pixels go through [`seamless_paste`](super::blend::seamless_paste) so no seam shows.
//! Each view reports how many of its masked pixels came from where.

use std::time::Instant;

use serde::Serialize;

use super::blend::seamless_paste;
use super::depth::{
    FillGeometry, HoleDepth, hole_depth, on_source_surface, warp_mask_by_depth, warp_rgb_by_depth,
};
use super::{InpaintConfig, InpaintError, Inpainter, Propagation, SourceMode};
use crate::geometry::Homography;
use crate::geometry::warp::{warp_mask, warp_rgb_interpolated};
use crate::image::sample::Interpolation;
use crate::image::{Mask, RgbImage};

/// What the multi-view fill consumes: the views in order with their masks and the homographies
/// between neighbours (the fields of HoMM's `MaskPropagation`, borrowed).
#[derive(Clone, Copy, Debug)]
pub struct ViewSet<'a> {
    pub images: &'a [RgbImage],
    pub view_names: &'a [String],
    pub source_index: usize,
    /// `[view][object]`.
    pub object_masks: &'a [Vec<Mask>],
    /// `[view]`: the pixels to fill.
    pub union_masks: &'a [Mask],
    /// `[i]`: view i → view i + 1.
    pub pair_homographies: &'a [Option<Homography>],
    /// Cameras and points, for `propagation = "depth"`; without them that mode uses homographies.
    pub geometry: Option<&'a FillGeometry>,
}

/// How a view's content was produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FillRole {
    /// The view the user prompted; inpainted afresh.
    Source,
    /// Inpainted afresh to stop warping error from accumulating (or because the homography
    /// from the previous view is missing).
    Key,
    /// Filled by warping the previous view's result.
    Propagated,
    /// Inpainted on its own (`propagation = "per_view"`).
    Independent,
}

/// Where one view's masked pixels came from.
#[derive(Clone, Debug, Serialize)]
pub struct ViewFillReport {
    pub view: String,
    pub role: FillRole,
    pub mask_px: usize,
    /// Real background from other views, with the views used and how many pixels each gave.
    pub from_background_px: usize,
    pub background_sources: Vec<(String, usize)>,
    /// Warped from the previous view's result (with `propagation = "depth"`: the source view's,
    /// then the previous one's).
    pub from_previous_px: usize,
    pub previous_view: Option<String>,
    /// How other views' pixels were brought into this one: "homography" or "depth".
    pub carried_by: &'static str,
    /// With `propagation = "depth"`: the 4-px cells with a point that the hole's depth rests on
    /// (`None`: no depth, the view kept the homography path).
    pub depth_support: Option<usize>,
    /// With `inpaint.depth.shared_surface`: pixels of the hole and its band whose depth is where
    /// their rays meet the source view's hidden surface.
    pub on_source_surface_px: Option<usize>,
    /// Per view whose fill was carried here by depth: the mean absolute colour difference
    /// between that view, carried the same way, and this one on the ring around the hole
    /// (`None`: too little of the ring to judge), and whether it was refused for exceeding
    /// `inpaint.depth.carry_max_ring_error`.
    pub carry_checks: Vec<CarryCheck>,
    /// Invented by the inpainter.
    pub invented_px: usize,
    pub fraction_invented: f64,
    pub seconds: f64,
}

/// How well a view carried by depth agrees with the view it is carried into, around the hole.
#[derive(Clone, Debug, Serialize)]
pub struct CarryCheck {
    pub from: String,
    pub ring_error: Option<f32>,
    pub refused: bool,
}

/// The filled views and their reports, in the input order.
#[derive(Clone, Debug)]
pub struct MultiViewFill {
    pub images: Vec<RgbImage>,
    pub reports: Vec<ViewFillReport>,
    /// With `propagation = "depth"`: each view's hole depth, where it could be estimated.
    pub depths: Vec<Option<HoleDepth>>,
    /// `[view]`: the pixels the inpainter invented there (neither real background from other
    /// views nor carried from another view's fill).
    pub invented: Vec<Mask>,
}

impl MultiViewFill {
    /// `[view]`: what the inpainter invented in every view but `source` (empty there), for
    /// `inpaint.ignore_invented`.
    pub fn invented_outside(&self, source: usize) -> Vec<Mask> {
        (self.invented.iter().enumerate())
            .map(|(v, m)| match v == source {
                true => Mask::new(m.width(), m.height()),
                false => m.clone(),
            })
            .collect()
    }
}

/// How pixels of one view are carried into another.
#[derive(Clone, Copy, Debug)]
enum Carry {
    Homography(Homography),
    /// Through the destination view's hole depth and both cameras.
    Depth,
}

impl ViewSet<'_> {
    fn check(&self) -> Result<(), InpaintError> {
        let n = self.images.len();
        let bad = |what: String| Err(InpaintError::Input(what));
        if self.view_names.len() != n || self.union_masks.len() != n || self.object_masks.len() != n
        {
            return bad(format!(
                "{n} images but {} names, {} union masks, {} object-mask lists",
                self.view_names.len(),
                self.union_masks.len(),
                self.object_masks.len()
            ));
        }
        if n > 0 && self.pair_homographies.len() != n - 1 {
            return bad(format!(
                "{n} views need {} pair homographies, got {}",
                n - 1,
                self.pair_homographies.len()
            ));
        }
        if n > 0 && self.source_index >= n {
            return bad(format!("source view {} of {n}", self.source_index));
        }
        for (i, image) in self.images.iter().enumerate() {
            let name = &self.view_names[i];
            let masks = std::iter::once(&self.union_masks[i]).chain(&self.object_masks[i]);
            for mask in masks {
                if mask.dimensions() != image.dimensions() {
                    return bad(format!(
                        "view {name}: image {:?} but mask {:?}",
                        image.dimensions(),
                        mask.dimensions()
                    ));
                }
            }
        }
        Ok(())
    }

    /// The homography from view `a` to view `b`, composed along the chain of neighbours;
    /// `None` when a link is missing or not invertible.
    pub fn chain(&self, a: usize, b: usize) -> Option<Homography> {
        if a == b {
            return Some(Homography::identity());
        }
        let (lo, hi) = (a.min(b), a.max(b));
        let mut h = Homography::identity();
        for link in &self.pair_homographies[lo..hi] {
            h = h.compose(link.as_ref()?);
        }
        if a < b { Some(h) } else { h.inverse() }
    }
}

/// Fills every view; see the module header for the order. Views are processed outward from the
/// source view.
pub fn fill_views(
    set: &ViewSet,
    inpainter: &dyn Inpainter,
    config: &InpaintConfig,
) -> Result<MultiViewFill, InpaintError> {
    set.check()?;
    let n = set.images.len();
    let depths = hole_depths(set, config);
    let mut images: Vec<Option<RgbImage>> = vec![None; n];
    let mut reports: Vec<Option<ViewFillReport>> = vec![None; n];
    let mut invented: Vec<Option<Mask>> = vec![None; n];
    let s = set.source_index;
    let order: Vec<(usize, Option<usize>)> = std::iter::once((s, None))
        .chain((s + 1..n).map(|v| (v, Some(v - 1))))
        .chain((0..s).rev().map(|v| (v, Some(v + 1))))
        .collect();
    let bar = crate::progress::bar(n as u64, "inpaint");
    for (v, previous) in order {
        let start = Instant::now();
        let distance = v.abs_diff(s);
        let by_depth = depths[v].is_some();
        let is_key =
            !by_depth && config.key_view_every > 0 && distance % config.key_view_every == 0;
        let carriers: Vec<(usize, Carry)> = match (config.propagation, previous) {
            (Propagation::PerView, _) | (_, None) => Vec::new(),
            // The source's fill directly, then the previous view's for what it does not see.
            (_, Some(p)) if by_depth => {
                let mut from = vec![(s, Carry::Depth)];
                if p != s {
                    from.push((p, Carry::Depth));
                }
                from
            }
            (_, Some(_)) if is_key => Vec::new(),
            (_, Some(p)) => match set.chain(p, v) {
                Some(h) => vec![(p, Carry::Homography(h))],
                None => {
                    tracing::warn!(
                        view = %set.view_names[v],
                        "no homography from the previous view; inpainting it afresh"
                    );
                    Vec::new()
                }
            },
        };
        let role = match (v == s, config.propagation, carriers.is_empty()) {
            (true, _, _) => FillRole::Source,
            (false, Propagation::PerView, _) => FillRole::Independent,
            (false, _, false) => FillRole::Propagated,
            (false, _, true) => FillRole::Key,
        };
        let carried: Vec<(usize, Carry, &RgbImage)> = carriers
            .into_iter()
            .map(|(p, carry)| {
                let image = images[p]
                    .as_ref()
                    .expect("views are filled outward, so the previous one is done");
                (p, carry, image)
            })
            .collect();
        let (image, mut report, made_up) =
            fill_one(set, &depths, v, role, &carried, inpainter, config)?;
        report.seconds = start.elapsed().as_secs_f64();
        tracing::debug!(view = %report.view, role = ?report.role, invented = report.invented_px, "filled");
        images[v] = Some(image);
        reports[v] = Some(report);
        invented[v] = Some(made_up);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(MultiViewFill {
        images: images.into_iter().flatten().collect(),
        reports: reports.into_iter().flatten().collect(),
        depths,
        invented: invented.into_iter().flatten().collect(),
    })
}

/// Each view's hole depth when `propagation = "depth"` and the geometry allows it.
fn hole_depths(set: &ViewSet, config: &InpaintConfig) -> Vec<Option<HoleDepth>> {
    let n = set.images.len();
    if config.propagation != Propagation::Depth {
        return vec![None; n];
    }
    let Some(geometry) = set.geometry else {
        tracing::info!(
            "propagation = depth without the views' poses: carrying fills by homography"
        );
        return vec![None; n];
    };
    if let Some(why) = geometry.unusable_because(n) {
        tracing::warn!("propagation = depth: {why}; carrying fills by homography");
        return vec![None; n];
    }
    use rayon::prelude::*;
    let depths: Vec<Option<HoleDepth>> = (0..n)
        .into_par_iter()
        .map(|v| {
            let hole = &set.union_masks[v];
            if hole.is_empty() {
                return None;
            }
            hole_depth(&geometry.cameras[v], hole, &geometry.points, &config.depth)
        })
        .collect();
    let s = set.source_index;
    let depths = match depths[s].clone() {
        Some(source) if config.depth.shared_surface => depths
            .into_par_iter()
            .enumerate()
            .map(|(v, own)| match own {
                Some(own) if v != s => Some(on_source_surface(
                    &own,
                    &geometry.cameras[v],
                    &source,
                    &geometry.cameras[s],
                )),
                other => other,
            })
            .collect(),
        _ => depths,
    };
    let without = (0..n)
        .filter(|&v| depths[v].is_none() && !set.union_masks[v].is_empty())
        .count();
    if without > 0 {
        tracing::warn!(
            views = without,
            "too few points around the hole: those views carry fills by homography"
        );
    }
    depths
}

/// View `from`'s `image` seen from view `to`, with where it is defined.
fn carry_rgb(
    set: &ViewSet,
    depths: &[Option<HoleDepth>],
    carry: Carry,
    (from, to): (usize, usize),
    image: &RgbImage,
    interpolation: Interpolation,
) -> (RgbImage, Mask) {
    let (w, h) = set.images[to].dimensions();
    match (carry, set.geometry, &depths[to]) {
        (Carry::Depth, Some(g), Some(depth)) => warp_rgb_by_depth(
            image,
            &g.cameras[from],
            &g.cameras[to],
            depth,
            interpolation,
        ),
        (Carry::Homography(hom), _, _) => warp_rgb_interpolated(image, &hom, w, h, interpolation),
        _ => (RgbImage::new(w, h), Mask::new(w, h)),
    }
}

/// [`carry_rgb`] for a mask.
fn carry_mask(
    set: &ViewSet,
    depths: &[Option<HoleDepth>],
    carry: Carry,
    from: usize,
    to: usize,
    mask: &Mask,
) -> Mask {
    let (w, h) = set.images[to].dimensions();
    match (carry, set.geometry, &depths[to]) {
        (Carry::Depth, Some(g), Some(depth)) => {
            warp_mask_by_depth(mask, &g.cameras[from], &g.cameras[to], depth)
        }
        (Carry::Homography(hom), _, _) => warp_mask(mask, &hom, w, h),
        _ => Mask::new(w, h),
    }
}

fn fill_one(
    set: &ViewSet,
    depths: &[Option<HoleDepth>],
    v: usize,
    role: FillRole,
    carried: &[(usize, Carry, &RgbImage)],
    inpainter: &dyn Inpainter,
    config: &InpaintConfig,
) -> Result<(RgbImage, ViewFillReport, Mask), InpaintError> {
    let image = &set.images[v];
    let mask = &set.union_masks[v];
    let mut report = ViewFillReport {
        view: set.view_names[v].clone(),
        role,
        mask_px: mask.count(),
        from_background_px: 0,
        background_sources: Vec::new(),
        from_previous_px: 0,
        previous_view: None,
        carried_by: if depths[v].is_some() {
            "depth"
        } else {
            "homography"
        },
        depth_support: depths[v].as_ref().map(|d| d.support),
        on_source_surface_px: depths[v]
            .as_ref()
            .filter(|_| config.depth.shared_surface && v != set.source_index)
            .map(|d| d.on_source_surface),
        carry_checks: Vec::new(),
        invented_px: 0,
        fraction_invented: 0.0,
        seconds: 0.0,
    };
    let mut result = image.clone();
    let mut empty = mask.clone();
    if empty.is_empty() {
        return Ok((result, report, empty));
    }

    // The ring just outside the hole, on which carried pixels are judged against this view.
    let ring = mask.dilated(config.ring_px.max(1)).difference(mask);
    if config.background_from_views {
        for candidate in background_candidates(set, depths, v, &ring, config) {
            let region = empty.intersection(&candidate.usable);
            let got = region.count();
            if got == 0 {
                continue;
            }
            let ring_ok = candidate.usable.intersection(&empty.inverted());
            result = seamless_paste(
                &result,
                &candidate.warped,
                &region,
                &ring_ok,
                config.ring_px,
            );
            empty = empty.difference(&region);
            report.from_background_px += got;
            report
                .background_sources
                .push((set.view_names[candidate.view].clone(), got));
            if empty.is_empty() {
                break;
            }
        }
    }

    for &(p, carry, prev_image) in carried {
        if empty.is_empty() {
            break;
        }
        let (warped, valid) = carry_rgb(
            set,
            depths,
            carry,
            (p, v),
            prev_image,
            config.carried_fill_interpolation,
        );
        // A surface carried from a view far aside can be one the hole's surroundings here do
        // not lie on (another face of the scene is behind the object from this side): the
        // carrier's own surroundings then land beside this view's and disagree with them.
        if matches!(carry, Carry::Depth) {
            let ring_error = ring_error(&warped, image, &ring.intersection(&valid), ring.count());
            let refused = ring_error.is_some_and(|e| e > config.depth.carry_max_ring_error);
            report.carry_checks.push(CarryCheck {
                from: set.view_names[p].clone(),
                ring_error,
                refused,
            });
            if refused {
                continue;
            }
        }
        let region = empty.intersection(&valid);
        let ring_ok = valid.intersection(&empty.inverted());
        let got = region.count();
        report.from_previous_px += got;
        report
            .previous_view
            .get_or_insert_with(|| set.view_names[p].clone());
        if got > 0 {
            result = seamless_paste(&result, &warped, &region, &ring_ok, config.ring_px);
            empty = empty.difference(&region);
        }
    }

    report.invented_px = empty.count();
    let invented = empty.clone();
    if !empty.is_empty() {
        let fresh = matches!(
            role,
            FillRole::Source | FillRole::Key | FillRole::Independent
        );
        if fresh && config.source_mode == SourceMode::Sequential {
            for object in &set.object_masks[v] {
                let region = object.intersection(&empty);
                if !region.is_empty() {
                    result = inpainter.inpaint(&result, &region)?;
                    empty = empty.difference(&region);
                }
            }
        }
        if !empty.is_empty() {
            result = inpainter.inpaint(&result, &empty)?;
        }
    }
    report.fraction_invented = if report.mask_px == 0 {
        0.0
    } else {
        report.invented_px as f64 / report.mask_px as f64
    };
    Ok((result, report, invented))
}

/// Another view warped into this one, with the pixels of it that show real background.
struct BackgroundCandidate {
    view: usize,
    warped: RgbImage,
    usable: Mask,
    ring_error: f32,
}

/// The views 1, 2, 4, … steps away that agree with view `v` on `ring`, the ring around its mask,
/// best first.
fn background_candidates(
    set: &ViewSet,
    depths: &[Option<HoleDepth>],
    v: usize,
    ring: &Mask,
    config: &InpaintConfig,
) -> Vec<BackgroundCandidate> {
    let n = set.images.len();
    let image = &set.images[v];
    let mask = &set.union_masks[v];
    let ring_px = ring.count();
    let mut views = Vec::new();
    let mut step = 1usize;
    while step < n {
        if v + step < n {
            views.push(v + step);
        }
        if step <= v {
            views.push(v - step);
        }
        step *= 2;
    }
    let mut found = Vec::new();
    for u in views {
        let carry = if depths[v].is_some() {
            Carry::Depth
        } else {
            match set.chain(u, v) {
                Some(h_uv) => Carry::Homography(h_uv),
                None => continue,
            }
        };
        let (warped, valid) = carry_rgb(
            set,
            depths,
            carry,
            (u, v),
            &set.images[u],
            // Bicubic here measured worse on dtu_scan24's full image (docs/BENCHMARKS.md).
            Interpolation::Bilinear,
        );
        let object = carry_mask(
            set,
            depths,
            carry,
            u,
            v,
            &set.union_masks[u].dilated(config.background_mask_margin_px),
        );
        let usable = valid.difference(&object);
        if usable.intersection(mask).is_empty() {
            continue;
        }
        // Judge alignment on the ring only where this candidate shows background.
        let Some(ring_error) = ring_error(&warped, image, &ring.intersection(&usable), ring_px)
        else {
            continue;
        };
        if ring_error <= config.background_max_ring_error {
            found.push(BackgroundCandidate {
                view: u,
                warped,
                usable,
                ring_error,
            });
        }
    }
    found.sort_by(|a, b| a.ring_error.total_cmp(&b.ring_error));
    found
}

/// Mean absolute colour difference (over channels, colours in [0, 1]) between `warped` and
/// `image` on `judged`, part of a ring of `ring_px` pixels; `None` when `judged` is under a quarter
/// of the ring (or 16 pixels), so that a sliver cannot vouch for the whole view.
fn ring_error(warped: &RgbImage, image: &RgbImage, judged: &Mask, ring_px: usize) -> Option<f32> {
    let judged_px = judged.count();
    if judged_px < 16.max(ring_px / 4) {
        return None;
    }
    let mut sum = 0.0f64;
    for (x, y, p) in warped.enumerate_pixels() {
        if judged.get(x as i64, y as i64) {
            let q = image.get_pixel(x, y);
            sum += (0..3).map(|c| (p[c] - q[c]).abs() as f64).sum::<f64>() / 3.0;
        }
    }
    Some((sum / judged_px as f64) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inpaint::{PatchMatchInpainter, SourceMode};
    use crate::synth::planar::{PlanarParams, planar_scene};

    fn small() -> crate::synth::planar::PlanarScene {
        planar_scene(&PlanarParams {
            width: 96,
            height: 72,
            views: 7,
            ..Default::default()
        })
    }

    #[test]
    fn chain_composes_and_inverts_pair_homographies() {
        let scene = small();
        let objects: Vec<Vec<Mask>> = scene.masks.iter().map(|m| vec![m.clone()]).collect();
        let set = ViewSet {
            images: &scene.images,
            view_names: &scene.view_names,
            source_index: 3,
            object_masks: &objects,
            union_masks: &scene.masks,
            pair_homographies: &scene.pair_homographies,
            geometry: None,
        };
        let forward = set.chain(1, 4).unwrap();
        let back = set.chain(4, 1).unwrap();
        let (x, y) = forward.apply(30.0, 20.0).unwrap();
        let (bx, by) = back.apply(x, y).unwrap();
        assert!((bx - 30.0).abs() < 1e-9 && (by - 20.0).abs() < 1e-9);
        let step = scene.pair_homographies[1]
            .unwrap()
            .compose(&scene.pair_homographies[2].unwrap())
            .compose(&scene.pair_homographies[3].unwrap());
        let (sx, sy) = step.apply(30.0, 20.0).unwrap();
        assert!((sx - x).abs() < 1e-9 && (sy - y).abs() < 1e-9);
    }

    /// Roles follow the schedule: the source, key views every n steps outward, a view whose
    /// homography is missing inpainted afresh; both source modes fill every masked pixel.
    #[test]
    fn roles_follow_the_key_view_schedule_and_missing_links() {
        let scene = small();
        let objects: Vec<Vec<Mask>> = scene.masks.iter().map(|m| vec![m.clone()]).collect();
        let mut links = scene.pair_homographies.clone();
        links[0] = None; // view 0 → 1 unknown
        let set = ViewSet {
            images: &scene.images,
            view_names: &scene.view_names,
            source_index: 3,
            object_masks: &objects,
            union_masks: &scene.masks,
            pair_homographies: &links,
            geometry: None,
        };
        let inpainter = PatchMatchInpainter::default();
        for source_mode in [SourceMode::Sequential, SourceMode::Merged] {
            let config = InpaintConfig {
                key_view_every: 2,
                background_from_views: false,
                source_mode,
                ..Default::default()
            };
            let fill = fill_views(&set, &inpainter, &config).unwrap();
            let roles: Vec<FillRole> = fill.reports.iter().map(|r| r.role).collect();
            use FillRole::*;
            assert_eq!(
                roles,
                [Key, Key, Propagated, Source, Propagated, Key, Propagated]
            );
            for (v, r) in fill.reports.iter().enumerate() {
                assert_eq!(r.from_previous_px + r.invented_px, r.mask_px, "{r:?}");
                // The invented pixels are kept as a mask inside the hole: all of a fresh
                // view's hole, none of a propagated one's that its neighbour covered.
                let invented = &fill.invented[v];
                assert_eq!(invented.count(), r.invented_px, "{r:?}");
                assert!(invented.difference(&scene.masks[v]).is_empty());
                if matches!(r.role, Key | Source) {
                    assert_eq!(invented, &scene.masks[v]);
                }
            }
            let outside = fill.invented_outside(3);
            assert!(outside[3].is_empty() && !fill.invented[3].is_empty());
            assert_eq!(outside[5], fill.invented[5]);
            assert!(!outside[5].is_empty(), "key view 5 invents its hole");
        }
    }

    #[test]
    fn inconsistent_inputs_are_errors() {
        let scene = small();
        let objects: Vec<Vec<Mask>> = scene.masks.iter().map(|m| vec![m.clone()]).collect();
        let set = ViewSet {
            images: &scene.images,
            view_names: &scene.view_names[1..],
            source_index: 3,
            object_masks: &objects,
            union_masks: &scene.masks,
            pair_homographies: &scene.pair_homographies,
            geometry: None,
        };
        let err = fill_views(
            &set,
            &PatchMatchInpainter::default(),
            &InpaintConfig::default(),
        );
        assert!(matches!(err, Err(InpaintError::Input(_))));
    }
}
