//! `homer render`: renders a splat model (`.ply`) or a NeRF (`homer train --backend nerf`'s
//! `model`, told apart by its magic bytes) at a scene's test poses, or along a camera path
//! interpolated through all its poses, to PNG frames (and, for a path, `OUT/preview.gif`);
//! `--outputs rgb,depth` adds depth maps under `OUT/depth/` (`homer::render::depth`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use homer::field::gs::ply;
use homer::field::nerf::model::{NerfModel, is_nerf_file};
use homer::pipeline::render::{
    Job, Model, RenderOutputs, path_jobs, render_outputs, scene_test_jobs,
};
use homer::render::outputs::Outputs;
use homer::scene::{LoadOptions, Scene};

use super::CommonArgs;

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
    /// What to write per frame, comma-separated: `rgb` (colour frames), `depth` (16-bit depth
    /// PNG, value = depth × --depth-scale, 0 = no surface, and a colour preview, in OUT/depth/).
    #[arg(long, default_value = "rgb")]
    pub outputs: Outputs,
    /// 16-bit depth file value per scene unit (1000: millimetres for a scene in metres, depths
    /// up to 65.5 units).
    #[arg(long, default_value_t = homer::image::depth::DEFAULT_SCALE)]
    pub depth_scale: f32,
    /// Where to render (`auto`: a hardware GPU when built with `--features gpu`, else the CPU).
    #[arg(long, value_enum, default_value = "auto")]
    pub device: homer::compute::DeviceRequest,
}

pub fn run(common: &CommonArgs, args: RenderArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let device = homer::compute::select(args.device)?;
    tracing::info!("rendering on {}", device.description);
    let model = if is_nerf_file(&args.model) {
        Model::Nerf(Box::new(NerfModel::load(&args.model)?), device.device)
    } else {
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
        None => scene_test_jobs(&scene),
    };
    let what = RenderOutputs {
        outputs: args.outputs,
        depth_scale: args.depth_scale,
    };
    let frames = render_outputs(&model, &jobs, config.gs.background, &args.out, &what)?.frames;
    if args.path.is_some() && !frames.is_empty() {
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
        "rendered {} frames ({}) of {what} to {}",
        jobs.len(),
        args.outputs,
        args.out.display()
    );
    Ok(())
}
