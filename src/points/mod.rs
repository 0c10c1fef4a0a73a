//! homer's own sparse points, for captures that come with poses but without a point cloud
//! (LLFF `poses_bounds.npy` folders, phone apps' `transforms.json`, COLMAP models shipped
//! without `points3D`).
//!
//! The poses are known, so no structure-from-motion is needed: views are matched pairwise
//! along the capture (each with its next few neighbours, with the configured `Matcher`),
//! matches that disagree with the pair's epipolar geometry are dropped, the remaining ones are
//! chained into multi-view tracks (a union–find over the views' keypoints; a track that lands
//! on two keypoints of one view is ambiguous and dropped), and each track is triangulated and
//! checked (`geometry::triangulate`: cheirality, reprojection error, parallax). Each point is
//! coloured by the mean of its observed pixels. Splat training starts from these instead of
//! random points, which on real captures is most of the difference between a sharp model and
//! a blurred one full of floaters.

pub mod ply;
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
use crate::scene::{Camera, Pose};

/// A point and its colour: world position, RGB in [0, 1] (the trainer's `TrainInput::points`).
pub type ColouredPoint = ([f32; 3], [f32; 3]);

/// Configuration section `[points]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointsConfig {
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
    /// Keep at most this many points (longest tracks, then smallest error, first).
    pub max_points: usize,
    /// Fewer points than this after triangulation: fall back to random initialisation.
    pub min_points: usize,
}

impl Default for PointsConfig {
    fn default() -> Self {
        Self {
            neighbours: 3,
            max_epipolar_px: 2.0,
            max_reprojection_px: 2.0,
            min_parallax_deg: 1.0,
            min_track_views: 2,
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
pub struct TriangulationStats {
    pub views: usize,
    pub pairs: usize,
    pub pairs_failed: usize,
    pub matches: usize,
    pub epipolar_inliers: usize,
    pub tracks: usize,
    pub ambiguous_tracks: usize,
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

struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// Bilinear colour at continuous pixel coordinates (clamped to the image).
fn sample(image: &RgbImage, p: [f64; 2]) -> [f32; 3] {
    let (w, h) = image.dimensions();
    let x = (p[0] - 0.5).clamp(0.0, (w - 1) as f64);
    let y = (p[1] - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let px = |x, y| image.get_pixel(x, y).0;
    let (a, b, c, d) = (px(x0, y0), px(x1, y0), px(x0, y1), px(x1, y1));
    [0, 1, 2].map(|k| {
        let top = a[k] * (1.0 - fx) + b[k] * fx;
        let bottom = c[k] * (1.0 - fx) + d[k] * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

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
    let mut verified: Vec<(usize, usize, Vec<Match>)> = Vec::new();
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
        let inliers: Vec<Match> = matches
            .into_iter()
            .filter(|m| sampson_px(&f, m) <= cfg.max_epipolar_px)
            .collect();
        stats.epipolar_inliers += inliers.len();
        verified.push((a, b, inliers));
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // Tracks: union–find over keypoints.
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
        for m in matches {
            let ia = id_of(*a, m.a, &mut pixels);
            let ib = id_of(*b, m.b, &mut pixels);
            edges.push((ia, ib));
        }
    }
    let mut uf = UnionFind {
        parent: (0..pixels.len()).collect(),
    };
    for (a, b) in edges {
        uf.union(a, b);
    }
    let mut tracks: HashMap<usize, Vec<usize>> = HashMap::new();
    for i in 0..pixels.len() {
        let root = uf.find(i);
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
    let results: Vec<Result<(Vec<usize>, crate::geometry::triangulate::Triangulated), Rejection>> =
        tracks
            .par_iter()
            .filter_map(|track| {
                let mut seen_views: Vec<usize> = track.iter().map(|&i| pixels[i].0).collect();
                seen_views.sort_unstable();
                seen_views.dedup();
                // Two keypoints of one view in one track: the chain of matches is inconsistent.
                if seen_views.len() != track.len() {
                    return None;
                }
                let obs: Vec<Observation> = track
                    .iter()
                    .map(|&i| {
                        let (view, pixel) = pixels[i];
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
                Some(triangulate(&obs, &checks).map(|t| (track.clone(), t)))
            })
            .collect();
    stats.ambiguous_tracks = stats.tracks - results.len();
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
                let c = sample(views[view].image, pixel);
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

/// A content key for a set of posed images and settings: cached points are reused only for the
/// same images, cameras, poses, matcher and configuration.
pub fn cache_key(views: &[PosedImage<'_>], matcher_name: &str, cfg: &PointsConfig) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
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
        o.images
            .iter()
            .zip(&o.cameras)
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
