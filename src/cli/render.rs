//! `homer render`: renders a splat model (`.ply`) at a scene's test poses, or along a camera
//! path interpolated through all its poses, to PNG frames.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use homer::field::gs::ply;
use homer::scene::{LoadOptions, Scene, Split};

use super::CommonArgs;
use super::train::render_name;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The model (3DGS .ply).
    #[arg(long)]
    pub model: PathBuf,
    /// Scene whose cameras to render.
    #[arg(long)]
    pub scene: PathBuf,
    #[arg(long)]
    pub images: Option<String>,
    #[arg(long)]
    pub out: PathBuf,
    /// Render N frames along a path through all views (in name order) instead of the test views.
    #[arg(long, value_name = "N")]
    pub path: Option<usize>,
}

pub fn run(common: &CommonArgs, args: RenderArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let (splats, degree) =
        ply::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    let scene = Scene::load(
        &args.scene,
        &LoadOptions {
            image_folder: args.images.clone(),
        },
    )
    .with_context(|| format!("loading the scene {}", args.scene.display()))?;
    homer::fsutil::ensure_dir(&args.out)?;
    let jobs: Vec<(String, homer::scene::Camera, homer::scene::Pose)> = match args.path {
        Some(frames) => {
            let first = scene.views.first().context("the scene has no views")?;
            let camera = scene.camera(first).clone();
            let poses: Vec<_> = scene.views.iter().map(|v| v.cam_to_world).collect();
            homer::render::camera_path(&poses, frames)
                .into_iter()
                .enumerate()
                .map(|(i, p)| (format!("frame_{i:05}.png"), camera.clone(), p))
                .collect()
        }
        None => scene
            .views
            .iter()
            .filter(|v| v.split == Split::Test)
            .map(|v| {
                (
                    render_name(&v.name),
                    scene.camera(v).clone(),
                    v.cam_to_world,
                )
            })
            .collect(),
    };
    let bar = homer::progress::bar(jobs.len() as u64, "render");
    for (name, camera, pose) in &jobs {
        let img = homer::train::render_image(&splats, degree, camera, pose, config.gs.background)
            .with_context(|| format!("rendering {name}"))?;
        homer::image::save_rgb(&img, &args.out.join(name))?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!(
        "rendered {} frames of {} splats to {}",
        jobs.len(),
        splats.len(),
        args.out.display()
    );
    Ok(())
}
