//! HoMM's masks checked, and where needed carried, by the cameras (`homm.posed`).
//!
//! HoMM needs no poses, which is its point; but `homer remove` and `homer train --prompts` on a
//! posed scene have them, and the homographies fitted from matches are what fails on real
//! captures: between far-apart views of a building the pairs keep 8–11 inliers, a failed pair
//! borrows its neighbour's homography, and the coarse mask lands beside the object (the view
//! keeps it) or off it (the object stays in the view). With the cameras, each object gets a
//! plane, and every view's mask is compared with the source's mask carried through it.
//!
//! **The plane** faces the source camera at the depth where the source's mask, carried into the
//! views whose masks came from a fitted homography and were refined without disagreement,
//! overlaps those masks best, on average over the better-agreeing half of them (a fitted
//! homography can still be wrong for the object: on dtu_scan24 a third of those masks are): a
//! sweep over inverse depth (the caller's near–far range), then a finer sweep around the best. Why one plane facing the source: the mask
//! is all HoMM knows of the object, and a compact object's silhouette moves, to first order,
//! like a plane through its middle; one depth is what a few good masks determine robustly (wrong
//! masks are wrong in different ways and do not agree on a depth), and the segmenter's
//! refinement corrects the shape the plane gets wrong.
//!
//! **The check**: a view whose mask overlaps the carried mask less than `min_iou` (an empty mask
//! included, where the carried one is not) is segmented again from the carried mask as its
//! coarse mask (the same anchor-circle refinement), and the new mask replaces the old only when
//! it overlaps the carried mask better than the old one did and the segmenter refined it (an
//! unrefined carry is the plane's guess, not a segmentation). Views whose carried mask is empty
//! or cannot be formed (the plane behind the camera) keep what HoMM gave them.
//!
//! **Deep objects**: one plane is wrong for an object as deep as it is wide (dtu_scan24's house:
//! from the far views its outline is twice the carried mask, and the check replaced 21 good
//! masks by worse ones). Where the scene's points give the object's relief (the depths of those
//! inside the source's mask), a disagreeing mask is kept when it lies inside the source's mask
//! swept through that relief (where any solid of that depth inside the source's outline
//! projects) and covers the plane's carried mask (`relief_inside`, `relief_cover`): such a mask
//! is what a deep object looks like, and the plane cannot tell it wrong. A mask beside the
//! object, or one of a much larger region, is still checked.

use serde::{Deserialize, Serialize};

use super::hull::{HullConfig, ObjectHull, complete_by_hull};
use super::propagate::segment_from_coarse;
use super::{HommConfig, HommError, HomographyStatus, MaskPropagation, ObjectStatus};
use crate::geometry::warp::warp_mask;
use crate::geometry::{Plane, PosedCamera};
use crate::image::{Mask, RgbImage};
use crate::models::segmenter::Segmenter;

/// Config section `[homm.posed]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PosedCheckConfig {
    /// Check the masks by the cameras when the caller has them (a posed scene).
    pub enabled: bool,
    /// A mask overlapping the source's mask carried through the object's plane less than this
    /// is segmented again from the carried mask.
    pub min_iou: f64,
    /// The plane is trusted only when its carried masks overlap the fitted views' masks at least
    /// this much on average over the better-agreeing half of those views.
    pub min_support_iou: f64,
    /// Steps of the coarse sweep over inverse depth (a finer sweep follows around the best).
    pub depth_steps: usize,
    /// At most this many fitted views (spread over the capture) take part in the sweep.
    pub max_support_views: usize,
    /// Where the scene's points give the object's relief: a disagreeing mask is left as HoMM
    /// gave it when at least this share of it lies inside the source's mask swept through the
    /// relief's depths (where a solid object of that depth projects) ...
    pub relief_inside: f64,
    /// ... and it covers at least this share of the plane's carried mask.
    pub relief_cover: f64,
    /// The masks completed by what most views agree the object covers (`hull`).
    pub hull: HullConfig,
}

