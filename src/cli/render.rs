//! `homer render`: renders a splat model (`.ply`) or a NeRF (`homer train --backend nerf`'s
//! `model`, told apart by its magic bytes) at a scene's test poses, or along a camera path
//! interpolated through all its poses, to PNG frames (and, for a path, `OUT/preview.gif`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use homer::field::gs::ply;
use homer::field::nerf::model::{NerfModel, is_nerf_file};
use homer::scene::{LoadOptions, Scene, Split};

use super::CommonArgs;
use super::train::render_name;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The model: a 3DGS .ply or a NeRF model file.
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
    /// Where to render (`auto`: a hardware GPU when built with `--features gpu`, else the CPU).
    #[arg(long, value_enum, default_value = "auto")]
    pub device: homer::compute::DeviceRequest,
}

/// A frame to render: file name, camera, pose.
pub(super) type Job = (String, homer::scene::Camera, homer::scene::Pose);

/// `frames` frames along the path through all views (in name order), named `frame_NNNNN.png`.
pub(super) fn path_jobs(scene: &Scene, frames: usize) -> anyhow::Result<Vec<Job>> {
    let first = scene.views.first().context("the scene has no views")?;
    let camera = scene.camera(first).clone();
    let poses: Vec<_> = scene.views.iter().map(|v| v.cam_to_world).collect();
    Ok(homer::render::camera_path(&poses, frames)
        .into_iter()
        .enumerate()
        .map(|(i, p)| (format!("frame_{i:05}.png"), camera.clone(), p))
        .collect())
}

/// A trained model of either backend.
pub(super) enum Model {
    /// The splats, their SH degree and the device they render on.
    Splats(homer::field::gs::splats::Splats, u32, burn::tensor::Device),
    /// The model and the device it renders on.
    Nerf(Box<NerfModel>, burn::tensor::Device),
}

/// One frame of a model for a camera and pose.
type RenderFrame<'a> = Box<
    dyn Fn(&homer::scene::Camera, &homer::scene::Pose) -> anyhow::Result<homer::image::RgbImage>
        + 'a,
>;

/// Renders every job into `out` (with a progress bar) and returns the frames.
pub(super) fn render_jobs(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &std::path::Path,
) -> anyhow::Result<Vec<homer::image::RgbImage>> {
    homer::fsutil::ensure_dir(out)?;
    let bar = homer::progress::bar(jobs.len() as u64, "render");
    let mut frames = Vec::with_capacity(jobs.len());
    // Splats are uploaded to their device once, for every frame.
    let splat_renderer;
    let render: RenderFrame = match model {
        Model::Splats(splats, degree, device) => {
            splat_renderer = homer::train::gs::SplatRenderer::new(splats, *degree, device);
            Box::new(|camera, pose| Ok(splat_renderer.render(camera, pose, background)?))
        }
        Model::Nerf(nerf, device) => Box::new(move |camera, pose| {
            Ok(homer::field::nerf::render::render_image(
                nerf, camera, pose, device,
            )?)
        }),
    };
    for (name, camera, pose) in jobs {
        let img = render(camera, pose).with_context(|| format!("rendering {name}"))?;
        homer::image::save_rgb(&img, &out.join(name))?;
        frames.push(img);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(frames)
}

pub fn run(common: &CommonArgs, args: RenderArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let model = if is_nerf_file(&args.model) {
        let device = homer::compute::select(args.device)?;
        tracing::info!("rendering on {}", device.description);
        Model::Nerf(Box::new(NerfModel::load(&args.model)?), device.device)
    } else {
        let device = homer::compute::select(args.device)?;
        tracing::info!("rendering on {}", device.description);
        let (splats, degree) =
            ply::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
        Model::Splats(splats, degree, device.device)
    };
    let scene = Scene::load(
        &args.scene,
        &LoadOptions {
            image_folder: args.images.clone(),
        },
    )
    .with_context(|| format!("loading the scene {}", args.scene.display()))?;
    homer::fsutil::ensure_dir(&args.out)?;
    let jobs: Vec<Job> = match args.path {
        Some(frames) => path_jobs(&scene, frames)?,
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
    let frames = render_jobs(&model, &jobs, config.gs.background, &args.out)?;
    if args.path.is_some() {
        // An animated preview beside the frames (what report.html shows for a path).
        let gif = args.out.join("preview.gif");
        homer::report::html::write_gif(&gif, &frames, 12)
            .with_context(|| format!("writing {}", gif.display()))?;
    }
    let what = match &model {
        Model::Splats(splats, ..) => format!("{} splats", splats.len()),
        Model::Nerf(nerf, _) => format!("a NeRF trained {} steps", nerf.steps),
    };
    println!(
        "rendered {} frames of {what} to {}",
        jobs.len(),
        args.out.display()
    );
    Ok(())
}
