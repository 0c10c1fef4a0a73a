//! Turning a loaded `Scene` into the trainer's in-memory views: images read once, masks
//! optionally used as ignore masks, sparse points converted for initialisation.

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