impl Default for PosedCheckConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_iou: 0.5,
            min_support_iou: 0.5,
            depth_steps: 48,
            max_support_views: 12,
            relief_inside: 0.7,
            relief_cover: 0.8,
            hull: HullConfig::default(),
        }
    }
}

/// One object's plane and what the check did with it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectPlane {
    pub object: usize,
    /// Depth of the plane in the source camera; `None` when no plane was found (too few fitted
    /// views, or none overlapping well enough): then nothing was checked.
    pub depth: Option<f64>,
    /// Mean IoU of the carried masks with the fitted views' masks at that depth, over the
    /// better-agreeing half of those views (up to half of them may be wrong).
    pub support_iou: f64,
    pub support_views: usize,
    /// Views whose mask overlapped the carried mask less than `min_iou`.
    pub checked: Vec<String>,
    /// Of those, the views whose mask was replaced.
    pub replaced: Vec<String>,
    /// The depths (10th and 90th percentiles) of the scene's points inside the source's mask:
    /// the object's own relief, or what it hides; `None` with fewer than 8 points there.
    #[serde(default)]
    pub relief: Option<(f64, f64)>,
    /// Views whose mask disagreed with the plane but was kept because the object's relief
    /// explains it (see the module documentation).
    #[serde(default)]
    pub explained_by_relief: Vec<String>,
    /// What the hull of the views' agreement added to the masks (`homm.posed.hull`).
    #[serde(default)]
    pub hull: ObjectHull,
}

/// The check as the pipeline runs it (`homer masks`, `homer remove`, `train --prompts`): when
/// `homm.posed.enabled` and every view has a pinhole camera, over the depths of the scene's
/// `points` in the source view ([`depth_range`]), else over `bounds` (the scene's own near/far
/// for the source view, as LLFF gives them: from half the near to 1.5 × the far). Where it cannot
/// run, the log says why and the result is empty.
#[allow(clippy::too_many_arguments)]
pub fn check_where_posed(
    images: &[RgbImage],
    cameras: &[PosedCamera],
    points: &[[f32; 3]],
    bounds: Option<(f64, f64)>,
    masks: &mut MaskPropagation,
    segmenter: &dyn Segmenter,
    config: &HommConfig,
) -> Result<Vec<ObjectPlane>, HommError> {
    if !config.posed.enabled {
        return Ok(Vec::new());
    }
    let why_not = if cameras.len() != masks.view_names.len() {
        Some(format!(
            "{} cameras for {} views",
            cameras.len(),
            masks.view_names.len()
        ))
    } else {
        cameras
            .iter()
            .find(|c| !c.camera.is_pinhole())
            .map(|c| format!("camera {} is not a pinhole", c.camera.id))
    };
    if let Some(why) = why_not {
        tracing::info!("masks not checked by the cameras: {why}");
        return Ok(Vec::new());
    }
    let near_far = depth_range(&cameras[masks.source_index], points)
        .or_else(|| bounds.map(|(near, far)| (0.5 * near, 1.5 * far)));
    let Some(near_far) = near_far else {
        tracing::info!(
            "masks not checked by the cameras: no points or depth bounds for the source view"
        );
        return Ok(Vec::new());
    };
    check_by_cameras(images, cameras, near_far, points, masks, segmenter, config)
}

