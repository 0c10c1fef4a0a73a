//! Which masked pixels another view saw (`inpaint.seen`): the part of a hole that needs no
//! invention.
//!
//! An object hides a different part of the scene from every viewpoint, so on a capture with
//! parallax much of what one view's mask covers is in plain sight in others. A first
//! reconstruction trained with every view's masked pixels ignored (the caller trains it; see
//! `pipeline::reveal`) puts a surface behind each mask from those other views alone. A pixel of
//! view v's mask counts as *seen* when the point that reconstruction renders there projects into
//! at least `min_views` other views outside their (grown) masks, in their frame, and is the first
//! surface they see along that ray (their rendered depth agrees with the point's within
//! `depth_tolerance`, relative). What is seen is trained from the photographs that see it; only
//! the rest is left to the inpainter, which then fills a smaller hole with more real context.
//!
//! Why rendered depths rather than the scene's points: the points are sparse exactly where the
//! object stood (they were matched around it), and the test needs the first surface along each
//! ray of every view, which is what a depth render is. Why a depth test rather than the first
//! reconstruction's opacity: a surface that is opaque behind the mask may still have been
//! invented by densification from the surroundings; one that other views' unmasked rays end on
//! was trained by them.

use serde::{Deserialize, Serialize};

use crate::geometry::PosedCamera;
use crate::image::Mask;
use crate::image::depth::DepthMap;

/// Config section `[inpaint.seen]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeenConfig {
    /// Reconstruct first and leave to the inpainter only what no other view saw; needs the
    /// views' cameras (a training run: `homer train --prompts`, the demo). Off: on the box
    /// benchmark's fern and dtu_scan24 the rest of each hole was filled worse next to the
    /// reconstruction's blurred colours and the box lost 0.4–1.4 dB (docs/BENCHMARKS.md).
    pub enabled: bool,
    /// Steps of the first reconstruction (a splat run with `[gs]`'s settings otherwise).
    pub steps: u64,
    /// The masks grow by this many pixels before their pixels are ignored in the first
    /// reconstruction and before a view's mask stops it from vouching for a point: a mask a
    /// little tight leaves the object's edge outside it.
    pub margin_px: u32,
    /// A masked pixel is seen when at least this many other views see its point.
    pub min_views: usize,
    /// Another view sees the point when its rendered depth there is within this fraction of the
    /// point's depth in it.
    pub depth_tolerance: f32,
    /// Seen regions are opened, and the rest closed, by this radius, so that neither the
    /// inpainter nor the trainer gets a speckle.
    pub clean_px: u32,
    /// The final training ignores the seen pixels (the photographs that saw them train them);
    /// off, it trains them on the first reconstruction's colours, as the inpainter saw them.
    pub ignore_seen: bool,
}

impl Default for SeenConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            steps: 1000,
            margin_px: 3,
            min_views: 2,
            depth_tolerance: 0.03,
            clean_px: 1,
            ignore_seen: true,
        }
    }
}

/// For each view, the pixels of `masks[v]` that other views see (see the module header).
/// `depths[v]` is the first reconstruction's depth render of view v; all three slices are in the
/// same view order. A view whose depth map does not match its mask's size sees nothing and is
/// seen by no other view.
pub fn seen_elsewhere(
    cameras: &[PosedCamera],
    depths: &[DepthMap],
    masks: &[Mask],
    config: &SeenConfig,
) -> Vec<Mask> {
    let n = masks.len().min(cameras.len()).min(depths.len());
    let usable = |v: usize| {
        depths[v].width == masks[v].width()
            && depths[v].height == masks[v].height()
            && depths[v].depth.len() == (masks[v].width() * masks[v].height()) as usize
    };
    let blocked: Vec<Mask> = masks.iter().map(|m| m.dilated(config.margin_px)).collect();
    let tolerance = config.depth_tolerance as f64;
    (0..masks.len())
        .map(|v| {
            let mask = &masks[v];
            if v >= n || !usable(v) || mask.is_empty() {
                return Mask::new(mask.width(), mask.height());
            }
            let w = mask.width();
            let raw = Mask::from_fn(w, mask.height(), |x, y| {
                if !mask.get(x as i64, y as i64) {
                    return false;
                }
                let Some(z) = depths[v].depth[(y * w + x) as usize] else {
                    return false;
                };
                let point = cameras[v].unproject(x as f64 + 0.5, y as f64 + 0.5, z as f64);
                let seeing = (0..n)
                    .filter(|&u| u != v && usable(u))
                    .filter(|&u| sees(&cameras[u], &depths[u], &blocked[u], &point, tolerance))
                    .take(config.min_views)
                    .count();
                seeing >= config.min_views.max(1)
            });
            clean(mask, &raw, config.clean_px)
        })
        .collect()
}

