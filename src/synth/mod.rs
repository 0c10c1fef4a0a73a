//! Procedural removal scenes with exact ground truth: a textured ground and back wall, K
//! removable objects standing in the middle, and a forward-facing camera path, ray cast exactly.
//!
//! They give every later stage (matching, mask propagation, inpainting, reconstruction, metrics)
//! test data whose answer is known: the image without the objects, each object's mask in every
//! view, the poses and the intrinsics. Generation is deterministic for a seed (rand_pcg for the
//! layout, pure per-pixel functions for rendering), so tests can compare bytes.
//!
//! Submodules: `texture` (procedural patterns), `geometry` (ray–shape intersection), `layout`
//! (object placement, camera path), `render` (per-view images and masks), `write` (the
//! SPIn-NeRF folder layout on disk).

pub mod geometry;
pub mod layout;
pub mod phantom;
pub mod planar;
pub mod render;
pub mod texture;
pub mod write;

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

pub use geometry::Shape;
pub use layout::SynthObject;
pub use write::write;

use crate::image::{Mask, RgbImage};
use crate::scene::{Camera, Pose, PoseSource, Scene, ScenePoint, Split, View};

/// Parameters of a generated scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Number of training views (with the objects).
    pub views: u32,
    /// Number of held-out test views (without the objects).
    pub test_views: u32,
    pub width: u32,
    pub height: u32,
    /// Number of removable objects (0: a plain scene for reconstruction tests).
    pub objects: u32,
    pub seed: u64,
    /// Focal length in units of the image width (fx = fy = focal · width).
    pub focal: f64,
    /// Horizontal half-axis of the elliptical camera path (world units; the wall is 10 away).
    pub path_radius: f64,
    /// Number of sparse points sampled on visible surfaces (for 3DGS initialisation).
    pub points: u32,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            views: 24,
            test_views: 8,
            width: 320,
            height: 240,
            objects: 1,
            seed: 0,
            focal: 0.9,
            path_radius: 0.5,
            points: 4000,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid synth configuration: {0}")]
    Config(String),
    #[error("could not place {0} non-overlapping objects; use fewer objects")]
    Placement(u32),
    #[error("refusing to write into {0}: the folder exists and is not empty")]
    NotEmpty(PathBuf),
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] crate::fsutil::WriteError),
    #[error(transparent)]
    Image(#[from] crate::image::ImageIoError),
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
}

/// Everything generated for one view, in memory.
#[derive(Clone, Debug)]
pub struct SynthView {
    pub name: String,
    pub split: Split,
    /// What the camera sees: with the objects for training views, without them for test views.
    pub image: RgbImage,
    /// The same view without any object (exact).
    pub ground_truth: RgbImage,
    /// Per object, the pixels whose centre ray first meets it (also for test views: where the
    /// object would be).
    pub object_masks: Vec<Mask>,
    /// Union of `object_masks`.
    pub union_mask: Mask,
}

/// A generated scene: the `Scene` (cameras at image resolution, poses, splits, sparse points) and
/// per view the images and masks, in the same order as `scene.views` (sorted by name).
///
/// The in-memory `scene` names its files relative to the folder [`write`] creates (root empty,
/// `images_4/<name>`); to read images from disk, `write` the scene and `Scene::load` the folder.
#[derive(Clone, Debug)]
pub struct SynthScene {
    pub config: SynthConfig,
    pub scene: Scene,
    pub objects: Vec<SynthObject>,
    pub views: Vec<SynthView>,
    /// Wall time of the rendering, seconds.
    pub render_seconds: f64,
}

fn validate(config: &SynthConfig) -> Result<(), SynthError> {
    let bad = |m: &str| Err(SynthError::Config(m.to_string()));
    if config.views == 0 {
        return bad("views must be at least 1");
    }
    if config.width < 8 || config.height < 8 {
        return bad("width and height must be at least 8 pixels");
    }
    if config.width > 8192 || config.height > 8192 {
        return bad("width and height must be at most 8192 pixels");
    }
    if !(config.focal.is_finite() && config.focal > 0.05) {
        return bad("focal must be a positive multiple of the width (e.g. 0.9)");
    }
    if !(config.path_radius.is_finite() && (0.0..=3.0).contains(&config.path_radius)) {
        return bad("path_radius must be between 0 and 3");
    }
    if config.objects > 12 {
        return bad("at most 12 objects fit in the middle of the view");
    }
    Ok(())
}

