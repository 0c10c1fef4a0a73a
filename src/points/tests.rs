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

fn posed_views<'a>(images: &'a [RgbImage], cameras: &'a [(Camera, Pose)]) -> Vec<PosedImage<'a>> {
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