/// Whether `camera` sees `point` as its first surface, outside `blocked`.
fn sees(
    camera: &PosedCamera,
    depth: &DepthMap,
    blocked: &Mask,
    point: &nalgebra::Point3<f64>,
    tolerance: f64,
) -> bool {
    let Some((x, y, z)) = camera.project(point) else {
        return false;
    };
    if z <= 0.0 || x < 0.0 || y < 0.0 {
        return false;
    }
    let (px, py) = (x.floor() as i64, y.floor() as i64);
    if px >= depth.width as i64 || py >= depth.height as i64 || blocked.get(px, py) {
        return false;
    }
    match depth.depth[(py as u32 * depth.width + px as u32) as usize] {
        Some(first) => (first as f64 - z).abs() <= tolerance * z,
        None => false,
    }
}

/// `raw` opened by `r` and kept inside `mask`; what of `mask` is left is then closed by `r`, so a
/// gap narrower than the radius between unseen parts is not seen either.
fn clean(mask: &Mask, raw: &Mask, r: u32) -> Mask {
    if r == 0 {
        return raw.intersection(mask);
    }
    let opened = raw.eroded(r).dilated(r).intersection(mask);
    let unseen = mask.difference(&opened).dilated(r).eroded(r);
    mask.difference(&unseen)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Camera, Pose};
    use nalgebra::{Point3, Vector3};

    const W: u32 = 64;
    const H: u32 = 48;
    /// The object's half width (world x) and half height (world y).
    const HALF: (f64, f64) = (1.0, 0.5);

    /// A camera at (x, 0, 0) looking down +z (OpenCV axes), focal 60 px.
    fn camera(x: f64) -> PosedCamera {
        PosedCamera {
            camera: Camera::pinhole(1, W, H, 60.0, 60.0, W as f64 / 2.0, H as f64 / 2.0),
            pose: Pose::look_at(
                Point3::new(x, 0.0, 0.0),
                Point3::new(x, 0.0, 1.0),
                Vector3::new(0.0, -1.0, 0.0),
            ),
        }
    }

    /// The depth render of a wall at z = `wall` with a box (the object) in front of it at
    /// z = `front` over world |x| ≤ HALF.0, |y| ≤ HALF.1; `with_object` false gives the
    /// first reconstruction's render, which sees the wall behind the object.
    fn depth_of(cam: &PosedCamera, wall: f64, front: f64, with_object: bool) -> DepthMap {
        let depth = (0..W * H)
            .map(|p| {
                let (u, v) = ((p % W) as f64 + 0.5, (p / W) as f64 + 0.5);
                let at = |z: f64| cam.unproject(u, v, z);
                let on_box = |z: f64| {
                    let q = at(z);
                    q.x.abs() <= HALF.0 && q.y.abs() <= HALF.1
                };
                Some(if with_object && on_box(front) {
                    front
                } else {
                    wall
                } as f32)
            })
            .collect();
        DepthMap {
            width: W,
            height: H,
            depth,
        }
    }

    fn object_mask(cam: &PosedCamera, front: f64) -> Mask {
        Mask::from_fn(W, H, |x, y| {
            let q = cam.unproject(x as f64 + 0.5, y as f64 + 0.5, front);
            q.x.abs() <= HALF.0 && q.y.abs() <= HALF.1
        })
    }

    /// Whether the wall point behind pixel (x, y) of `view` is hidden by the box, grown by
    /// `margin` (world units), from every camera but `view` (the truth the tests compare with).
    fn hidden_from_all_others(
        cams: &[PosedCamera],
        view: usize,
        (x, y): (u32, u32),
        (wall, front): (f64, f64),
        margin: f64,
    ) -> bool {
        let point = cams[view].unproject(x as f64 + 0.5, y as f64 + 0.5, wall);
        cams.iter()
            .enumerate()
            .filter(|&(u, _)| u != view)
            .all(|(_, cam)| match cam.project(&point) {
                Some((px, py, _)) if px >= 0.0 && py >= 0.0 && px < W as f64 && py < H as f64 => {
                    let q = cam.unproject(px, py, front);
                    q.x.abs() <= HALF.0 + margin && q.y.abs() <= HALF.1 + margin
                }
                _ => true,
            })
    }

    #[test]
    fn what_other_views_see_behind_the_object_is_seen_and_what_none_sees_is_not() {
        let (wall, front) = (6.0, 3.0);
        let cams: Vec<PosedCamera> = [-1.5, -0.75, 0.0, 0.75, 1.5].map(camera).to_vec();
        let masks: Vec<Mask> = cams.iter().map(|c| object_mask(c, front)).collect();
        let depths: Vec<DepthMap> = cams
            .iter()
            .map(|c| depth_of(c, wall, front, false))
            .collect();
        let config = SeenConfig {
            min_views: 1,
            ..SeenConfig::default()
        };
        let seen = seen_elsewhere(&cams, &depths, &masks, &config);
        let v = 2;
        assert!(
            seen[v].difference(&masks[v]).is_empty(),
            "seen lies inside the mask"
        );
        // The middle view's mask: its left and right parts are seen by the views aside, the
        // centre (behind the box from everywhere) is not.
        let (mut right, mut wrong, mut hidden) = (0usize, 0usize, 0usize);
        for y in 0..H {
            for x in 0..W {
                if !masks[v].get(x as i64, y as i64) {
                    continue;
                }
                // The other views' masks grown by margin_px: 3 px at focal 60 and depth 3.
                let truth_hidden = hidden_from_all_others(&cams, v, (x, y), (wall, front), 0.15);
                hidden += truth_hidden as usize;
                if seen[v].get(x as i64, y as i64) != truth_hidden {
                    right += 1;
                } else {
                    wrong += 1;
                }
            }
        }
        assert!(
            hidden > 20,
            "the scene must hide something from all views ({hidden})"
        );
        assert!(
            seen[v].count() > masks[v].count() / 4,
            "{} of {} seen",
            seen[v].count(),
            masks[v].count()
        );
        let accuracy = right as f64 / (right + wrong) as f64;
        assert!(
            accuracy > 0.9,
            "agrees with the truth on {accuracy:.3} of the mask"
        );
    }

    #[test]
    fn a_view_whose_ray_passes_its_mask_or_the_object_does_not_vouch_for_the_point() {
        let (wall, front) = (6.0, 3.0);
        let cams: Vec<PosedCamera> = [-0.1, 0.0, 0.1].map(camera).to_vec();
        let masks: Vec<Mask> = cams.iter().map(|c| object_mask(c, front)).collect();
        // Near-identical viewpoints: every other view's ray to the wall behind the mask passes
        // its own mask, so nothing is seen.
        let depths: Vec<DepthMap> = cams
            .iter()
            .map(|c| depth_of(c, wall, front, false))
            .collect();
        let seen = seen_elsewhere(&cams, &depths, &masks, &SeenConfig::default());
        assert!(
            seen.iter().all(Mask::is_empty),
            "{:?}",
            seen.iter().map(Mask::count).collect::<Vec<_>>()
        );
        // Views far aside that lost the object (no mask there, the object in their render):
        // where the object stands between them and the wall point, their first surface is
        // nearer than the point, so only what they really see past it counts.
        let cams: Vec<PosedCamera> = [-1.5, 0.0, 1.5].map(camera).to_vec();
        let mut masks: Vec<Mask> = cams.iter().map(|c| object_mask(c, front)).collect();
        let mut depths: Vec<DepthMap> = cams
            .iter()
            .map(|c| depth_of(c, wall, front, false))
            .collect();
        for u in [0, 2] {
            masks[u] = Mask::new(W, H);
        }
        let config = SeenConfig {
            min_views: 1,
            clean_px: 0,
            ..SeenConfig::default()
        };
        // Without the object in their depths, everything they frame would pass.
        let blind = seen_elsewhere(&cams, &depths, &masks, &config)[1].clone();
        for u in [0, 2] {
            depths[u] = depth_of(&cams[u], wall, front, true);
        }
        let seen = seen_elsewhere(&cams, &depths, &masks, &config)[1].clone();
        let truly_seen = Mask::from_fn(W, H, |x, y| {
            masks[1].get(x as i64, y as i64)
                && !hidden_from_all_others(&cams, 1, (x, y), (wall, front), 0.0)
        });
        assert!(
            !seen.is_empty() && seen.count() < blind.count(),
            "{} vs {}",
            seen.count(),
            blind.count()
        );
        let false_seen = seen.difference(&truly_seen.dilated(1)).count();
        assert!(
            false_seen == 0,
            "{false_seen} pixels seen through the object"
        );
    }
}
