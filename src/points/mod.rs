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
mod tests;
