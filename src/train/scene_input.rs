//! Turning a loaded `Scene` into the trainer's in-memory views: images read once, masks
//! optionally used as ignore masks, sparse points converted for initialisation.

use nalgebra::Point3;

use crate::image::Mask;
use crate::scene::{Scene, SceneError, Split};

use super::{TrainInput, TrainView};

/// Loads the views of `split` (images, and masks as ignore masks when `ignore_masks`).
pub fn views_from_scene(
    scene: &Scene,
    split: Split,
    ignore_masks: bool,
) -> Result<Vec<TrainView>, SceneError> {
    let mut out = Vec::new();
    for (index, view) in scene.views.iter().enumerate() {
        if view.split != split {
            continue;
        }
        let image = scene.load_image(index)?;
        let ignore = if ignore_masks {
            scene.load_mask(index)?
        } else {
            None
        };
        out.push(TrainView {
            name: view.name.clone(),
            image,
            camera: scene.camera(view).clone(),
            cam_to_world: view.cam_to_world,
            ignore,
            near_far: view.near_far,
        });
    }
    Ok(out)
}

/// The training input of a scene: its training views and sparse points.
pub fn train_input(scene: &Scene, ignore_masks: bool) -> Result<TrainInput, SceneError> {
    Ok(TrainInput {
        views: views_from_scene(scene, Split::Train, ignore_masks)?,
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
}
