//! Which points a splat run starts from (`gs.init`), and the cache of triangulated ones.
//!
//! `auto` takes the scene's own sparse points when it has any and triangulates otherwise;
//! `sparse`, `triangulate` and `random` force one source. Triangulated points are cached in the
//! output folder (`points/triangulated.ply` + `triangulated.json` with a content key), so a
//! `--resume` or a re-run with the same views, poses, matcher and settings reuses them instead
//! of matching again. Too few points (a capture without texture, or degenerate baselines) fall
//! back to random initialisation with a warning, and the run record says so.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{
    ColouredPoint, PointsConfig, PointsError, PosedImage, TriangulationStats, ply,
    triangulate_views,
};
use crate::models::matcher::Matcher;

/// Configuration `gs.init`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitMode {
    /// The scene's sparse points if it has any, else triangulated ones.
    #[default]
    Auto,
    /// The scene's sparse points (an error if it has none).
    Sparse,
    /// Points triangulated by homer, even when the scene has its own.
    Triangulate,
    /// Random points in the training frustums.
    Random,
}

/// Where the points of a run came from (for the run record and the console).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum PointsOrigin {
    Scene {
        count: usize,
    },
    Triangulated {
        count: usize,
        cached: bool,
        stats: TriangulationStats,
    },
    /// No points: training initialises randomly; `reason` says why.
    Random {
        reason: String,
    },
}