/// Checks `masks` (HoMM's result on `images`) by `cameras` (one per view, pinhole) and replaces
/// the masks that disagree with the objects' planes (see the module documentation). The planes
/// are looked for between the depths `near_far` in the source camera ([`depth_range`] makes
/// them from the scene's points); nothing is checked (an empty result) without a camera for
/// every view. `points` (the scene's, may be empty) give each object's relief ([`relief`]):
/// a disagreeing mask that the relief explains is left as HoMM gave it (see the module
/// documentation).
pub fn check_by_cameras(
    images: &[RgbImage],
    cameras: &[PosedCamera],
    near_far: (f64, f64),
    points: &[[f32; 3]],
    masks: &mut MaskPropagation,
    segmenter: &dyn Segmenter,
    config: &HommConfig,
) -> Result<Vec<ObjectPlane>, HommError> {
    let cfg = &config.posed;
    let n = masks.view_names.len();
    let source = masks.source_index;
    if cameras.len() != n || images.len() != n {
        return Ok(Vec::new());
    }
    let (w, h) = images[source].dimensions();
    let k = masks.object_masks[source].len();
    let style = segmenter.propagation_prompts();
    let mut planes: Vec<ObjectPlane> = Vec::with_capacity(k);
    // Per view: the objects to segment again, with their carried masks and HoMM's overlap.
    let mut to_segment: Vec<Vec<(usize, Mask, f64)>> = vec![Vec::new(); n];
    for object in 0..k {
        let source_mask = masks.object_masks[source][object].clone();
        let support = support_views(masks, object, cfg.max_support_views);
        let carried_to = |plane: &Plane, v: usize| -> Option<Mask> {
            let hom = cameras[source].plane_homography(&cameras[v], plane)?;
            Some(warp_mask(&source_mask, &hom, w, h))
        };
        let fit = if source_mask.is_empty() || support.is_empty() {
            None
        } else {
            fit_depth(&cameras[source], near_far, cfg.depth_steps, |plane| {
                let ious = support.iter().map(|&v| {
                    carried_to(plane, v).map_or(0.0, |m| m.iou(&masks.object_masks[v][object]))
                });
                mean_of_better_half(ious.collect())
            })
        };
        let mut record = ObjectPlane {
            object,
            depth: None,
            support_iou: fit.map_or(0.0, |f| f.1),
            support_views: support.len(),
            checked: Vec::new(),
            replaced: Vec::new(),
            relief: relief(&cameras[source], &source_mask, points),
            explained_by_relief: Vec::new(),
            hull: ObjectHull::default(),
        };
        let Some((depth, support_iou)) = fit.filter(|f| f.1 >= cfg.min_support_iou) else {
            tracing::info!(
                "object {object}: no plane from the cameras (best support IoU {:.2} over {} views); masks not checked",
                record.support_iou,
                support.len()
            );
            planes.push(record);
            continue;
        };
        record.depth = Some(depth);
        tracing::info!(
            "object {object}: plane at depth {depth:.3} in the source camera (support IoU {support_iou:.2} over {} views)",
            support.len()
        );
        let plane = Plane::facing(&cameras[source], depth);
        for v in (0..n).filter(|&v| v != source) {
            let Some(carried) = carried_to(&plane, v) else {
                continue;
            };
            if carried.count() < config.min_coarse_pixels {
                continue;
            }
            let homm_mask = &masks.object_masks[v][object];
            let iou_before = homm_mask.iou(&carried);
            if iou_before >= cfg.min_iou {
                continue;
            }
            if let Some((front, back)) = record.relief {
                let sweep = (0..RELIEF_STEPS)
                    .filter_map(|i| {
                        let t = i as f64 / (RELIEF_STEPS - 1) as f64;
                        let depth = 1.0 / ((1.0 - t) / front + t / back);
                        carried_to(&Plane::facing(&cameras[source], depth), v)
                    })
                    .fold(Mask::new(w, h), |acc, m| acc.union(&m));
                let inside =
                    homm_mask.intersection(&sweep).count() as f64 / homm_mask.count().max(1) as f64;
                let covered =
                    homm_mask.intersection(&carried).count() as f64 / carried.count().max(1) as f64;
                tracing::debug!(
                    "view {}: object {object}'s mask {inside:.3} inside the relief's sweep, covers {covered:.3} of the plane's",
                    masks.view_names[v],
                );
                if !homm_mask.is_empty()
                    && inside >= cfg.relief_inside
                    && covered >= cfg.relief_cover
                {
                    record.explained_by_relief.push(masks.view_names[v].clone());
                    continue;
                }
            }
            record.checked.push(masks.view_names[v].clone());
            to_segment[v].push((object, carried, iou_before));
        }
        planes.push(record);
    }
    // Each view is prepared for the segmenter once, for all its objects that disagree.
    for (v, objects) in to_segment.into_iter().enumerate() {
        if objects.is_empty() {
            continue;
        }
        let segment_error = |source| HommError::Segment {
            view: masks.view_names[v].clone(),
            source,
        };
        let prepared = segmenter.prepare(&images[v]).map_err(segment_error)?;
        for (object, carried, iou_before) in objects {
            let (mask, refined) =
                segment_from_coarse(prepared.as_ref(), &carried, &style, config, false)
                    .map_err(segment_error)?;
            let iou_carried = mask.iou(&carried);
            tracing::info!(
                "view {}: object {object}'s mask overlaps the plane's {iou_before:.2}; segmented again from it: {iou_carried:.2}",
                masks.view_names[v]
            );
            // A carried mask the segmenter did not refine is the plane's guess, not a
            // segmentation: on dtu_scan24 it replaced good masks (000038, 000039) by a sliver.
            let refined = matches!(refined, ObjectStatus::Refined { .. });
            if refined && iou_carried > iou_before {
                masks.view_status[v].objects[object] = ObjectStatus::Posed {
                    pixels: mask.count(),
                    iou_carried,
                    iou_before,
                };
                masks.object_masks[v][object] = mask;
                planes[object].replaced.push(masks.view_names[v].clone());
            }
        }
    }
    for v in 0..n {
        masks.union_masks[v] = masks.object_masks[v]
            .iter()
            .fold(Mask::new(w, h), |acc, m| acc.union(m));
    }
    // After the segmenter's second look, so the hull votes with the masks as they now are.
    let hulls = complete_by_hull(images, cameras, near_far, masks, &cfg.hull);
    for (plane, hull) in planes.iter_mut().zip(hulls) {
        plane.hull = hull;
    }
    Ok(planes)
}

