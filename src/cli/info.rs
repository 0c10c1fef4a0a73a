//! `homer info`: prints a scene as homer loads it (pose source, views and split, resolution,
//! cameras, masks, points), so a user sees what the loader decided before training on it.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use homer::scene::{LoadOptions, Scene, colmap_cameras};

use super::CommonArgs;

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Scene folder.
    #[arg(long)]
    pub scene: PathBuf,
    /// Image folder under the scene (e.g. images_4); default: first of images_4, images_8,
    /// images_2, images.
    #[arg(long)]
    pub images: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(_common: &CommonArgs, args: InfoArgs) -> anyhow::Result<()> {
    let options = LoadOptions {
        image_folder: args.images.clone(),
    };
    let scene = Scene::load(&args.scene, &options)
        .with_context(|| format!("loading scene {}", args.scene.display()))?;
    let summary = scene.summary();
    // The COLMAP cameras shipped beside LLFF poses are not used for intrinsics; show them so the
    // user sees what was set aside.
    let shipped = if scene.pose_source == homer::scene::PoseSource::LlffPosesBounds {
        colmap_cameras(&args.scene).context("reading the COLMAP cameras beside the poses")?
    } else {
        None
    };
    if args.json {
        let mut value = serde_json::to_value(&summary).context("encoding the summary")?;
        if let (Some((path, cameras)), Some(obj)) = (&shipped, value.as_object_mut()) {
            obj.insert(
                "colmap_cameras_unused".into(),
                serde_json::json!({ "path": path, "cameras": cameras }),
            );
        }
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        println!("{summary}");
        if let Some((path, cameras)) = shipped {
            println!(
                "{} (not used: poses and intrinsics come from poses_bounds.npy):",
                path.display()
            );
            for c in cameras.values() {
                println!(
                    "  camera {} {} {}×{} params={:?}",
                    c.id,
                    c.model.colmap_name(),
                    c.width,
                    c.height,
                    c.params
                );
            }
        }
    }
    Ok(())
}
