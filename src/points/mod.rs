//! homer's own sparse points, for captures that come with poses but without a point cloud
//! (LLFF `poses_bounds.npy` folders, phone apps' `transforms.json`, COLMAP models shipped
//! without `points3D`).
//!
//! The poses are known, so no structure-from-motion is needed: views are matched pairwise
//! along the capture (each with its next few neighbours, with the configured `Matcher`),
//! matches that disagree with the pair's epipolar geometry are dropped, the remaining ones are
//! chained into multi-view tracks (a union–find over the views' keypoints, joining the
//! matches closest to their epipolar lines first and refusing a join that would put two
//! keypoints of one view in a track: on repetitive texture a learned matcher's chains of
//! matches otherwise merge into a few huge inconsistent tracks, and dropping those would drop
//! most of the matches). Each track's observations are then refined to sub-pixel positions on
//! the epipolar lines of its middle view's keypoint (`refine`: a detector's repeatability, about
//! a pixel, is several percent of the depth at a forward-facing capture's baselines), and
//! each track is triangulated and
//! checked (`geometry::triangulate`: cheirality, reprojection error, parallax). Each point is
//! coloured by the mean of its observed pixels. The matcher is XFeat when its weights were
//! fetched (`points.matcher = "auto"`, chosen in `pipeline::models`), else the built-in one.
//! Splat training starts from these instead of random points, which on real captures is most
//! of the difference between a sharp model and a blurred one full of floaters.

pub mod ply;
pub mod refine;
pub mod resolve;

pub use resolve::{InitMode, PointsOrigin, ResolveError, resolve_points, triangulates};

use std::collections::HashMap;
use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::triangulate::{Observation, Rejection, TriangulationChecks, triangulate};
use crate::image::RgbImage;
use crate::models::matcher::{Match, Matcher, MatcherError};
use crate::models::xfeat::XFeatParams;
use crate::scene::{Camera, Pose};
use refine::{GrayView, RefineSettings, Refinement, epipolar_line, refine_on_line};

/// A point and its colour: world position, RGB in [0, 1] (the trainer's `TrainInput::points`).
pub type ColouredPoint = ([f32; 3], [f32; 3]);

/// Which matcher finds the correspondences the points are triangulated from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PointsMatcherKind {
    /// XFeat (with `points.xfeat`) when its weights are there, else the built-in matcher.
    #[default]
    Auto,
    Xfeat,
    /// The built-in matcher with `homm.builtin_matcher`'s settings.
    Builtin,
    /// Whatever `homm.matcher` names, with its settings.
    Homm,
}

/// XFeat's settings for triangulation: the reference's 4096 keypoints and a lower detection
/// threshold than HoMM's, since a point cloud wants every reliable keypoint and a homography
/// only a few hundred, and Lowe's ratio test at 0.8 (COLMAP's default), since chained
/// matches on repetitive texture make points at the wrong depth that no check rejects.
pub fn points_xfeat_params() -> XFeatParams {
    XFeatParams {
        max_keypoints: 4096,
        detection_threshold: 0.01,
        max_ratio: 0.8,
        ..XFeatParams::default()
    }
}

/// Configuration section `[points]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointsConfig {
    /// The matcher (see [`PointsMatcherKind`]).
    pub matcher: PointsMatcherKind,
    /// XFeat's settings when it is the matcher.
    pub xfeat: XFeatParams,
    /// Each view is matched with this many following views (capture order).
    pub neighbours: usize,
    /// Matches farther than this from their epipolar line (Sampson distance, pixels) are dropped.
    pub max_epipolar_px: f64,
    /// A point must reproject within this many pixels in every view that sees it.
    pub max_reprojection_px: f64,
    /// The widest pair of its rays must meet at least at this angle (degrees).
    pub min_parallax_deg: f64,
    /// Tracks seen in fewer views are not triangulated. Two-view points are most of a
    /// forward-facing capture's points, but a wrong match that happens to lie near its
    /// epipolar line makes a two-view point no check can reject; three views cannot be fooled
    /// that way.
    pub min_track_views: usize,
    /// Each track's observations are slid along their epipolar lines through the middle view's
    /// keypoint to where their 11 × 11 patch matches it best, at most this far (pixels) from
    /// where the matcher put them (`points::refine`); 0 keeps the matcher's keypoints.
    pub refine_search_px: f64,
    /// The refined position's normalised cross-correlation with the reference patch must reach
    /// this, else the observation is unconfirmed (see `refine_drop_unconfirmed`).
    pub refine_min_ncc: f64,
    /// Observations whose patch the refinement compared and found no match for (no confident
    /// peak in the window) leave their track instead of staying at the matcher's keypoint: on
    /// fern this halves the 90th percentile of the depth error against COLMAP's points.
    pub refine_drop_unconfirmed: bool,
    /// Keep at most this many points (longest tracks, then smallest error, first).
    pub max_points: usize,
    /// Fewer points than this after triangulation: fall back to random initialisation.
    pub min_points: usize,
}

