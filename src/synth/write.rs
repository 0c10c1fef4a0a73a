//! Writes a generated scene to disk in the SPIn-NeRF layout, so the same loader reads generated
//! and real scenes:
//!
//! ```text
//! images_4/<name>.png              the views at the generated size
//! images_4/label/<name>.png        union masks of the training views (0/255)
//! images_4/test_label/<name>.png   test views: where the objects would be (bbox metrics)
//! gt/<name>.png                    every view without the objects (exact ground truth)
//! objects/object_<k>/<name>.png    per-object masks of the training views
//! poses_bounds.npy, sparse/0/*.txt poses; intrinsics at 4× the image size, as SPIn-NeRF ships
//!                                  full-resolution poses beside downscaled images
//! split.json, synth.json           the split; the configuration, objects and timings
//! ```
//!
//! Nothing is overwritten: the output folder must be new or empty, and every file goes through
//! the atomic writers.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::{SynthError, SynthObject, SynthScene};
use crate::fsutil;
use crate::image::{save_mask, save_rgb};
use crate::scene::Split;

/// The image folder, named as SPIn-NeRF's 4× downscaled one.
pub const IMAGE_DIR: &str = "images_4";
/// Factor between the stored intrinsics and the images (SPIn-NeRF's `images_4`).
pub const POSE_RESOLUTION_FACTOR: u32 = 4;

#[derive(Serialize)]
struct ViewRecord<'a> {
    name: &'a str,
    split: Split,
    /// Visible pixels of each object in this view.
    object_pixels: Vec<usize>,
}

#[derive(Serialize)]
struct SynthRecord<'a> {
    config: &'a super::SynthConfig,
    objects: &'a [SynthObject],
    views: Vec<ViewRecord<'a>>,
    points: usize,
    render_seconds: f64,
}

fn ensure_new_or_empty(out: &Path) -> Result<(), SynthError> {
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() {
                return Err(SynthError::NotEmpty(out.to_path_buf()));
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(fsutil::ensure_dir(out)?),
        Err(_) if out.exists() => Err(SynthError::NotEmpty(out.to_path_buf())),
        Err(source) => Err(SynthError::Read {
            path: out.to_path_buf(),
            source,
        }),
    }
}

/// Writes `scene` under `out` (created; refused if it exists and is not empty).
pub fn write(scene: &SynthScene, out: &Path) -> Result<(), SynthError> {
    ensure_new_or_empty(out)?;
    let images = out.join(IMAGE_DIR);
    scene
        .views
        .par_iter()
        .try_for_each(|view| -> Result<(), SynthError> {
            save_rgb(&view.image, &images.join(&view.name))?;
            save_rgb(&view.ground_truth, &out.join("gt").join(&view.name))?;
            match view.split {
                Split::Train => {
                    save_mask(&view.union_mask, &images.join("label").join(&view.name))?;
                    for (k, mask) in view.object_masks.iter().enumerate() {
                        let dir = out.join("objects").join(format!("object_{k}"));
                        save_mask(mask, &dir.join(&view.name))?;
                    }
                }
                Split::Test => {
                    save_mask(
                        &view.union_mask,
                        &images.join("test_label").join(&view.name),
                    )?;
                }
            }
            Ok(())
        })?;

    write_pose_files(scene, out)?;

    crate::scene::write_split_file(
        &out.join(crate::scene::split::SPLIT_FILE),
        scene.views.iter().map(|v| (v.name.as_str(), v.split)),
    )?;
    let record = SynthRecord {
        config: &scene.config,
        objects: &scene.objects,
        views: scene
            .views
            .iter()
            .map(|v| ViewRecord {
                name: &v.name,
                split: v.split,
                object_pixels: v.object_masks.iter().map(|m| m.count()).collect(),
            })
            .collect(),
        points: scene.scene.points.len(),
        render_seconds: scene.render_seconds,
    };
    fsutil::write_json_atomic(&out.join("synth.json"), &record)?;
    Ok(())
}

/// The scene's poses with intrinsics at [`POSE_RESOLUTION_FACTOR`]× the image size, as COLMAP
/// text (with the sparse points) and LLFF `poses_bounds.npy`, through the scene module's writers.
fn write_pose_files(scene: &SynthScene, out: &Path) -> Result<(), SynthError> {
    let mut full_size = scene.scene.clone();
    for camera in full_size.cameras.values_mut() {
        *camera = camera.scaled_to(
            camera.width * POSE_RESOLUTION_FACTOR,
            camera.height * POSE_RESOLUTION_FACTOR,
        );
    }
    crate::scene::write_colmap_text(&out.join("sparse").join("0"), &full_size)?;
    crate::scene::write_poses_bounds(&out.join(crate::scene::POSES_BOUNDS_FILE), &full_size)?;
    Ok(())
}