/// The depths an object seen by `camera` may lie at: from half the 5th percentile to twice the
/// 95th of the depths of the scene's points in its frame (an object stands in front of, or among,
/// what the points saw); `None` with fewer than 8 points in view.
pub fn depth_range(camera: &PosedCamera, points: &[[f32; 3]]) -> Option<(f64, f64)> {
    let (w, h) = (camera.camera.width as f64, camera.camera.height as f64);
    let in_frame = |u: f64, v: f64, _z: f64| u >= 0.0 && v >= 0.0 && u < w && v < h;
    let (near, far) = depth_percentiles(camera, points, in_frame, (0.05, 0.95))?;
    Some((0.5 * near, 2.0 * far))
}

/// Planes across the object's relief a view's mask may agree with instead of the fitted one.
const RELIEF_STEPS: usize = 16;

/// The depths of the scene's points that `camera` sees inside `mask`, 10th and 90th
/// percentiles: a solid object's own front and back where the points are on it (a real
/// building), or the background it hides where they are not (a thin or painted-in object);
/// `None` with fewer than 8 such points. Percentiles, not the extremes, because a few points
/// seen through the object's edge belong to neither.
pub fn relief(camera: &PosedCamera, mask: &Mask, points: &[[f32; 3]]) -> Option<(f64, f64)> {
    let inside =
        |u: f64, v: f64, z: f64| z > 0.0 && u >= 0.0 && v >= 0.0 && mask.get(u as i64, v as i64);
    depth_percentiles(camera, points, inside, (0.1, 0.9))
}