impl Default for PointsConfig {
    fn default() -> Self {
        Self {
            matcher: PointsMatcherKind::Auto,
            xfeat: points_xfeat_params(),
            neighbours: 3,
            max_epipolar_px: 2.0,
            max_reprojection_px: 2.0,
            min_parallax_deg: 1.0,
            min_track_views: 2,
            refine_search_px: 3.0,
            refine_min_ncc: 0.8,
            refine_drop_unconfirmed: true,
            max_points: 200_000,
            min_points: 100,
        }
    }
}

/// One posed image to take points from.
#[derive(Clone, Copy, Debug)]
pub struct PosedImage<'a> {
    pub image: &'a RgbImage,
    pub camera: &'a Camera,
    pub pose: &'a Pose,
}

/// What the triangulation did (written to run records and next to the cached points).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TriangulationStats {
    pub views: usize,
    pub pairs: usize,
    pub pairs_failed: usize,
    pub matches: usize,
    pub epipolar_inliers: usize,
    pub tracks: usize,
    /// Matches not joined into a track because the track already held another keypoint of
    /// one of the two views.
    pub conflicting_matches: usize,
    /// Tracks that failed the reprojection check and passed it without one observation.
    pub dropped_observations: usize,
    /// Observations moved by the sub-pixel refinement; those it compared and could not confirm
    /// (dropped with `refine_drop_unconfirmed`, else left at their keypoint); those it could
    /// not compare (flat or cut-off patches; left at their keypoint). The reference
    /// observations are in none of them.
    pub refined_observations: usize,
    pub unconfirmed_observations: usize,
    pub untestable_observations: usize,
    /// Mean distance the refined observations moved, pixels.
    pub mean_refine_shift_px: f64,
    pub points: usize,
    pub rejected_degenerate: usize,
    pub rejected_cheirality: usize,
    pub rejected_reprojection: usize,
    pub rejected_parallax: usize,
    pub mean_track_length: f64,
    pub mean_reprojection_px: f64,
    pub mean_parallax_deg: f64,
    pub seconds: f64,
}

/// Points (world position, RGB in [0, 1]) and how they were made.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangulatedPoints {
    pub points: Vec<ColouredPoint>,
    pub stats: TriangulationStats,
}

#[derive(Debug, thiserror::Error)]
pub enum PointsError {
    #[error("triangulation needs at least two views, got {0}")]
    TooFewViews(usize),
    #[error("view {view} is {width}×{height} but its camera is {camera_w}×{camera_h}")]
    ImageSize {
        view: usize,
        width: u32,
        height: u32,
        camera_w: u32,
        camera_h: u32,
    },
    #[error("matching views {a} and {b}: {source}")]
    Matching {
        a: usize,
        b: usize,
        source: MatcherError,
    },
}

/// The fundamental matrix mapping pixels of view `a` to epipolar lines in view `b`.
fn fundamental(a: &PosedImage<'_>, b: &PosedImage<'_>) -> Option<Matrix3<f64>> {
    // x_b = R x_a + t with R = R_bᵀ R_a, t = R_bᵀ (t_a − t_b) (camera-to-world poses).
    let r = b.pose.rotation.transpose() * a.pose.rotation;
    let t = b.pose.rotation.transpose() * (a.pose.translation - b.pose.translation);
    if t.norm() < 1e-12 {
        return None;
    }
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let e = tx * r;
    let ka_inv = a.camera.k_matrix().try_inverse()?;
    let kb_inv = b.camera.k_matrix().try_inverse()?;
    Some(kb_inv.transpose() * e * ka_inv)
}

/// First-order (Sampson) distance of a correspondence from the epipolar geometry, pixels.
fn sampson_px(f: &Matrix3<f64>, m: &Match) -> f64 {
    let xa = Vector3::new(m.a[0] as f64, m.a[1] as f64, 1.0);
    let xb = Vector3::new(m.b[0] as f64, m.b[1] as f64, 1.0);
    let fxa = f * xa;
    let ftxb = f.transpose() * xb;
    let num = xb.dot(&fxa);
    let den = fxa.x * fxa.x + fxa.y * fxa.y + ftxb.x * ftxb.x + ftxb.y * ftxb.y;
    if den <= 0.0 {
        return f64::INFINITY;
    }
    num.abs() / den.sqrt()
}

/// A keypoint of one view, identified by its exact coordinates (a matcher reports the same
/// coordinates for a keypoint in every pair it appears in, since detection is per image).
type KeypointKey = (usize, u32, u32);

fn key(view: usize, p: [f32; 2]) -> KeypointKey {
    (view, p[0].to_bits(), p[1].to_bits())
}

/// A union–find over keypoints whose sets never hold two keypoints of one view: each root
/// keeps the sorted views of its set.
struct TrackSets {
    parent: Vec<usize>,
    views: Vec<Vec<usize>>,
}