/// Generates the scene described by `config`.
pub fn generate(config: &SynthConfig) -> Result<SynthScene, SynthError> {
    generate_with_progress(config, || {})
}

/// As `generate`, calling `on_view` after each rendered view (for a progress bar).
pub fn generate_with_progress(
    config: &SynthConfig,
    on_view: impl Fn() + Sync,
) -> Result<SynthScene, SynthError> {
    validate(config)?;
    let start = std::time::Instant::now();
    let mut rng = Pcg64::seed_from_u64(config.seed);
    let objects = layout::place_objects(config.objects as usize, &mut rng)
        .ok_or(SynthError::Placement(config.objects))?;
    let texture_seed: u64 = rng.random();
    let world = render::World::new(&objects, texture_seed);

    let (w, h) = (config.width, config.height);
    let f = config.focal * w as f64;
    let camera = Camera::pinhole(1, w, h, f, f, w as f64 / 2.0, h as f64 / 2.0);
    let total = (config.views + config.test_views) as usize;
    let is_test = layout::test_positions(config.test_views as usize, total);
    let target = Point3::new(layout::TARGET[0], layout::TARGET[1], layout::TARGET[2]);

    // Path order gives the names: train_000… and test_000… each follow the path, so views that
    // are adjacent by name are adjacent on the path.
    let (mut n_train, mut n_test) = (0, 0);
    let mut plan = Vec::with_capacity(total);
    for (i, &test) in is_test.iter().enumerate() {
        let pose = Pose::look_at(
            layout::eye_on_path(i, total, config.path_radius),
            target,
            Vector3::y(),
        );
        let (name, split) = if test {
            n_test += 1;
            (format!("test_{:03}.png", n_test - 1), Split::Test)
        } else {
            n_train += 1;
            (format!("train_{:03}.png", n_train - 1), Split::Train)
        };
        plan.push((name, split, pose));
    }
    plan.sort_by(|a, b| a.0.cmp(&b.0));

    let mut views = Vec::with_capacity(total);
    let mut scene_views = Vec::with_capacity(total);
    for (name, split, pose) in &plan {
        let rendered = render::render_view(&world, &camera, pose, *split == Split::Train);
        on_view();
        let union_mask = rendered
            .object_masks
            .iter()
            .fold(Mask::new(w, h), |acc, m| acc.union(m));
        let (near, far) = rendered.depth_range;
        scene_views.push(View {
            name: name.clone(),
            image_path: PathBuf::from(write::IMAGE_DIR).join(name),
            camera_id: camera.id,
            cam_to_world: *pose,
            mask_path: (*split == Split::Train)
                .then(|| PathBuf::from(write::IMAGE_DIR).join("label").join(name)),
            test_mask_path: (*split == Split::Test).then(|| {
                PathBuf::from(write::IMAGE_DIR)
                    .join("test_label")
                    .join(name)
            }),
            split: *split,
            near_far: Some((0.9 * near, 1.1 * far)),
        });
        views.push(SynthView {
            name: name.clone(),
            split: *split,
            image: rendered.image,
            ground_truth: rendered.ground_truth,
            object_masks: rendered.object_masks,
            union_mask,
        });
    }

    let points = sample_points(
        &world,
        &camera,
        &scene_views,
        config.points as usize,
        &mut rng,
    );
    let scene = Scene {
        root: PathBuf::new(),
        image_dir: PathBuf::from(write::IMAGE_DIR),
        pose_source: PoseSource::InMemory,
        cameras: BTreeMap::from([(camera.id, camera)]),
        views: scene_views,
        points,
        notes: Default::default(),
    };
    Ok(SynthScene {
        config: config.clone(),
        scene,
        objects,
        views,
        render_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Sparse points as a structure-from-motion run on the training images would find them: first
/// hits (objects included) of rays through random pixels of the training views, with their
/// shaded colour.
fn sample_points(
    world: &render::World,
    camera: &Camera,
    views: &[View],
    count: usize,
    rng: &mut Pcg64,
) -> Vec<ScenePoint> {
    let train: Vec<&View> = views.iter().filter(|v| v.split == Split::Train).collect();
    if train.is_empty() {
        return Vec::new();
    }
    let mut points = Vec::with_capacity(count);
    for i in 0..count {
        let view = train[i % train.len()];
        let u = rng.random_range(0.0..camera.width as f64);
        let v = rng.random_range(0.0..camera.height as f64);
        let sample = world.trace(&render::pixel_ray(camera, &view.cam_to_world, u, v), true);
        if !sample.t.is_finite() {
            continue;
        }
        let rgb = [sample.colour.x, sample.colour.y, sample.colour.z]
            .map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
        points.push(ScenePoint {
            id: points.len() as u64 + 1,
            xyz: sample.point,
            rgb,
            error: 0.0,
        });
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(objects: u32, seed: u64) -> SynthConfig {
        SynthConfig {
            views: 4,
            test_views: 2,
            width: 64,
            height: 48,
            objects,
            seed,
            points: 300,
            ..SynthConfig::default()
        }
    }

    #[test]
    fn same_seed_same_scene_different_seed_different() {
        let a = generate(&small(2, 3)).unwrap();
        let b = generate(&small(2, 3)).unwrap();
        let c = generate(&small(2, 4)).unwrap();
        for (va, vb) in a.views.iter().zip(&b.views) {
            assert_eq!(va.image.as_raw(), vb.image.as_raw());
            assert_eq!(va.object_masks, vb.object_masks);
        }
        assert_eq!(a.scene.points, b.scene.points);
        assert_ne!(a.objects, c.objects);
        assert_ne!(a.views[0].image.as_raw(), c.views[0].image.as_raw());
    }

    #[test]
    fn views_are_named_split_and_posed_towards_the_target() {
        let s = generate(&small(1, 0)).unwrap();
        let names: Vec<&str> = s.scene.views.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "test_000.png",
                "test_001.png",
                "train_000.png",
                "train_001.png",
                "train_002.png",
                "train_003.png"
            ]
        );
        assert_eq!(s.scene.train_views().count(), 4);
        let camera = &s.scene.cameras[&1];
        let target = Point3::new(layout::TARGET[0], layout::TARGET[1], layout::TARGET[2]);
        for view in &s.scene.views {
            let p = view.cam_to_world.world_to_camera(&target);
            let (u, v) = camera.project_pinhole(&p).unwrap();
            assert!(
                (u - 32.0).abs() < 1e-6 && (v - 24.0).abs() < 1e-6,
                "{u} {v}"
            );
            let (near, far) = view.near_far.unwrap();
            assert!(near > 0.5 && far > near);
        }
    }

    /// Independent re-cast: the nearest object hit against the nearer of the two background
    /// planes, straight from the geometry, must agree with the masks at every pixel.
    #[test]
    fn masks_match_recast_centre_rays() {
        let s = generate(&small(3, 11)).unwrap();
        let camera = &s.scene.cameras[&1];
        for (view, sv) in s.scene.views.iter().zip(&s.views) {
            for y in 0..camera.height {
                for x in 0..camera.width {
                    let ray = render::pixel_ray(
                        camera,
                        &view.cam_to_world,
                        x as f64 + 0.5,
                        y as f64 + 0.5,
                    );
                    let ground = geometry::intersect_plane(&ray, Vector3::y(), 0.0)
                        .map_or(f64::INFINITY, |h| h.t);
                    let wall = geometry::intersect_plane(&ray, Vector3::z(), layout::WALL_Z)
                        .map_or(f64::INFINITY, |h| h.t);
                    let mut best = (ground.min(wall), None);
                    for obj in &s.objects {
                        let local = geometry::Ray {
                            origin: ray.origin - obj.base_point().coords,
                            dir: ray.dir,
                        };
                        if let Some(hit) = obj.shape.intersect_local(&local)
                            && hit.t < best.0
                        {
                            best = (hit.t, Some(obj.index));
                        }
                    }
                    for (k, mask) in sv.object_masks.iter().enumerate() {
                        assert_eq!(
                            mask.get(x as i64, y as i64),
                            best.1 == Some(k),
                            "{} ({x},{y}) object {k}",
                            sv.name
                        );
                    }
                    assert_eq!(sv.union_mask.get(x as i64, y as i64), best.1.is_some());
                }
            }
        }
    }

    /// The rule: image and ground truth are bit-identical outside the union mask dilated by one
    /// pixel (the anti-aliased silhouette edge); test views equal their ground truth everywhere.
    #[test]
    fn ground_truth_equals_image_away_from_the_objects() {
        let s = generate(&small(3, 5)).unwrap();
        for v in &s.views {
            let near_objects = v.union_mask.dilated(1);
            let mut differs_inside = 0;
            for (i, (a, b)) in v.image.pixels().zip(v.ground_truth.pixels()).enumerate() {
                let inside = near_objects.as_slice()[i];
                if !inside || v.split == Split::Test {
                    assert_eq!(a, b, "{} pixel {i}", v.name);
                } else if a != b {
                    differs_inside += 1;
                }
            }
            if v.split == Split::Train {
                assert!(
                    differs_inside > v.union_mask.count() / 2,
                    "{}: objects visible",
                    v.name
                );
            }
        }
    }

    #[test]
    fn every_object_is_visible_and_plain_scenes_work() {
        let s = generate(&small(3, 21)).unwrap();
        for k in 0..3 {
            assert!(
                s.views
                    .iter()
                    .filter(|v| v.split == Split::Train)
                    .any(|v| v.object_masks[k].count() > 20),
                "object {k} never visible"
            );
        }
        assert!(s.views.iter().all(|v| v.object_masks.len() == 3));
        let plain = generate(&small(0, 21)).unwrap();
        for v in &plain.views {
            assert!(v.union_mask.is_empty() && v.object_masks.is_empty());
            assert_eq!(v.image.as_raw(), v.ground_truth.as_raw());
        }
    }

    /// The path is a small forward-facing arc: masks of views adjacent by name overlap strongly,
    /// which is what homography-based propagation between neighbours relies on.
    #[test]
    fn adjacent_training_views_see_the_objects_almost_alike() {
        let config = SynthConfig {
            views: 12,
            test_views: 4,
            ..small(2, 2)
        };
        let s = generate(&config).unwrap();
        let train: Vec<&SynthView> = s.views.iter().filter(|v| v.split == Split::Train).collect();
        for pair in train.windows(2) {
            let iou = pair[0].union_mask.iou(&pair[1].union_mask);
            assert!(iou > 0.6, "{} → {}: IoU {iou}", pair[0].name, pair[1].name);
            assert!(iou < 1.0, "the camera moves");
        }
    }

    #[test]
    fn sparse_points_lie_on_surfaces() {
        let s = generate(&small(2, 8)).unwrap();
        assert!(s.scene.points.len() > 250, "{}", s.scene.points.len());
        for p in &s.scene.points {
            let on_ground = p.xyz.y.abs() < 1e-6;
            let on_wall = (p.xyz.z - layout::WALL_Z).abs() < 1e-6;
            let on_object = s.objects.iter().any(|o| {
                let d = (p.xyz.x - o.base[0]).hypot(p.xyz.z - o.base[2]);
                d <= o.shape.footprint_radius() + 1e-6 && p.xyz.y <= o.shape.height() + 1e-6
            });
            assert!(on_ground || on_wall || on_object, "{:?}", p.xyz);
        }
    }

    #[test]
    fn bad_configs_are_refused() {
        assert!(matches!(
            generate(&SynthConfig {
                views: 0,
                ..small(1, 0)
            }),
            Err(SynthError::Config(_))
        ));
        assert!(matches!(
            generate(&SynthConfig {
                width: 2,
                ..small(1, 0)
            }),
            Err(SynthError::Config(_))
        ));
        assert!(matches!(
            generate(&SynthConfig {
                objects: 99,
                ..small(1, 0)
            }),
            Err(SynthError::Config(_))
        ));
    }
}
