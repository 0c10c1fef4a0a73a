//! `propagate_masks`: the HoMM loop over views (see the module documentation of `homm`).

use std::time::Instant;

use rayon::prelude::*;

use super::anchor;
use super::shadow::{ShadowConfig, shadow_of};
use super::{
    HommConfig, HommError, HomographyStatus, MaskPropagation, ObjectStatus, Prompts, ViewStatus,
};
use crate::geometry::warp::warp_mask;
use crate::geometry::{Homography, estimate_homography};
use crate::image::{Mask, RgbImage};
use crate::models::matcher::Matcher;
use crate::models::segmenter::{PreparedImage, PropagationPrompts, SegmentError, Segmenter};

/// One object's mask on the source view.
#[derive(Clone, Debug)]
pub struct SourceMask {
    pub mask: Mask,
    /// The segmenter gave nothing; the marked region (box or polygon) stands in.
    pub fallback: bool,
    /// Pixels of the object's shadow included in `mask` (`homm.shadow`).
    pub shadow_px: usize,
}

/// HoMM's first step, on the source view already prepared for the segmenter: each object from
/// its own box, polygon and points, with the keep points and the *other* objects' points as
/// negatives, and the marked region where the segmenter returns nothing. The prompt page's
/// overlay calls this too, so what a person sees while clicking is what propagation starts from.
/// With `shadow.enabled`, each object's shadow is added to its mask (`homm::shadow`).
pub fn segment_source(
    prepared: &dyn PreparedImage,
    image: &RgbImage,
    prompts: &Prompts,
    shadow: &ShadowConfig,
) -> Result<Vec<SourceMask>, SegmentError> {
    let (w, h) = image.dimensions();
    let mut out = Vec::with_capacity(prompts.objects.len());
    for obj in 0..prompts.objects.len() {
        let mut prompt = prompts.segment_prompt(obj, w, h);
        // The other objects' points lie on other objects: they tell this object where it ends,
        // which matters where a box overlaps a neighbour.
        for (other, o) in prompts.objects.iter().enumerate() {
            if other != obj {
                prompt
                    .negative
                    .extend(o.points.iter().map(|p| [p[0] as f32, p[1] as f32]));
            }
        }
        let m = prepared.segment(&prompt)?;
        let (mask, fallback) = if m.is_empty() {
            (prompts.marked_region(obj, w, h), true)
        } else {
            (m, false)
        };
        let cast = if shadow.enabled {
            shadow_of(image, &mask, prepared, shadow)?
        } else {
            None
        };
        let shadow_px = cast.as_ref().map_or(0, Mask::count);
        out.push(SourceMask {
            mask: match cast {
                Some(c) => mask.union(&c),
                None => mask,
            },
            fallback,
            shadow_px,
        });
    }
    Ok(out)
}

/// One pair's fit: the homography (if good enough) and how it went.
struct PairFit {
    h: Option<Homography>,
    status: HomographyStatus,
    ms: f64,
}

fn fit_pair(a: &RgbImage, b: &RgbImage, matcher: &dyn Matcher, config: &HommConfig) -> PairFit {
    let start = Instant::now();
    let failed = |reason: String| (None, reason);
    let (h, detail) = match matcher.match_pair(a, b) {
        Err(e) => failed(format!("matching failed: {e}")),
        Ok(matches) => match estimate_homography(&matches, &config.ransac) {
            Err(e) => failed(format!(
                "homography failed ({} matches): {e}",
                matches.len()
            )),
            Ok(fit) if fit.num_inliers < config.min_inliers => failed(format!(
                "only {} inliers of {} matches (min_inliers {})",
                fit.num_inliers,
                matches.len(),
                config.min_inliers
            )),
            Ok(fit) => (
                Some((fit.h, matches.len(), fit.num_inliers, fit.rms_px)),
                String::new(),
            ),
        },
    };
    let ms = start.elapsed().as_secs_f64() * 1e3;
    match h {
        Some((h, matches, inliers, rms_px)) => PairFit {
            h: Some(h),
            status: HomographyStatus::Estimated {
                matches,
                inliers,
                rms_px,
            },
            ms,
        },
        None => PairFit {
            h: None,
            status: HomographyStatus::Fallback {
                reason: detail,
                used: String::new(),
            },
            ms,
        },
    }
}