/// The `quantiles` of the depths in `camera` of the points whose projection `(u, v, depth)`
/// `keep` accepts; `None` with fewer than 8 of them.
fn depth_percentiles(
    camera: &PosedCamera,
    points: &[[f32; 3]],
    keep: impl Fn(f64, f64, f64) -> bool,
    quantiles: (f64, f64),
) -> Option<(f64, f64)> {
    let mut depths: Vec<f64> = points
        .iter()
        .filter_map(|p| {
            let world = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let (u, v, z) = camera.project(&world)?;
            keep(u, v, z).then_some(z)
        })
        .collect();
    if depths.len() < 8 {
        return None;
    }
    depths.sort_by(f64::total_cmp);
    let at = |q: f64| depths[((depths.len() - 1) as f64 * q).round() as usize];
    Some((at(quantiles.0), at(quantiles.1)))
}

/// The views whose mask of `object` the plane is fitted to: reached through a fitted homography
/// (its own pair's or a direct fit) and refined without disagreeing with the coarse mask; at
/// most `max` of them, spread evenly over the capture.
fn support_views(masks: &MaskPropagation, object: usize, max: usize) -> Vec<usize> {
    let good: Vec<usize> = masks
        .view_status
        .iter()
        .enumerate()
        .filter(|&(v, st)| {
            v != masks.source_index
                && matches!(
                    st.homography,
                    HomographyStatus::Estimated { .. } | HomographyStatus::Direct { .. }
                )
                && matches!(
                    st.objects.get(object),
                    Some(ObjectStatus::Refined {
                        disagrees: false,
                        ..
                    })
                )
                && !masks.object_masks[v][object].is_empty()
        })
        .map(|(v, _)| v)
        .collect();
    if good.len() <= max || max == 0 {
        return good;
    }
    (0..max)
        .map(|i| good[i * (good.len() - 1) / (max - 1).max(1)])
        .collect()
}

/// The mean of the larger half of `values` (the middle one counted when odd): how well a plane
/// explains the fitted views' masks when up to half of them are wrong, as far-apart views'
/// masks are where the homographies failed quietly.
fn mean_of_better_half(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(|a, b| b.total_cmp(a));
    let half = values.len().div_ceil(2);
    values[..half].iter().sum::<f64>() / half as f64
}