impl PointsOrigin {
    pub fn describe(&self) -> String {
        match self {
            Self::Scene { count } => format!("{count} sparse points of the scene"),
            Self::Triangulated {
                count,
                cached,
                stats,
            } => format!(
                "{count} points triangulated by homer{} (mean track {:.2} views, mean \
                 reprojection error {:.3} px)",
                if *cached { ", from the cache" } else { "" },
                stats.mean_track_length,
                stats.mean_reprojection_px
            ),
            Self::Random { reason } => format!("random initialisation: {reason}"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    #[error(
        "gs.init = \"sparse\" but the scene has no sparse points; use \"auto\" or \"triangulate\""
    )]
    NoScenePoints,
    #[error(transparent)]
    Points(#[from] PointsError),
    #[error(transparent)]
    Ply(#[from] ply::PointsPlyError),
    #[error(transparent)]
    Write(#[from] crate::fsutil::WriteError),
}

#[derive(Serialize, Deserialize)]
struct CacheRecord {
    key: String,
    stats: TriangulationStats,
}

/// The cache's two files inside `dir`.
pub fn cache_paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join("triangulated.ply"), dir.join("triangulated.json"))
}

fn read_cache(dir: &Path, key: &str) -> Option<(Vec<ColouredPoint>, TriangulationStats)> {
    let (ply_path, json_path) = cache_paths(dir);
    let record: CacheRecord =
        serde_json::from_str(&std::fs::read_to_string(json_path).ok()?).ok()?;
    if record.key != key {
        return None;
    }
    match ply::load(&ply_path) {
        Ok(points) if points.len() == record.stats.points => Some((points, record.stats)),
        Ok(_) => None,
        Err(e) => {
            tracing::warn!("ignoring the points cache: {e}");
            None
        }
    }
}

/// Whether `mode` triangulates, given whether the scene has points of its own (`sparse` without
/// points is an error, reported by [`resolve_points`]). Callers use it to build a matcher only
/// when one will run.
pub fn triangulates(mode: InitMode, scene_has_points: bool) -> bool {
    match mode {
        InitMode::Random | InitMode::Sparse => false,
        InitMode::Auto => !scene_has_points,
        InitMode::Triangulate => true,
    }
}

/// The points a run of `mode` starts from. `scene_points` are the scene's own; triangulation
/// (when needed) uses `views` and `matcher`, and caches into `cache_dir` when given.
pub fn resolve_points(
    mode: InitMode,
    scene_points: Vec<ColouredPoint>,
    views: &[PosedImage<'_>],
    matcher: &dyn Matcher,
    cfg: &PointsConfig,
    cache_dir: Option<&Path>,
    show_progress: bool,
) -> Result<(Vec<ColouredPoint>, PointsOrigin), ResolveError> {
    if !triangulates(mode, !scene_points.is_empty()) {
        return match mode {
            InitMode::Random => Ok((
                Vec::new(),
                PointsOrigin::Random {
                    reason: "gs.init = \"random\"".into(),
                },
            )),
            _ if scene_points.is_empty() => Err(ResolveError::NoScenePoints),
            _ => {
                let count = scene_points.len();
                Ok((scene_points, PointsOrigin::Scene { count }))
            }
        };
    }
    let key = super::cache_key(views, matcher.name(), cfg);
    let (points, stats, cached) = match cache_dir.and_then(|d| read_cache(d, &key)) {
        Some((points, stats)) => (points, stats, true),
        None => {
            let t = triangulate_views(views, matcher, cfg, show_progress)?;
            if let Some(dir) = cache_dir {
                crate::fsutil::ensure_dir(dir)?;
                let (ply_path, json_path) = cache_paths(dir);
                ply::save(&t.points, &ply_path)?;
                crate::fsutil::write_json_atomic(
                    &json_path,
                    &CacheRecord {
                        key: key.clone(),
                        stats: t.stats.clone(),
                    },
                )?;
            }
            (t.points, t.stats, false)
        }
    };
    if points.len() < cfg.min_points {
        let reason = format!(
            "triangulation gave {} points from {} matches over {} view pairs (fewer than \
             points.min_points = {}): too little texture or too short baselines",
            points.len(),
            stats.matches,
            stats.pairs,
            cfg.min_points
        );
        tracing::warn!("{reason}; falling back to random initialisation");
        return Ok((Vec::new(), PointsOrigin::Random { reason }));
    }
    let count = points.len();
    Ok((
        points,
        PointsOrigin::Triangulated {
            count,
            cached,
            stats,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::RgbImage;
    use crate::models::matcher::{Match, MatcherError};
    use crate::scene::{Camera, Pose};
    use nalgebra::{Point3, Vector3};
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Matches a fixed grid of 3D points between any two of its views; counts its calls.
    struct GridMatcher {
        cameras: Vec<(Camera, Pose)>,
        images: Vec<RgbImage>,
        calls: AtomicUsize,
        points: usize,
    }

    impl Matcher for GridMatcher {
        fn name(&self) -> &str {
            "grid"
        }
        fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError> {
            self.calls.fetch_add(1, Ordering::SeqCst);
            let view = |img: &RgbImage| self.images.iter().position(|i| std::ptr::eq(i, img));
            let (Some(va), Some(vb)) = (view(a), view(b)) else {
                return Ok(Vec::new());
            };
            let project = |v: usize, p: &Point3<f64>| {
                let (c, pose) = &self.cameras[v];
                let (u, w) = c.project_pinhole(&pose.world_to_camera(p)).unwrap();
                [u as f32, w as f32]
            };
            Ok((0..self.points)
                .map(|i| {
                    let p = Point3::new(
                        (i % 10) as f64 * 0.1 - 0.45,
                        (i / 10) as f64 * 0.1 - 0.45,
                        0.1 * (i % 3) as f64,
                    );
                    Match {
                        a: project(va, &p),
                        b: project(vb, &p),
                        score: 1.0,
                    }
                })
                .collect())
        }
    }

    fn matcher(points: usize) -> GridMatcher {
        let camera = Camera::pinhole(1, 100, 100, 100.0, 100.0, 50.0, 50.0);
        GridMatcher {
            cameras: (0..4)
                .map(|i| {
                    let eye = Point3::new(-0.6 + 0.4 * i as f64, 0.0, -3.0);
                    let pose = Pose::look_at(eye, Point3::origin(), Vector3::new(0.0, -1.0, 0.0));
                    (camera.clone(), pose)
                })
                .collect(),
            images: (0..4).map(|_| RgbImage::new(100, 100)).collect(),
            calls: AtomicUsize::new(0),
            points,
        }
    }

    fn posed(m: &GridMatcher) -> Vec<PosedImage<'_>> {
        m.images
            .iter()
            .zip(&m.cameras)
            .map(|(image, (camera, pose))| PosedImage {
                image,
                camera,
                pose,
            })
            .collect()
    }

    #[test]
    fn modes_pick_their_source_and_the_cache_is_reused() {
        let m = matcher(100);
        let views = posed(&m);
        let cfg = PointsConfig {
            min_points: 50,
            ..PointsConfig::default()
        };
        let own = vec![([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])];
        let (p, origin) =
            resolve_points(InitMode::Auto, own.clone(), &views, &m, &cfg, None, false).unwrap();
        assert_eq!((p.len(), origin), (1, PointsOrigin::Scene { count: 1 }));
        assert_eq!(m.calls.load(Ordering::SeqCst), 0);
        assert!(matches!(
            resolve_points(InitMode::Sparse, Vec::new(), &views, &m, &cfg, None, false),
            Err(ResolveError::NoScenePoints)
        ));
        let (p, origin) =
            resolve_points(InitMode::Random, own.clone(), &views, &m, &cfg, None, false).unwrap();
        assert!(p.is_empty() && matches!(origin, PointsOrigin::Random { .. }));

        let dir = tempfile::tempdir().unwrap();
        let (p, origin) = resolve_points(
            InitMode::Triangulate,
            own,
            &views,
            &m,
            &cfg,
            Some(dir.path()),
            false,
        )
        .unwrap();
        assert_eq!(p.len(), 100);
        assert!(matches!(
            origin,
            PointsOrigin::Triangulated { cached: false, .. }
        ));
        let calls = m.calls.load(Ordering::SeqCst);
        assert!(calls > 0);
        let (again, origin) = resolve_points(
            InitMode::Auto,
            Vec::new(),
            &views,
            &m,
            &cfg,
            Some(dir.path()),
            false,
        )
        .unwrap();
        assert!(matches!(
            origin,
            PointsOrigin::Triangulated {
                cached: true,
                count: 100,
                ..
            }
        ));
        assert_eq!(again.len(), 100);
        assert_eq!(
            m.calls.load(Ordering::SeqCst),
            calls,
            "the cache was not used"
        );
        // Other settings: the cache does not apply.
        let other = PointsConfig {
            neighbours: 1,
            ..cfg.clone()
        };
        let (_, origin) = resolve_points(
            InitMode::Auto,
            Vec::new(),
            &views,
            &m,
            &other,
            Some(dir.path()),
            false,
        )
        .unwrap();
        assert!(matches!(
            origin,
            PointsOrigin::Triangulated { cached: false, .. }
        ));
    }

    #[test]
    fn too_few_points_fall_back_to_random_and_say_why() {
        let m = matcher(20);
        let views = posed(&m);
        let (p, origin) = resolve_points(
            InitMode::Auto,
            Vec::new(),
            &views,
            &m,
            &PointsConfig::default(),
            None,
            false,
        )
        .unwrap();
        assert!(p.is_empty());
        let PointsOrigin::Random { reason } = origin else {
            panic!("expected a fallback, got {origin:?}");
        };
        assert!(
            reason.contains("20 points") && reason.contains("min_points"),
            "{reason}"
        );
    }
}