/// The homography used for pair `i` (view i → i+1): its own, else the nearest good pair's, else
/// the identity; with the description of the replacement.
fn pair_or_fallback(fits: &[PairFit], i: usize) -> (Homography, Option<String>) {
    if let Some(h) = &fits[i].h {
        return (*h, None);
    }
    let nearest = (1..fits.len()).find_map(|d| {
        [
            i.checked_sub(d),
            i.checked_add(d).filter(|&j| j < fits.len()),
        ]
        .into_iter()
        .flatten()
        .find_map(|j| fits[j].h.map(|h| (j, h)))
    });
    match nearest {
        Some((j, h)) => (h, Some(format!("homography of pair {j}→{}", j + 1))),
        None => (
            Homography::identity(),
            Some("identity (no pair fitted)".into()),
        ),
    }
}

/// Per-object propagation state: the object's mask on a canvas extended beyond the frame (so the
/// part that leaves the frame is remembered and comes back with the homography chain), as of the
/// last view where it was seen, and the homography composed from that view to the current one.
#[derive(Clone)]
struct Track {
    last_seen: Mask,
    since: Homography,
    lost: bool,
}

/// The frame inside the extended canvas: `pad` pixels on every side.
#[derive(Clone, Copy)]
struct Canvas {
    w: u32,
    h: u32,
    pad: u32,
}

impl Canvas {
    fn new(w: u32, h: u32) -> Self {
        Self {
            w,
            h,
            pad: w.max(h) / 2,
        }
    }
    fn size(&self) -> (u32, u32) {
        (self.w + 2 * self.pad, self.h + 2 * self.pad)
    }
    /// `h` (frame coordinates) expressed in canvas coordinates.
    fn lift(&self, h: &Homography) -> Homography {
        let p = self.pad as f64;
        Homography::translation(-p, -p)
            .compose(h)
            .compose(&Homography::translation(p, p))
    }
    fn extend(&self, m: &Mask) -> Mask {
        let p = self.pad as i64;
        let (cw, ch) = self.size();
        Mask::from_fn(cw, ch, |x, y| m.get(x as i64 - p, y as i64 - p))
    }
    fn crop(&self, m: &Mask) -> Mask {
        let p = self.pad as i64;
        Mask::from_fn(self.w, self.h, |x, y| m.get(x as i64 + p, y as i64 + p))
    }
    /// `outside` with its frame part replaced by `frame`.
    fn replace_frame(&self, outside: &Mask, frame: &Mask) -> Mask {
        let (p, (cw, ch)) = (self.pad, self.size());
        Mask::from_fn(cw, ch, |x, y| {
            let inside = x >= p && y >= p && x < p + self.w && y < p + self.h;
            if inside {
                frame.get(x as i64 - p as i64, y as i64 - p as i64)
            } else {
                outside.get(x as i64, y as i64)
            }
        })
    }
}

