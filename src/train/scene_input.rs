//! Turning a loaded `Scene` into the trainer's in-memory views: images read once, masks
//! optionally used as ignore masks (the scene's own, and, where the user asks, the transparent
//! pixels of images with an alpha channel), sparse points converted for initialisation.

use nalgebra::Point3;

use crate::image::Mask;
use crate::scene::{Scene, SceneError, Split};

use super::{TrainInput, TrainView};

/// Which pixels of the training views the loss leaves out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IgnoreMasks {
    /// Each view's mask in the scene (`label/`), e.g. the objects to remove.
    pub scene_masks: bool,
    /// Each view's transparent pixels (alpha below one half), for captures whose background was
    /// cut away: unknown there rather than black (Brush's "masked" alpha mode). Without it an
    /// alpha channel is composited on black, and the field learns black there.
    pub alpha: bool,
}

/// Loads the views of `split` (images, and the ignore masks `ignore` asks for, united).
pub fn views_from_scene(
    scene: &Scene,
    split: Split,
    ignore: IgnoreMasks,
) -> Result<Vec<TrainView>, SceneError> {
    let mut out = Vec::new();
    for (index, view) in scene.views.iter().enumerate() {
        if view.split != split {
            continue;
        }
        let (image, transparent) = scene.load_image_and_alpha(index)?;
        let scene_mask = if ignore.scene_masks {
            scene.load_mask(index)?
        } else {
            None
        };
        let transparent = transparent.filter(|_| ignore.alpha);
        let ignore = match (scene_mask, transparent) {
            (Some(a), Some(b)) => Some(a.union(&b)),
            (a, b) => a.or(b),
        };
        out.push(TrainView {
            name: view.name.clone(),
            image,
            camera: scene.camera(view).clone(),
            cam_to_world: view.cam_to_world,
            ignore,
            filled: None,
            near_far: view.near_far,
        });
    }
    Ok(out)
}

/// The training input of a scene: its training views and sparse points.
pub fn train_input(scene: &Scene, ignore: IgnoreMasks) -> Result<TrainInput, SceneError> {
    Ok(TrainInput {
        views: views_from_scene(scene, Split::Train, ignore)?,
        points: scene
            .points
            .iter()
            .map(|p| {
                (
                    [p.xyz.x as f32, p.xyz.y as f32, p.xyz.z as f32],
                    p.rgb.map(|c| c as f32 / 255.0),
                )
            })
            .collect(),
    })
}

/// Drops the sparse points that lie on removed objects: a point is dropped when, among the
/// views whose frame it projects into, most see it inside their `masks[v]` (same order as
/// `input.views`). Without this, an empty-scene model starts with splats coloured like the
/// objects, which the inpainted views must then fight, and faint ghosts of the objects remain.
/// Returns how many points were dropped.
pub fn drop_points_inside_masks(input: &mut TrainInput, masks: &[Mask]) -> usize {
    let before = input.points.len();
    let views = &input.views;
    input.points.retain(|(xyz, _)| {
        let world = Point3::new(xyz[0] as f64, xyz[1] as f64, xyz[2] as f64);
        let (mut seen, mut inside) = (0usize, 0usize);
        for (view, mask) in views.iter().zip(masks) {
            let cam = view.cam_to_world.world_to_camera(&world);
            let Some((u, v)) = view.camera.project_pinhole(&cam) else {
                continue;
            };
            let (x, y) = (u.floor() as i64, v.floor() as i64);
            if x < 0 || y < 0 || x >= mask.width() as i64 || y >= mask.height() as i64 {
                continue;
            }
            seen += 1;
            inside += mask.get(x, y) as usize;
        }
        seen == 0 || 2 * inside <= seen
    });
    before - input.points.len()
}

/// A training view as the points stage takes it (points come before training and know nothing
/// of it, so the conversion lives on this side).
impl<'a> From<&'a TrainView> for crate::points::PosedImage<'a> {
    fn from(view: &'a TrainView) -> Self {
        Self {
            image: &view.image,
            camera: &view.camera,
            pose: &view.cam_to_world,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Camera, Pose};
    use nalgebra::Vector3;

    #[test]
    fn points_seen_inside_the_masks_are_dropped() {
        let camera = Camera::pinhole(1, 40, 30, 30.0, 30.0, 20.0, 15.0);
        let view = |x: f64| TrainView {
            name: format!("v{x}"),
            image: crate::image::RgbImage::new(40, 30),
            camera: camera.clone(),
            cam_to_world: Pose::look_at(
                Point3::new(x, 0.0, -5.0),
                Point3::new(x, 0.0, 0.0),
                Vector3::new(0.0, -1.0, 0.0),
            ),
            ignore: None,
            filled: None,
            near_far: None,
        };
        let mut input = TrainInput {
            views: vec![view(0.0), view(0.1)],
            points: vec![
                ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), // on the axis: inside the central mask
                ([2.0, 1.5, 0.0], [0.0, 1.0, 0.0]), // off to the side: outside it
                ([0.0, 0.0, -10.0], [0.0, 0.0, 1.0]), // behind every camera: kept
            ],
        };
        let central = Mask::from_fn(40, 30, |x, y| {
            (15..25).contains(&x) && (10..20).contains(&y)
        });
        let dropped = drop_points_inside_masks(&mut input, &[central.clone(), central]);
        assert_eq!(dropped, 1);
        assert_eq!(input.points.len(), 2);
        assert_eq!(input.points[0].1, [0.0, 1.0, 0.0]);
    }

    #[test]
    fn alpha_becomes_an_ignore_mask_only_when_asked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cutout.png");
        // Left column transparent, the rest opaque grey.
        ::image::RgbaImage::from_fn(4, 2, |x, _| {
            ::image::Rgba([90, 90, 90, if x == 0 { 0 } else { 255 }])
        })
        .save(&path)
        .unwrap();
        let camera = Camera::pinhole(1, 4, 2, 4.0, 4.0, 2.0, 1.0);
        let scene = Scene {
            root: dir.path().to_path_buf(),
            image_dir: dir.path().to_path_buf(),
            pose_source: crate::scene::PoseSource::InMemory,
            cameras: [(1, camera)].into_iter().collect(),
            views: vec![crate::scene::View {
                name: "cutout.png".into(),
                image_path: path,
                camera_id: 1,
                cam_to_world: Pose::look_at(
                    Point3::new(0.0, 0.0, -3.0),
                    Point3::origin(),
                    Vector3::new(0.0, -1.0, 0.0),
                ),
                mask_path: None,
                test_mask_path: None,
                split: Split::Train,
                near_far: None,
            }],
            points: Vec::new(),
            notes: Default::default(),
        };
        let plain = views_from_scene(&scene, Split::Train, IgnoreMasks::default()).unwrap();
        assert_eq!(plain[0].ignore, None);
        // Composited on black where transparent.
        assert_eq!(plain[0].image.get_pixel(0, 1).0, [0.0; 3]);
        let masked = views_from_scene(
            &scene,
            Split::Train,
            IgnoreMasks {
                alpha: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(masked[0].ignore, Some(Mask::from_fn(4, 2, |x, _| x == 0)));
    }
}