impl TrackSets {
    fn new(keypoint_views: impl Iterator<Item = usize>) -> Self {
        let views: Vec<Vec<usize>> = keypoint_views.map(|v| vec![v]).collect();
        Self {
            parent: (0..views.len()).collect(),
            views,
        }
    }
    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }
    /// Joins the sets of `a` and `b` unless they share a view; false when refused.
    fn join(&mut self, a: usize, b: usize) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return true;
        }
        let (va, vb) = (&self.views[ra], &self.views[rb]);
        let (mut i, mut j) = (0, 0);
        while i < va.len() && j < vb.len() {
            match va[i].cmp(&vb[j]) {
                std::cmp::Ordering::Equal => return false,
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
            }
        }
        // The larger set's root survives, so a keypoint's path to its root stays short.
        let (keep, gone) = if va.len() >= vb.len() {
            (ra, rb)
        } else {
            (rb, ra)
        };
        let moved = std::mem::take(&mut self.views[gone]);
        let kept = &mut self.views[keep];
        kept.extend(moved);
        kept.sort_unstable();
        self.parent[gone] = keep;
        true
    }
}

/// A pair of views and its matches that passed the epipolar test, with their Sampson distance.
type VerifiedPair = (usize, usize, Vec<(Match, f64)>);

/// Matches, tracks and triangulates `views` (in capture order).
pub fn triangulate_views(
    views: &[PosedImage<'_>],
    matcher: &dyn Matcher,
    cfg: &PointsConfig,
    show_progress: bool,
) -> Result<TriangulatedPoints, PointsError> {
    let started = Instant::now();
    if views.len() < 2 {
        return Err(PointsError::TooFewViews(views.len()));
    }
    for (i, v) in views.iter().enumerate() {
        let (width, height) = v.image.dimensions();
        if (width, height) != (v.camera.width, v.camera.height) {
            return Err(PointsError::ImageSize {
                view: i,
                width,
                height,
                camera_w: v.camera.width,
                camera_h: v.camera.height,
            });
        }
    }
    let pairs: Vec<(usize, usize)> = (0..views.len())
        .flat_map(|a| (a + 1..views.len().min(a + 1 + cfg.neighbours.max(1))).map(move |b| (a, b)))
        .collect();
    let bar = show_progress.then(|| crate::progress::bar(pairs.len() as u64, "match views"));
    let mut stats = TriangulationStats {
        views: views.len(),
        pairs: pairs.len(),
        ..Default::default()
    };
    // Pairs in order (the matcher's per-image cache then hits for consecutive pairs).
    let mut verified: Vec<VerifiedPair> = Vec::new();
    for &(a, b) in &pairs {
        if let Some(bar) = &bar {
            bar.inc(1);
        }
        let matches = match matcher.match_pair(views[a].image, views[b].image) {
            Ok(m) => m,
            Err(MatcherError::ImageTooSmall { .. }) => {
                stats.pairs_failed += 1;
                continue;
            }
            Err(source) => return Err(PointsError::Matching { a, b, source }),
        };
        stats.matches += matches.len();
        let Some(f) = fundamental(&views[a], &views[b]) else {
            // Two views from one spot: no baseline, nothing to triangulate.
            stats.pairs_failed += 1;
            continue;
        };
        let inliers: Vec<(Match, f64)> = matches
            .into_iter()
            .map(|m| {
                let d = sampson_px(&f, &m);
                (m, d)
            })
            .filter(|(_, d)| *d <= cfg.max_epipolar_px)
            .collect();
        stats.epipolar_inliers += inliers.len();
        verified.push((a, b, inliers));
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // Tracks: union–find over keypoints, best matches (nearest their epipolar line) first.
    let mut ids: HashMap<KeypointKey, usize> = HashMap::new();
    let mut pixels: Vec<(usize, [f64; 2])> = Vec::new();
    let mut id_of = |view: usize, p: [f32; 2], pixels: &mut Vec<(usize, [f64; 2])>| {
        *ids.entry(key(view, p)).or_insert_with(|| {
            pixels.push((view, [p[0] as f64, p[1] as f64]));
            pixels.len() - 1
        })
    };
    let mut edges = Vec::new();
    for (a, b, matches) in &verified {
        for (m, d) in matches {
            let ia = id_of(*a, m.a, &mut pixels);
            let ib = id_of(*b, m.b, &mut pixels);
            edges.push((*d, ia, ib));
        }
    }
    // A stable sort: equal distances keep the pairs' order, so the tracks are deterministic.
    edges.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut sets = TrackSets::new(pixels.iter().map(|p| p.0));
    for (_, a, b) in edges {
        if !sets.join(a, b) {
            stats.conflicting_matches += 1;
        }
    }
    let mut tracks: HashMap<usize, Vec<usize>> = HashMap::new();
    for i in 0..pixels.len() {
        let root = sets.find(i);
        tracks.entry(root).or_default().push(i);
    }
    let min_views = cfg.min_track_views.max(2);
    let mut tracks: Vec<Vec<usize>> = tracks
        .into_values()
        .filter(|t| t.len() >= min_views)
        .collect();
    // A deterministic order, whatever the hash map's.
    tracks.iter_mut().for_each(|t| t.sort_unstable());
    tracks.sort_unstable();
    stats.tracks = tracks.len();
    let grays: Option<Vec<GrayView>> = (cfg.refine_search_px > 0.0)
        .then(|| views.par_iter().map(|v| GrayView::new(v.image)).collect());
    let refine_settings = RefineSettings {
        search_px: cfg.refine_search_px,
        min_ncc: cfg.refine_min_ncc,
    };
    // Each track as (keypoint, pixel) observations after the refinement.
    let refined: Vec<(Vec<Observed>, RefineCounts)> = tracks
        .par_iter()
        .map(|track| match &grays {
            Some(grays) => refine_track(
                track,
                &pixels,
                views,
                grays,
                &refine_settings,
                cfg.refine_drop_unconfirmed,
            ),
            None => (
                track.iter().map(|&i| (i, pixels[i].1)).collect(),
                RefineCounts::default(),
            ),
        })
        .collect();
    let counts = refined
        .iter()
        .fold(RefineCounts::default(), |acc, (_, c)| acc.add(c));
    stats.refined_observations = counts.moved;
    stats.unconfirmed_observations = counts.unconfirmed;
    stats.untestable_observations = counts.untestable;
    stats.mean_refine_shift_px = counts.shift_px / counts.moved.max(1) as f64;
    let tracks: Vec<Vec<Observed>> = refined
        .into_iter()
        .map(|(t, _)| t)
        .filter(|t| t.len() >= min_views)
        .collect();
    let stats_dropped = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<(Vec<usize>, crate::geometry::triangulate::Triangulated), Rejection>> =
        tracks
            .par_iter()
            .map(|observed| {
                let track: Vec<usize> = observed.iter().map(|o| o.0).collect();
                let obs: Vec<Observation> = observed
                    .iter()
                    .map(|&(i, pixel)| {
                        let view = pixels[i].0;
                        Observation {
                            camera: views[view].camera,
                            pose: views[view].pose,
                            pixel,
                        }
                    })
                    .collect();
                let checks = TriangulationChecks {
                    max_reprojection_px: cfg.max_reprojection_px,
                    min_parallax_deg: cfg.min_parallax_deg,
                };
                match triangulate(&obs, &checks) {
                    Err(Rejection::Reprojection) if track.len() > min_views => {
                        // One wrong keypoint in a long track (a match that passed its pair's
                        // epipolar test by lying along the line): the track without it.
                        drop_one_observation(&obs, &checks)
                            .map(|(left_out, t)| {
                                let mut shorter = track.clone();
                                shorter.remove(left_out);
                                stats_dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                (shorter, t)
                            })
                            .ok_or(Rejection::Reprojection)
                    }
                    r => r.map(|t| (track, t)),
                }
            })
            .collect();
    stats.dropped_observations = stats_dropped.into_inner();
    let mut kept = Vec::new();
    for r in results {
        match r {
            Ok(t) => kept.push(t),
            Err(Rejection::Degenerate) => stats.rejected_degenerate += 1,
            Err(Rejection::Cheirality) => stats.rejected_cheirality += 1,
            Err(Rejection::Reprojection) => stats.rejected_reprojection += 1,
            Err(Rejection::Parallax) => stats.rejected_parallax += 1,
        }
    }
    if kept.len() > cfg.max_points {
        kept.sort_by(|a, b| {
            b.0.len()
                .cmp(&a.0.len())
                .then(a.1.mean_error_px.total_cmp(&b.1.mean_error_px))
        });
        kept.truncate(cfg.max_points);
    }
    let n = kept.len().max(1) as f64;
    stats.points = kept.len();
    stats.mean_track_length = kept.iter().map(|k| k.0.len() as f64).sum::<f64>() / n;
    stats.mean_reprojection_px = kept.iter().map(|k| k.1.mean_error_px).sum::<f64>() / n;
    stats.mean_parallax_deg = kept.iter().map(|k| k.1.parallax_deg).sum::<f64>() / n;
    let points = kept
        .iter()
        .map(|(track, t)| {
            let mut colour = [0.0f32; 3];
            for &i in track {
                let (view, pixel) = pixels[i];
                let c = crate::image::sample::sample_at(views[view].image, pixel);
                for k in 0..3 {
                    colour[k] += c[k] / track.len() as f32;
                }
            }
            (
                [t.point.x as f32, t.point.y as f32, t.point.z as f32],
                colour,
            )
        })
        .collect();
    stats.seconds = started.elapsed().as_secs_f64();
    tracing::info!(
        points = stats.points,
        tracks = stats.tracks,
        mean_track_length = format!("{:.2}", stats.mean_track_length),
        mean_reprojection_px = format!("{:.3}", stats.mean_reprojection_px),
        seconds = format!("{:.1}", stats.seconds),
        "triangulated"
    );
    Ok(TriangulatedPoints { points, stats })
}

/// One observation of a track: the keypoint and its (refined) pixel.
type Observed = (usize, [f64; 2]);

/// How many of a track's observations the refinement moved or left, and how far it moved them.
#[derive(Clone, Copy, Debug, Default)]
struct RefineCounts {
    moved: usize,
    unconfirmed: usize,
    untestable: usize,
    shift_px: f64,
}

impl RefineCounts {
    fn add(self, o: &Self) -> Self {
        Self {
            moved: self.moved + o.moved,
            unconfirmed: self.unconfirmed + o.unconfirmed,
            untestable: self.untestable + o.untestable,
            shift_px: self.shift_px + o.shift_px,
        }
    }
}

/// The track's observations (keypoint, pixel), in `track`'s order, with every one but the
/// reference refined onto the reference keypoint's epipolar line; those the patches contradict
/// keep their keypoint or, with `points.refine_drop_unconfirmed`, leave the track; those with
/// nothing to compare keep their keypoint. The
/// reference is the middle view of the track, so patches are compared across at most half the
/// track's span.
fn refine_track(
    track: &[usize],
    pixels: &[(usize, [f64; 2])],
    views: &[PosedImage<'_>],
    grays: &[GrayView],
    settings: &RefineSettings,
    drop_unconfirmed: bool,
) -> (Vec<Observed>, RefineCounts) {
    let mut by_view: Vec<usize> = (0..track.len()).collect();
    by_view.sort_by_key(|&k| pixels[track[k]].0);
    let (ref_view, ref_px) = pixels[track[by_view[track.len() / 2]]];
    let mut counts = RefineCounts::default();
    let out = track
        .iter()
        .filter_map(|&i| {
            let (view, px) = pixels[i];
            if view == ref_view {
                return Some((i, px));
            }
            let refined = match fundamental(&views[ref_view], &views[view]) {
                Some(f) => refine_on_line(
                    &grays[ref_view],
                    ref_px,
                    &grays[view],
                    px,
                    &epipolar_line(&f, ref_px),
                    settings,
                ),
                None => Refinement::Untestable,
            };
            match refined {
                Refinement::Moved(p) => {
                    counts.moved += 1;
                    counts.shift_px += ((p[0] - px[0]).powi(2) + (p[1] - px[1]).powi(2)).sqrt();
                    Some((i, p))
                }
                Refinement::Unconfirmed => {
                    counts.unconfirmed += 1;
                    (!drop_unconfirmed).then_some((i, px))
                }
                Refinement::Untestable => {
                    counts.untestable += 1;
                    Some((i, px))
                }
            }
        })
        .collect();
    (out, counts)
}

/// Bumped when the same matches would make different points, so older caches are not reused.
const TRIANGULATION_VERSION: u64 = 4;

/// The track without the observation whose removal leaves the smallest mean reprojection
/// error, among those that pass every check; the index left out.
fn drop_one_observation(
    obs: &[Observation<'_>],
    checks: &TriangulationChecks,
) -> Option<(usize, crate::geometry::triangulate::Triangulated)> {
    (0..obs.len())
        .filter_map(|left_out| {
            let rest: Vec<Observation> = obs
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != left_out)
                .map(|(_, o)| *o)
                .collect();
            triangulate(&rest, checks).ok().map(|t| (left_out, t))
        })
        .min_by(|a, b| a.1.mean_error_px.total_cmp(&b.1.mean_error_px))
}

/// A content key for a set of posed images and settings: cached points are reused only for the
/// same images, cameras, poses, matcher and configuration.
pub fn cache_key(views: &[PosedImage<'_>], matcher_name: &str, cfg: &PointsConfig) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ TRIANGULATION_VERSION;
    let mut mix = |v: u64| {
        h ^= v;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    for v in views {
        mix(crate::models::matcher::image_fingerprint(v.image));
        for p in v.pose.rotation.iter().chain(v.pose.translation.iter()) {
            mix(p.to_bits());
        }
        mix(((v.camera.width as u64) << 32) | v.camera.height as u64);
        for p in [v.camera.fx(), v.camera.fy(), v.camera.cx(), v.camera.cy()] {
            mix(p.to_bits());
        }
    }
    for b in matcher_name.bytes() {
        mix(b as u64);
    }
    for b in serde_json::to_string(cfg).unwrap_or_default().bytes() {
        mix(b as u64);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::matcher::Match;
    use nalgebra::{Point3, Vector3};
    use rand::{Rng, SeedableRng};

    /// A matcher that reports the true projections of known 3D points (plus planted outliers),
    /// so the pipeline around it can be checked exactly.
    struct OracleMatcher {
        points: Vec<Point3<f64>>,
        cameras: Vec<(Camera, Pose)>,
        images: Vec<RgbImage>,
        outliers: usize,
    }

    impl OracleMatcher {
        fn view_of(&self, image: &RgbImage) -> usize {
            self.images
                .iter()
                .position(|i| std::ptr::eq(i, image))
                .expect("one of the oracle's images")
        }
        fn project(&self, view: usize, p: &Point3<f64>) -> Option<[f32; 2]> {
            let (camera, pose) = &self.cameras[view];
            let (u, v) = camera.project_pinhole(&pose.world_to_camera(p))?;
            (u >= 0.0 && v >= 0.0 && u < camera.width as f64 && v < camera.height as f64)
                .then_some([u as f32, v as f32])
        }
    }

    impl Matcher for OracleMatcher {
        fn name(&self) -> &str {
            "oracle"
        }
        fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError> {
            let (va, vb) = (self.view_of(a), self.view_of(b));
            let mut out: Vec<Match> = self
                .points
                .iter()
                .filter_map(|p| {
                    Some(Match {
                        a: self.project(va, p)?,
                        b: self.project(vb, p)?,
                        score: 1.0,
                    })
                })
                .collect();
            let mut rng = rand_pcg::Pcg64::seed_from_u64((va * 31 + vb) as u64);
            for _ in 0..self.outliers {
                out.push(Match {
                    a: [rng.random_range(0.0..160.0), rng.random_range(0.0..120.0)],
                    b: [rng.random_range(0.0..160.0), rng.random_range(0.0..120.0)],
                    score: 1.0,
                });
            }
            Ok(out)
        }
    }

    fn oracle(outliers: usize) -> OracleMatcher {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let points = (0..300)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.7..0.7),
                    rng.random_range(-0.5..0.5),
                )
            })
            .collect();
        let camera = Camera::pinhole(1, 160, 120, 120.0, 120.0, 80.0, 60.0);
        let cameras: Vec<(Camera, Pose)> = (0..6)
            .map(|i| {
                let a = -0.4 + 0.16 * i as f64;
                let eye = Point3::new(4.0 * a.sin(), 0.1 * i as f64, -4.0 * a.cos());
                (
                    camera.clone(),
                    Pose::look_at(eye, Point3::origin(), Vector3::new(0.0, -1.0, 0.0)),
                )
            })
            .collect();
        let images = (0..6)
            .map(|i| {
                let mut img = RgbImage::new(160, 120);
                img.pixels_mut()
                    .for_each(|p| *p = ::image::Rgb([0.1 * i as f32, 0.5, 0.2]));
                img
            })
            .collect();
        OracleMatcher {
            points,
            cameras,
            images,
            outliers,
        }
    }

    fn posed(o: &OracleMatcher) -> Vec<PosedImage<'_>> {
        posed_views(&o.images, &o.cameras)
    }

    fn posed_views<'a>(
        images: &'a [RgbImage],
        cameras: &'a [(Camera, Pose)],
    ) -> Vec<PosedImage<'a>> {
        images
            .iter()
            .zip(cameras)
            .map(|(image, (camera, pose))| PosedImage {
                image,
                camera,
                pose,
            })
            .collect()
    }

    #[test]
    fn exact_matches_give_back_the_points_as_multi_view_tracks() {
        let o = oracle(0);
        let views = posed(&o);
        let out = triangulate_views(&views, &o, &PointsConfig::default(), false).unwrap();
        let s = &out.stats;
        assert_eq!(s.pairs, 5 + 4 + 3);
        assert!(s.points > 250, "{s:?}");
        assert!(s.mean_track_length > 4.0, "{s:?}");
        assert!(s.mean_reprojection_px < 1e-3, "{s:?}");
        for (p, c) in &out.points {
            let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let nearest = o
                .points
                .iter()
                .map(|q| (q - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 1e-4, "a point {nearest} from every true one");
            // The mean of six flat colours 0.0, 0.1, …: somewhere in their range.
            assert!(c[0] >= 0.0 && c[0] <= 0.5 && (c[1] - 0.5).abs() < 1e-5);
        }
    }

    fn stray_points(o: &OracleMatcher, cfg: &PointsConfig) -> (usize, TriangulationStats) {
        let views = posed(o);
        let out = triangulate_views(&views, o, cfg, false).unwrap();
        let wrong = out
            .points
            .iter()
            .filter(|(p, _)| {
                let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                o.points.iter().all(|q| (q - p).norm() > 0.05)
            })
            .count();
        (wrong, out.stats)
    }

    #[test]
    fn outlier_matches_are_filtered_before_they_make_points() {
        // One wrong match in five: the epipolar test drops most, the few that lie near their
        // epipolar line by chance become two-view points.
        let (wrong, s) = stray_points(&oracle(60), &PointsConfig::default());
        assert!(s.epipolar_inliers < s.matches, "{s:?}");
        assert!(s.points > 250, "{s:?}");
        assert!(
            wrong * 10 < s.points,
            "{wrong} stray points of {}",
            s.points
        );
        // Wrong matches outnumbering the right ones: tracks of three views or more stay clean.
        let strict = PointsConfig {
            min_track_views: 3,
            ..PointsConfig::default()
        };
        let (wrong, s) = stray_points(&oracle(400), &strict);
        assert!(s.points > 250, "{s:?}");
        assert!(
            wrong * 50 < s.points,
            "{wrong} stray points of {}",
            s.points
        );
    }

    #[test]
    fn track_sets_refuse_two_keypoints_of_one_view() {
        // Keypoints 0, 1 in view 0; 2 in view 1; 3 in view 2.
        let mut sets = TrackSets::new([0, 0, 1, 2].into_iter());
        assert!(sets.join(0, 2));
        assert!(sets.join(2, 3));
        assert!(
            !sets.join(1, 3),
            "keypoint 1 would share a track with keypoint 0"
        );
        assert!(sets.join(3, 0), "already one track");
        assert_ne!(sets.find(1), sets.find(0));
        assert_eq!(sets.find(3), sets.find(0));
    }

    /// The oracle's matches plus, for every point, a wrong match to the true keypoint of another
    /// point that lies close to its epipolar line (repetitive texture: right-looking, wrong).
    struct RepetitiveMatcher(OracleMatcher);

    impl Matcher for RepetitiveMatcher {
        fn name(&self) -> &str {
            "repetitive"
        }
        fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError> {
            let o = &self.0;
            let (va, vb) = (o.view_of(a), o.view_of(b));
            let views = posed(o);
            let f = fundamental(&views[va], &views[vb]).expect("a baseline");
            let seen: Vec<([f32; 2], [f32; 2])> = o
                .points
                .iter()
                .filter_map(|p| Some((o.project(va, p)?, o.project(vb, p)?)))
                .collect();
            let mut out: Vec<Match> = Vec::new();
            for (i, &(pa, pb)) in seen.iter().enumerate() {
                out.push(Match {
                    a: pa,
                    b: pb,
                    score: 1.0,
                });
                let wrong = seen
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, &(_, qb))| {
                        let m = Match {
                            a: pa,
                            b: qb,
                            score: 1.0,
                        };
                        (sampson_px(&f, &m), m)
                    })
                    .min_by(|x, y| x.0.total_cmp(&y.0));
                if let Some((d, m)) = wrong
                    && d > 0.01
                    && d < 1.5
                {
                    out.push(m);
                }
            }
            Ok(out)
        }
    }

    #[test]
    fn wrong_matches_near_their_epipolar_line_do_not_break_the_tracks() {
        let m = RepetitiveMatcher(oracle(0));
        let views = posed(&m.0);
        let out = triangulate_views(&views, &m, &PointsConfig::default(), false).unwrap();
        let s = &out.stats;
        assert!(s.conflicting_matches > 50, "{s:?}");
        assert!(s.points > 250, "{s:?}");
        assert!(s.mean_track_length > 4.0, "{s:?}");
        let wrong = out
            .points
            .iter()
            .filter(|(p, _)| {
                let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                m.0.points.iter().all(|q| (q - p).norm() > 0.05)
            })
            .count();
        assert!(
            wrong * 20 < s.points,
            "{wrong} stray points of {}",
            s.points
        );
    }

    /// A textured plane z = 0 seen by five cameras, and a matcher that reports every point's true
    /// projections moved by up to `noise_px` (the same keypoint of a view in every pair, as a
    /// detector's): the refinement has real texture to align.
    struct NoisyPlane {
        cameras: Vec<(Camera, Pose)>,
        images: Vec<RgbImage>,
        points: Vec<Point3<f64>>,
        noise_px: f32,
    }

    fn plane_texture(x: f64, y: f64) -> f32 {
        let (x, y) = (30.0 * x, 30.0 * y);
        (0.5 + 0.15 * (0.71 * x + 0.23 * y).sin()
            + 0.12 * (0.37 * x - 0.91 * y + 1.0).sin()
            + 0.10 * (1.13 * x + 0.57 * y + 2.0).sin()
            + 0.08 * (-0.29 * x + 1.31 * y + 3.0).sin()) as f32
    }

    fn noisy_plane(noise_px: f32) -> NoisyPlane {
        let camera = Camera::pinhole(1, 160, 120, 120.0, 120.0, 80.0, 60.0);
        let cameras: Vec<(Camera, Pose)> = (0..5)
            .map(|i| {
                let eye = Point3::new(-0.4 + 0.2 * i as f64, 0.05 * i as f64, -4.0);
                let target = Point3::new(0.1 * i as f64 - 0.2, 0.0, 0.0);
                (
                    camera.clone(),
                    Pose::look_at(eye, target, Vector3::new(0.0, -1.0, 0.0)),
                )
            })
            .collect();
        let images = cameras
            .iter()
            .map(|(cam, pose)| {
                let mut img = RgbImage::new(cam.width, cam.height);
                let centre = pose.center();
                for (x, y, p) in img.enumerate_pixels_mut() {
                    let d = pose.rotation * cam.unproject_pinhole(x as f64 + 0.5, y as f64 + 0.5);
                    let t = -centre.z / d.z;
                    let v = plane_texture(centre.x + t * d.x, centre.y + t * d.y);
                    *p = ::image::Rgb([v, v, v]);
                }
                img
            })
            .collect();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let points = (0..300)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.2..1.2),
                    rng.random_range(-0.9..0.9),
                    0.0,
                )
            })
            .collect();
        NoisyPlane {
            cameras,
            images,
            points,
            noise_px,
        }
    }

    impl Matcher for NoisyPlane {
        fn name(&self) -> &str {
            "noisy plane"
        }
        fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError> {
            let view = |img: &RgbImage| self.images.iter().position(|i| std::ptr::eq(i, img));
            let (va, vb) = (
                view(a).expect("a plane view"),
                view(b).expect("a plane view"),
            );
            let keypoint = |v: usize, k: usize| -> Option<[f32; 2]> {
                let (cam, pose) = &self.cameras[v];
                let (u, w) = cam.project_pinhole(&pose.world_to_camera(&self.points[k]))?;
                let mut rng = rand_pcg::Pcg64::seed_from_u64((k * 7 + v) as u64);
                let (du, dw): (f32, f32) = (
                    rng.random_range(-self.noise_px..=self.noise_px),
                    rng.random_range(-self.noise_px..=self.noise_px),
                );
                let (u, w) = (u as f32 + du, w as f32 + dw);
                (u > 8.0 && w > 8.0 && u < cam.width as f32 - 8.0 && w < cam.height as f32 - 8.0)
                    .then_some([u, w])
            };
            Ok((0..self.points.len())
                .filter_map(|k| {
                    Some(Match {
                        a: keypoint(va, k)?,
                        b: keypoint(vb, k)?,
                        score: 1.0,
                    })
                })
                .collect())
        }
    }

    #[test]
    fn refinement_puts_noisy_keypoints_back_on_the_surface() {
        let scene = noisy_plane(0.8);
        let views = posed_views(&scene.images, &scene.cameras);
        let mean_off_plane = |cfg: &PointsConfig| {
            let out = triangulate_views(&views, &scene, cfg, false).unwrap();
            let off = out
                .points
                .iter()
                .map(|(p, _)| (p[2] as f64).abs())
                .sum::<f64>()
                / out.points.len().max(1) as f64;
            (off, out.stats)
        };
        let keypoints = PointsConfig {
            refine_search_px: 0.0,
            ..PointsConfig::default()
        };
        let (raw, raw_stats) = mean_off_plane(&keypoints);
        let (refined, stats) = mean_off_plane(&PointsConfig::default());
        assert!(raw_stats.points > 200, "{raw_stats:?}");
        assert_eq!(raw_stats.refined_observations, 0);
        // Most observations confirmed and kept, the points several times closer to the plane.
        assert!(stats.points * 10 > raw_stats.points * 9, "{stats:?}");
        assert!(
            stats.refined_observations
                > 4 * (stats.unconfirmed_observations + stats.untestable_observations),
            "{stats:?}"
        );
        assert!(
            refined * 4.0 < raw,
            "mean distance from the plane {refined} against {raw}"
        );
        assert!(
            stats.mean_reprojection_px < 0.5 * raw_stats.mean_reprojection_px,
            "{stats:?}"
        );
    }

    #[test]
    fn bad_input_is_an_error() {
        let o = oracle(0);
        let views = posed(&o);
        assert!(matches!(
            triangulate_views(&views[..1], &o, &PointsConfig::default(), false),
            Err(PointsError::TooFewViews(1))
        ));
        let small = RgbImage::new(10, 10);
        let mut wrong = views.clone();
        wrong[2].image = &small;
        let err = triangulate_views(&wrong, &o, &PointsConfig::default(), false).unwrap_err();
        assert!(err.to_string().contains("10×10"), "{err}");
    }

    #[test]
    fn cache_key_changes_with_poses_and_settings() {
        let o = oracle(0);
        let views = posed(&o);
        let cfg = PointsConfig::default();
        let k = cache_key(&views, "oracle", &cfg);
        assert_eq!(k, cache_key(&views, "oracle", &cfg));
        assert_ne!(k, cache_key(&views, "builtin", &cfg));
        let other = PointsConfig {
            neighbours: 2,
            ..cfg.clone()
        };
        assert_ne!(k, cache_key(&views, "oracle", &other));
        let moved = Pose::identity();
        let mut shifted = views.clone();
        shifted[0].pose = &moved;
        assert_ne!(k, cache_key(&shifted, "oracle", &cfg));
    }
}