/// Propagates the prompted objects from the source view to every view; see `homm`.
pub fn propagate_masks(
    images: &[RgbImage],
    view_names: &[String],
    prompts: &Prompts,
    matcher: &dyn Matcher,
    segmenter: &dyn Segmenter,
    config: &HommConfig,
) -> Result<MaskPropagation, HommError> {
    let n = images.len();
    if n == 0 {
        return Err(HommError::NoViews);
    }
    if view_names.len() != n {
        return Err(HommError::NameCount {
            names: view_names.len(),
            images: n,
        });
    }
    let (w, h) = images[0].dimensions();
    for (img, name) in images.iter().zip(view_names) {
        if img.dimensions() != (w, h) {
            return Err(HommError::SizeMismatch {
                view: name.clone(),
                got: img.dimensions(),
                expected: (w, h),
            });
        }
    }
    let source = view_names
        .iter()
        .position(|v| v == &prompts.view)
        .ok_or_else(|| HommError::UnknownSourceView {
            view: prompts.view.clone(),
            first: view_names[0].clone(),
        })?;
    prompts.validate(&format!("prompts for {}", prompts.view), Some((w, h)))?;
    let seg_err = |i: usize| {
        let view = view_names[i].clone();
        move |source| HommError::Segment { view, source }
    };

    let bar = crate::progress::bar((2 * n - 1) as u64, "HoMM");
    let fits: Vec<PairFit> = (0..n.saturating_sub(1))
        .into_par_iter()
        .map(|i| {
            let f = fit_pair(&images[i], &images[i + 1], matcher, config);
            bar.inc(1);
            f
        })
        .collect();
    for (i, f) in fits.iter().enumerate() {
        if let HomographyStatus::Fallback { reason, .. } = &f.status {
            tracing::warn!("pair {} → {}: {reason}", view_names[i], view_names[i + 1]);
        }
    }

    let k = prompts.objects.len();
    let mut object_masks: Vec<Vec<Mask>> = vec![Vec::new(); n];
    let mut status: Vec<Option<ViewStatus>> = vec![None; n];

    // The source view, from the user's prompts.
    let start = Instant::now();
    let prepared = segmenter
        .prepare(&images[source])
        .map_err(seg_err(source))?;
    let mut source_status = Vec::with_capacity(k);
    for SourceMask {
        mask,
        fallback,
        shadow_px,
    } in segment_source(prepared.as_ref(), &images[source], prompts, &config.shadow)
        .map_err(seg_err(source))?
    {
        source_status.push(ObjectStatus::Source {
            pixels: mask.count(),
            fallback,
            shadow_px,
        });
        object_masks[source].push(mask);
    }
    drop(prepared);
    status[source] = Some(ViewStatus {
        view: view_names[source].clone(),
        homography: HomographyStatus::Source,
        objects: source_status,
        matching_ms: 0.0,
        segmentation_ms: start.elapsed().as_secs_f64() * 1e3,
    });
    bar.inc(1);

    // Views are visited outward from the source along pairs whose homography was fitted
    // (nearest to the source first). Where that runs out — a pair's fit failed — a view near the
    // processed ones is matched directly to a view with an accepted mask, nearest first and from
    // either side, so one bad pair does not degrade every later view; only when no direct fit
    // succeeds does a view take the old way, a borrowed homography, flagged.
    let canvas = Canvas::new(w, h);
    let mut tracks_at: Vec<Option<Vec<Track>>> = vec![None; n];
    tracks_at[source] = Some(
        object_masks[source]
            .iter()
            .map(|m| Track {
                last_seen: canvas.extend(m),
                since: Homography::identity(),
                lost: false,
            })
            .collect(),
    );
    let mut done = vec![false; n];
    let mut accepted = vec![false; n];
    done[source] = true;
    accepted[source] = true;
    let by_distance = |v: usize| (v.abs_diff(source), v < source);
    let style = segmenter.propagation_prompts();
    let mut tried_direct: Vec<(usize, usize)> = Vec::new();
    while done.iter().any(|d| !d) {
        // 1. A view next to a processed one through a fitted pair.
        let next = (0..n)
            .filter(|&v| !done[v])
            .filter_map(|v| {
                let from_left = (v > 0 && done[v - 1] && fits[v - 1].h.is_some()).then(|| v - 1);
                let from_right = (v + 1 < n && done[v + 1] && fits[v].h.is_some()).then_some(v + 1);
                from_left.or(from_right).map(|u| (v, u))
            })
            .min_by_key(|&(v, _)| by_distance(v));
        let step = if let Some((v, u)) = next {
            let pair = u.min(v);
            let h_pair = fits[pair].h.expect("filtered on a fitted pair");
            let step = if v > u {
                Some(h_pair)
            } else {
                h_pair.inverse()
            };
            step.map(|s| (v, u, s, fits[pair].status.clone(), fits[pair].ms))
        } else {
            None
        };
        let step = match step {
            Some(s) => s,
            None => {
                // 2. Direct fits across the gap.
                let mut direct = None;
                let mut extra_ms = 0.0;
                let mut tries = 0;
                let mut candidates: Vec<(usize, usize)> = Vec::new();
                for v in (0..n).filter(|&v| !done[v]) {
                    for u in (0..n).filter(|&u| accepted[u]) {
                        let d = u.abs_diff(v);
                        if d >= 2 && d <= config.direct_window && !tried_direct.contains(&(u, v)) {
                            candidates.push((u, v));
                        }
                    }
                }
                candidates.sort_by_key(|&(u, v)| (u.abs_diff(v), by_distance(v)));
                for (u, v) in candidates {
                    if tries >= config.max_direct_fits {
                        break;
                    }
                    tries += 1;
                    tried_direct.push((u, v));
                    let fit = fit_pair(&images[u], &images[v], matcher, config);
                    extra_ms += fit.ms;
                    if let (
                        Some(h_uv),
                        HomographyStatus::Estimated {
                            matches,
                            inliers,
                            rms_px,
                        },
                    ) = (fit.h, &fit.status)
                    {
                        let pair = if v > u { v - 1 } else { v };
                        let reason = match &fits[pair].status {
                            HomographyStatus::Fallback { reason, .. } => reason.clone(),
                            _ => format!(
                                "no processed neighbour of {} had a fitted pair",
                                view_names[v]
                            ),
                        };
                        tracing::info!(
                            "view {}: masks from {} through a direct fit ({inliers} inliers)",
                            view_names[v],
                            view_names[u]
                        );
                        direct = Some((
                            v,
                            u,
                            h_uv,
                            HomographyStatus::Direct {
                                reason,
                                from: view_names[u].clone(),
                                matches: *matches,
                                inliers: *inliers,
                                rms_px: *rms_px,
                            },
                            extra_ms,
                        ));
                        break;
                    }
                }
                match direct {
                    Some(d) => d,
                    None => {
                        // 3. The old way: the nearest unprocessed view next to a processed one,
                        // through a borrowed homography (or the identity), flagged.
                        let Some((v, u)) = (0..n)
                            .filter(|&v| !done[v])
                            .filter_map(|v| {
                                let left = (v > 0 && done[v - 1]).then(|| v - 1);
                                let right = (v + 1 < n && done[v + 1]).then_some(v + 1);
                                left.or(right).map(|u| (v, u))
                            })
                            .min_by_key(|&(v, _)| by_distance(v))
                        else {
                            unreachable!(
                                "views form a chain, so an unprocessed one borders a processed one"
                            )
                        };
                        let pair = u.min(v);
                        let (h_pair, used) = pair_or_fallback(&fits, pair);
                        let step = if v > u {
                            Some(h_pair)
                        } else {
                            h_pair.inverse()
                        };
                        let (step, status) = match (step, used) {
                            (Some(s), Some(used)) => (s, with_used(&fits[pair].status, used)),
                            (Some(s), None) => (s, fits[pair].status.clone()),
                            (None, _) => (
                                Homography::identity(),
                                with_used(
                                    &HomographyStatus::Fallback {
                                        reason: "homography not invertible".into(),
                                        used: String::new(),
                                    },
                                    "identity".into(),
                                ),
                            ),
                        };
                        (v, u, step, status, fits[pair].ms + extra_ms)
                    }
                }
            }
        };
        let (view, parent, step, homography_status, matching_ms) = step;
        let mut tracks = tracks_at[parent]
            .clone()
            .expect("a processed view keeps its tracks while a neighbour needs them");
        let start = Instant::now();
        let prepared = segmenter.prepare(&images[view]).map_err(seg_err(view))?;
        let mut objects = Vec::with_capacity(k);
        let (cw, ch) = canvas.size();
        for track in tracks.iter_mut() {
            track.since = track.since.compose(&step);
            let coarse_canvas = warp_mask(&track.last_seen, &canvas.lift(&track.since), cw, ch);
            let coarse = canvas.crop(&coarse_canvas);
            if coarse.count() < config.min_coarse_pixels {
                track.lost = true;
                objects.push(ObjectStatus::NotVisible);
                object_masks[view].push(Mask::new(w, h));
                continue;
            }
            let (mask, st) =
                segment_from_coarse(prepared.as_ref(), &coarse, &style, config, track.lost)
                    .map_err(seg_err(view))?;
            track.last_seen = canvas.replace_frame(&coarse_canvas, &mask);
            track.since = Homography::identity();
            track.lost = false;
            objects.push(st);
            object_masks[view].push(mask);
        }
        drop(prepared);
        let view_status = ViewStatus {
            view: view_names[view].clone(),
            homography: homography_status,
            objects,
            matching_ms,
            segmentation_ms: start.elapsed().as_secs_f64() * 1e3,
        };
        if let Some(bad) = view_status.objects.iter().find(|o| {
            !matches!(
                o,
                ObjectStatus::Refined {
                    disagrees: false,
                    ..
                } | ObjectStatus::NotVisible
            )
        }) {
            tracing::warn!("view {}: {bad:?}", view_names[view]);
        }
        accepted[view] = view_status.is_ok();
        done[view] = true;
        status[view] = Some(view_status);
        tracks_at[view] = Some(tracks);
        // Tracks are canvas-sized masks: drop those no unprocessed view can still start from.
        let reach = config.direct_window.max(1);
        for (x, t) in tracks_at.iter_mut().enumerate() {
            if t.is_some() && (x.saturating_sub(reach)..=(x + reach).min(n - 1)).all(|y| done[y]) {
                *t = None;
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();

    let union_masks = object_masks
        .iter()
        .map(|ms| ms.iter().fold(Mask::new(w, h), |acc, m| acc.union(m)))
        .collect();
    Ok(MaskPropagation {
        view_names: view_names.to_vec(),
        source_index: source,
        object_masks,
        union_masks,
        pair_homographies: fits.into_iter().map(|f| f.h).collect(),
        view_status: status
            .into_iter()
            .map(|s| s.expect("every view is visited once"))
            .collect(),
        posed: Vec::new(),
        disputed: Vec::new(),
    })
}

/// One object in one view from its coarse mask: the anchor-circle refinement, kept when it
/// agrees with the coarse mask well enough (`homm.min_refined_iou`), else the coarse mask, with
/// the status saying which. `reacquired`: the object was not visible in the view it came from.
pub(super) fn segment_from_coarse(
    prepared: &dyn PreparedImage,
    coarse: &Mask,
    style: &PropagationPrompts,
    config: &HommConfig,
    reacquired: bool,
) -> Result<(Mask, ObjectStatus), SegmentError> {
    let (bbox, negative) = anchor::extra_prompts(coarse, style, &config.anchor);
    let refined = anchor::refine(
        prepared,
        coarse,
        &negative,
        bbox,
        style.points_inside_coarse,
        &config.anchor,
    )?;
    Ok(match refined {
        Some(r) if r.iou_coarse >= config.min_refined_iou && !r.mask.is_empty() => {
            let st = ObjectStatus::Refined {
                pixels: r.mask.count(),
                iou_coarse: r.iou_coarse,
                radius_px: r.radius_px,
                radius_rel: r.radius_rel,
                cost: r.cost,
                reacquired,
                disagrees: r.iou_coarse < config.flag_refined_iou,
                box_grown: r.box_grown,
            };
            (r.mask, st)
        }
        other => {
            let iou = other.map_or(0.0, |r| r.iou_coarse);
            let st = ObjectStatus::CoarseFallback {
                pixels: coarse.count(),
                iou_coarse: iou,
            };
            (coarse.clone(), st)
        }
    })
}

fn with_used(status: &HomographyStatus, used: String) -> HomographyStatus {
    match status {
        HomographyStatus::Fallback { reason, .. } => HomographyStatus::Fallback {
            reason: reason.clone(),
            used,
        },
        other => other.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::homm::ObjectPrompt;
    use crate::models::matcher_builtin::BuiltinMatcher;
    use crate::models::segment_builtin::BuiltinSegmenter;

    fn hash(x: i64, y: i64) -> f32 {
        let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        h ^= h >> 29;
        h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 32;
        (h & 0xffff) as f32 / 65535.0
    }

    /// A view of a textured wall seen through a camera panned by `pan` pixels, with a disk
    /// standing in front of it (world x `disk_x`, moving at `parallax` × the wall's speed).
    fn view(pan: f64, disk_x: f64, parallax: f64, w: u32, h: u32) -> (RgbImage, Mask) {
        let (cx, cy, r) = (disk_x - pan * parallax, 70.0, 26.0);
        let truth = Mask::from_fn(w, h, |x, y| {
            (x as f64 + 0.5 - cx).hypot(y as f64 + 0.5 - cy) <= r
        });
        let img = RgbImage::from_fn(w, h, |x, y| {
            if truth.get(x as i64, y as i64) {
                let t = 0.05 * hash(x as i64, y as i64);
                return image::Rgb([0.85 + t, 0.2, 0.15]);
            }
            // Blocks of 6 px in wall coordinates: corners the matcher can find.
            let (wx, wy) = ((x as f64 + pan).floor() as i64, y as i64);
            let v = hash(wx.div_euclid(6), wy.div_euclid(6));
            image::Rgb([0.2 + 0.5 * v, 0.3 + 0.4 * v, 0.6 - 0.3 * v])
        });
        (img, truth)
    }

    fn prompts_for(name: &str, truth: &Mask) -> Prompts {
        let b = truth.bounding_box().unwrap();
        let (cx, cy) = truth.centroid().unwrap();
        Prompts {
            view: name.into(),
            objects: vec![ObjectPrompt {
                bbox: Some([
                    b.x0 as f64,
                    b.y0 as f64,
                    b.x1 as f64 + 1.0,
                    b.y1 as f64 + 1.0,
                ]),
                polygon: vec![],
                points: vec![[cx + 0.5, cy + 0.5]],
            }],
            keep_points: vec![],
        }
    }

    #[test]
    fn disk_with_parallax_is_tracked_both_ways_from_the_source() {
        let (w, h) = (200, 140);
        let pans = [0.0, 6.0, 12.0, 18.0, 24.0, 30.0];
        let views: Vec<_> = pans.iter().map(|&p| view(p, 100.0, 1.3, w, h)).collect();
        let names: Vec<String> = (0..pans.len()).map(|i| format!("v{i}.png")).collect();
        let images: Vec<RgbImage> = views.iter().map(|v| v.0.clone()).collect();
        let prompts = prompts_for(&names[2], &views[2].1);
        let r = propagate_masks(
            &images,
            &names,
            &prompts,
            &BuiltinMatcher::default(),
            &BuiltinSegmenter::default(),
            &HommConfig::default(),
        )
        .unwrap();
        assert_eq!(r.source_index, 2);
        for (i, (_, truth)) in views.iter().enumerate() {
            let iou = r.object_masks[i][0].iou(truth);
            // The wall's homography alone would leave the disk 1.8 px off per view.
            assert!(
                iou > 0.9,
                "view {i}: iou {iou:.3}, status {:?}",
                r.view_status[i]
            );
            assert_eq!(r.union_masks[i], r.object_masks[i][0]);
        }
        // Pair homographies move the wall by the pan step.
        let hm = r.pair_homographies[0].unwrap();
        let (x, _) = hm.apply(100.0, 70.0).unwrap();
        assert!((x - 94.0).abs() < 1.0, "{x}");
        assert!(matches!(
            r.view_status[2].homography,
            HomographyStatus::Source
        ));
    }

    #[test]
    fn object_leaving_and_returning_is_reacquired() {
        let (w, h) = (200, 140);
        // The camera pans right until the disk leaves the frame, then comes back.
        let pans = [0.0, 40.0, 80.0, 120.0, 160.0, 120.0, 80.0, 40.0];
        let views: Vec<_> = pans.iter().map(|&p| view(p, 60.0, 1.0, w, h)).collect();
        let names: Vec<String> = (0..pans.len()).map(|i| format!("v{i}.png")).collect();
        let images: Vec<RgbImage> = views.iter().map(|v| v.0.clone()).collect();
        let prompts = prompts_for(&names[0], &views[0].1);
        let r = propagate_masks(
            &images,
            &names,
            &prompts,
            &BuiltinMatcher::default(),
            &BuiltinSegmenter::default(),
            &HommConfig::default(),
        )
        .unwrap();
        let visible: Vec<bool> = views.iter().map(|v| v.1.count() > 40).collect();
        assert!(
            visible.iter().any(|v| !v),
            "the disk must leave the frame in this test"
        );
        let mut reacquired = false;
        for (i, (_, truth)) in views.iter().enumerate() {
            let status = &r.view_status[i].objects[0];
            if !visible[i] {
                assert!(r.object_masks[i][0].count() <= 40, "view {i}: {status:?}");
                continue;
            }
            reacquired |= matches!(
                status,
                ObjectStatus::Refined {
                    reacquired: true,
                    ..
                }
            );
            let iou = r.object_masks[i][0].iou(truth);
            assert!(iou > 0.8, "view {i}: iou {iou:.3}, {status:?}");
        }
        assert!(reacquired, "{:?}", r.view_status);
    }

    #[test]
    fn failed_homography_falls_back_and_is_flagged() {
        let (w, h) = (200, 140);
        let pans = [0.0, 5.0, 10.0];
        let mut views: Vec<_> = pans.iter().map(|&p| view(p, 100.0, 1.0, w, h)).collect();
        // A featureless middle view: no matches, so both of its pairs fail.
        views[1].0 = RgbImage::from_pixel(w, h, image::Rgb([0.5, 0.5, 0.5]));
        let names: Vec<String> = (0..3).map(|i| format!("v{i}.png")).collect();
        let images: Vec<RgbImage> = views.iter().map(|v| v.0.clone()).collect();
        let prompts = prompts_for(&names[0], &views[0].1);
        let r = propagate_masks(
            &images,
            &names,
            &prompts,
            &BuiltinMatcher::default(),
            &BuiltinSegmenter::default(),
            &HommConfig::default(),
        )
        .unwrap();
        assert!(r.pair_homographies.iter().all(Option::is_none));
        // View 2 is bridged from the source by a direct fit, not degraded through view 1.
        assert!(
            matches!(&r.view_status[2].homography, HomographyStatus::Direct { from, .. } if from == "v0.png"),
            "{:?}",
            r.view_status[2]
        );
        assert!(r.object_masks[2][0].iou(&views[2].1) > 0.9);
        // View 1 has no fit to anything: identity fallback, flagged.
        assert!(!r.view_status[1].is_ok());
        assert!(
            matches!(&r.view_status[1].homography, HomographyStatus::Fallback { used, .. } if used.contains("identity"))
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let img = RgbImage::new(50, 40);
        let prompts = Prompts {
            view: "nope.png".into(),
            objects: vec![ObjectPrompt {
                points: vec![[10.0, 10.0]],
                ..Default::default()
            }],
            keep_points: vec![],
        };
        let run = |images: &[RgbImage], names: &[String]| {
            propagate_masks(
                images,
                names,
                &prompts,
                &BuiltinMatcher::default(),
                &BuiltinSegmenter::default(),
                &HommConfig::default(),
            )
        };
        assert!(matches!(run(&[], &[]), Err(HommError::NoViews)));
        assert!(matches!(
            run(std::slice::from_ref(&img), &["a.png".into()]),
            Err(HommError::UnknownSourceView { .. })
        ));
        let other = RgbImage::new(60, 40);
        assert!(matches!(
            run(&[img, other], &["nope.png".into(), "b.png".into()]),
            Err(HommError::SizeMismatch { .. })
        ));
    }
}