/// The depth in `source` (over `near_far`) whose facing plane scores best, and its score: a
/// sweep of `steps` in inverse depth, then as many again between the best step's neighbours.
fn fit_depth(
    source: &PosedCamera,
    near_far: (f64, f64),
    steps: usize,
    score: impl Fn(&Plane) -> f64,
) -> Option<(f64, f64)> {
    let (near, far) = near_far;
    if !(near > 0.0 && far > near) || steps < 2 {
        return None;
    }
    let sweep = |lo: f64, hi: f64| -> (f64, f64) {
        (0..steps)
            .map(|i| {
                let inverse = lo + (hi - lo) * i as f64 / (steps - 1) as f64;
                let depth = 1.0 / inverse;
                (depth, score(&Plane::facing(source, depth)))
            })
            .fold((far, f64::NEG_INFINITY), |best, c| {
                if c.1 > best.1 { c } else { best }
            })
    };
    let (lo, hi) = (1.0 / far, 1.0 / near);
    let (coarse_depth, _) = sweep(lo, hi);
    let step = (hi - lo) / (steps - 1) as f64;
    let centre = 1.0 / coarse_depth;
    let best = sweep((centre - step).max(lo), (centre + step).min(hi));
    best.1.is_finite().then_some(best)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::homm::ViewStatus;
    use crate::models::segment_builtin::BuiltinSegmenter;
    use crate::scene::{Camera, Pose};
    use nalgebra::{Point3, Vector3};

    const SPHERE: ([f64; 3], f64) = ([0.2, 0.1, 3.5], 0.5);
    const WALL_Z: f64 = 6.0;

    pub(crate) fn camera(x: f64) -> PosedCamera {
        PosedCamera {
            camera: Camera::pinhole(1, 200, 140, 170.0, 170.0, 100.0, 70.0),
            pose: Pose::look_at(
                Point3::new(x, 0.0, 0.0),
                Point3::new(0.0, 0.0, 5.0),
                Vector3::new(0.0, -1.0, 0.0),
            ),
        }
    }

    fn hits_sphere(origin: Point3<f64>, dir: Vector3<f64>) -> bool {
        let (c, r) = (Vector3::from(SPHERE.0), SPHERE.1);
        let oc = origin.coords - c;
        let (a, b, q) = (dir.dot(&dir), 2.0 * oc.dot(&dir), oc.dot(&oc) - r * r);
        b * b - 4.0 * a * q >= 0.0 && -b > 0.0
    }

    /// A red ball in front of a wall of grey-blue blocks, seen by `cam`, and the ball's mask.
    pub(crate) fn render(cam: &PosedCamera) -> (RgbImage, Mask) {
        let (w, h) = (cam.camera.width, cam.camera.height);
        let ray = |x: u32, y: u32| {
            cam.camera
                .ray_direction(&cam.pose, x as f64 + 0.5, y as f64 + 0.5)
        };
        let truth = Mask::from_fn(w, h, |x, y| hits_sphere(cam.pose.center(), ray(x, y)));
        let image = RgbImage::from_fn(w, h, |x, y| {
            if truth.get(x as i64, y as i64) {
                return image::Rgb([0.85, 0.2, 0.15]);
            }
            let d = ray(x, y);
            let t = (WALL_Z - cam.pose.center().z) / d.z;
            let p = cam.pose.center() + d * t;
            let block = ((p.x * 4.0).floor() as i64 * 31 + (p.y * 4.0).floor() as i64 * 17)
                .rem_euclid(7) as f32
                / 7.0;
            image::Rgb([0.2 + 0.4 * block, 0.3 + 0.3 * block, 0.6 - 0.3 * block])
        });
        (image, truth)
    }

    fn status(name: &str, homography: HomographyStatus, pixels: usize) -> ViewStatus {
        ViewStatus {
            view: name.into(),
            homography,
            objects: vec![ObjectStatus::Refined {
                pixels,
                iou_coarse: 0.9,
                radius_px: 10.0,
                radius_rel: 0.5,
                cost: 0.1,
                reacquired: false,
                disagrees: false,
                box_grown: 0,
            }],
            matching_ms: 0.0,
            segmentation_ms: 0.0,
        }
    }

    #[derive(Clone)]
    struct Capture {
        images: Vec<RgbImage>,
        cameras: Vec<PosedCamera>,
        truths: Vec<Mask>,
        masks: MaskPropagation,
        points: Vec<[f32; 3]>,
    }

    impl Capture {
        /// The check with the default configuration over the wall's depth range.
        fn check(&mut self, cameras: &[PosedCamera]) -> Vec<ObjectPlane> {
            let near_far = depth_range(&self.cameras[3], &self.points).unwrap();
            check_by_cameras(
                &self.images,
                cameras,
                near_far,
                &self.points,
                &mut self.masks,
                &BuiltinSegmenter::default(),
                &HommConfig::default(),
            )
            .unwrap()
        }
    }

    /// Seven views along an arc; HoMM's result is exact except in views 0 (the ball left in:
    /// empty mask) and 1 (the mask beside the ball), both reached through failed pairs.
    fn scene() -> Capture {
        let cameras: Vec<PosedCamera> = (0..7).map(|i| camera(-1.2 + 0.4 * i as f64)).collect();
        let (images, truths): (Vec<_>, Vec<_>) = cameras.iter().map(render).unzip();
        let names: Vec<String> = (0..7).map(|i| format!("v{i}.png")).collect();
        let (w, h) = (200, 140);
        let mut object_masks: Vec<Vec<Mask>> = truths.iter().map(|t| vec![t.clone()]).collect();
        object_masks[0][0] = Mask::new(w, h);
        object_masks[1][0] = Mask::from_fn(w, h, |x, y| truths[1].get(x as i64 - 45, y as i64));
        let failed = HomographyStatus::Fallback {
            reason: "only 9 inliers".into(),
            used: "homography of pair 2→3".into(),
        };
        let estimated = HomographyStatus::Estimated {
            matches: 80,
            inliers: 60,
            rms_px: 0.5,
        };
        let view_status = (0..7)
            .map(|v| {
                let kind = match v {
                    3 => HomographyStatus::Source,
                    0 | 1 => failed.clone(),
                    _ => estimated.clone(),
                };
                status(&names[v], kind, object_masks[v][0].count())
            })
            .collect();
        let masks = MaskPropagation {
            view_names: names,
            source_index: 3,
            union_masks: object_masks.iter().map(|m| m[0].clone()).collect(),
            object_masks,
            pair_homographies: vec![None; 6],
            view_status,
            posed: Vec::new(),
            disputed: Vec::new(),
        };
        let points: Vec<[f32; 3]> = (0..400)
            .map(|i| {
                [
                    (i % 20) as f32 * 0.3 - 3.0,
                    (i / 20) as f32 * 0.2 - 2.0,
                    WALL_Z as f32,
                ]
            })
            .collect();
        Capture {
            images,
            cameras,
            truths,
            masks,
            points,
        }
    }

    #[test]
    fn views_that_lost_the_object_get_it_back_from_its_plane_and_good_views_are_left_alone() {
        let mut capture = scene();
        let before = capture.masks.object_masks.clone();
        // The wall is at depth 6: the ball is looked for from half of it to twice it.
        let near_far = depth_range(&capture.cameras[3], &capture.points).unwrap();
        assert!(
            (near_far.0 - 3.0).abs() < 0.1 && (near_far.1 - 12.0).abs() < 0.1,
            "{near_far:?}"
        );
        let cameras = capture.cameras.clone();
        let planes = capture.check(&cameras);
        assert_eq!(planes.len(), 1);
        let plane = &planes[0];
        // The ball's centre is at depth 3.5 (its front at 3.0) along the source's axis.
        let depth = plane.depth.expect("a plane from four exact masks");
        assert!((3.0..=3.7).contains(&depth), "depth {depth}");
        assert!(plane.support_iou > 0.9, "{plane:?}");
        assert_eq!(plane.support_views, 4);
        assert_eq!(plane.checked, vec!["v0.png", "v1.png"]);
        assert_eq!(plane.replaced, vec!["v0.png", "v1.png"]);
        let masks = &capture.masks;
        for v in [0, 1] {
            let iou = masks.object_masks[v][0].iou(&capture.truths[v]);
            assert!(iou > 0.85, "view {v}: IoU {iou:.3} against the ball");
            assert!(matches!(
                masks.view_status[v].objects[0],
                ObjectStatus::Posed { .. }
            ));
            assert_eq!(masks.union_masks[v], masks.object_masks[v][0]);
        }
        for (v, (now, was)) in masks.object_masks.iter().zip(&before).enumerate().skip(2) {
            assert_eq!(now, was, "view {v} was right and is kept");
        }
    }

    /// The hull runs inside the check when it is on, and its record comes with the plane's.
    #[test]
    fn the_check_completes_the_masks_by_the_hull_only_when_asked() {
        for enabled in [false, true] {
            let mut capture = scene();
            let near_far = depth_range(&capture.cameras[3], &capture.points).unwrap();
            let mut config = HommConfig::default();
            config.posed.hull.enabled = enabled;
            let planes = check_by_cameras(
                &capture.images,
                &capture.cameras.clone(),
                near_far,
                &capture.points,
                &mut capture.masks,
                &BuiltinSegmenter::default(),
                &config,
            )
            .unwrap();
            assert_eq!(planes[0].hull.sampled_points > 0, enabled, "{planes:?}");
            assert_eq!(
                capture.masks.disputed.is_empty(),
                planes[0].hull.added.is_empty()
            );
        }
    }

    /// A deep object (points inside the source's mask from depth 2 to 12, as a building seen
    /// from its front) whose far view's mask is right but matches no single plane: that mask
    /// lies inside the source's mask swept through the relief and covers the plane's, so it is
    /// kept; the masks that lost the ball are still segmented again.
    #[test]
    fn a_mask_a_deep_object_explains_is_kept_and_lost_ones_are_still_fixed() {
        let mut capture = scene();
        let source = capture.cameras[3].clone();
        let centre = Point3::from(Vector3::from(SPHERE.0));
        let direction = (centre - source.pose.center()).normalize();
        for i in 0..80 {
            let p = source.pose.center() + direction * (2.0 + 0.125 * i as f64);
            capture.points.push([p.x as f32, p.y as f32, p.z as f32]);
        }
        let source_mask = capture.masks.object_masks[3][0].clone();
        let (front, back) = relief(&source, &source_mask, &capture.points).unwrap();
        assert!(front < 3.6 && back > 8.0, "relief {front}..{back}");
        // View 6's mask: the ball's silhouette swept over most of the relief, the outline of
        // a solid that deep.
        let carried_at = |depth: f64| {
            let hom = source
                .plane_homography(&capture.cameras[6], &Plane::facing(&source, depth))
                .unwrap();
            warp_mask(&source_mask, &hom, 200, 140)
        };
        let deep = (0..=12)
            .map(|i| carried_at(front + 0.05 + (back - front - 0.1) * i as f64 / 12.0))
            .fold(Mask::new(200, 140), |acc, m| acc.union(&m));
        assert!(
            deep.iou(&carried_at(3.5)) < 0.5,
            "a mask the plane check disagrees with"
        );
        capture.masks.object_masks[6][0] = deep.clone();
        let mut without_points = capture.clone();
        let cameras = capture.cameras.clone();
        let plane = capture.check(&cameras).remove(0);
        assert_eq!(plane.explained_by_relief, vec!["v6.png"], "{plane:?}");
        assert_eq!(capture.masks.object_masks[6][0], deep);
        assert_eq!(plane.replaced, vec!["v0.png", "v1.png"], "{plane:?}");
        // Without the points on the ball the relief is the wall's alone (depth 6), which does
        // not explain view 6's mask: it is checked too.
        without_points
            .points
            .retain(|p| (p[2] as f64 - WALL_Z).abs() < 1e-6);
        let plane = without_points.check(&cameras).remove(0);
        assert!(plane.relief.is_some(), "the wall behind the ball");
        assert!(plane.checked.iter().any(|v| v == "v6.png"), "{plane:?}");
    }

    #[test]
    fn without_a_plane_the_fitted_views_agree_on_nothing_is_checked() {
        let mut capture = scene();
        // The fitted views' masks moved to random places: no depth explains them.
        let (w, h) = (200, 140);
        for (v, dx) in [(2, -60i64), (4, 50), (5, -20), (6, 70)] {
            let moved = &capture.masks.object_masks[v][0];
            let shifted = Mask::from_fn(w, h, |x, y| moved.get(x as i64 - dx, y as i64 + dx / 2));
            capture.masks.object_masks[v][0] = shifted;
        }
        let before = capture.masks.object_masks.clone();
        let cameras = capture.cameras.clone();
        let planes = capture.check(&cameras);
        assert_eq!(planes[0].depth, None, "{:?}", planes[0]);
        assert!(planes[0].support_iou < 0.5);
        assert_eq!(capture.masks.object_masks, before);
        // No camera for every view: nothing runs.
        assert!(capture.check(&cameras[..3]).is_empty());
    }
}
