//! `homer render`: renders a splat model (`.ply`) or a NeRF (`homer train --backend nerf`'s
//! `model`, told apart by its magic bytes) to PNG frames: at a scene's test poses, along a
//! generated camera path (`--path interp|spiral|ellipse`, see `homer::render::path`), or along
//! a nerfstudio camera-path JSON (`--camera-path`). A path's frames come with `camera_path.json`
//! (the path as rendered, in nerfstudio's format, to edit and render again), and with
//! `--video FILE.mp4` an H.264 MP4 of the frames (else `OUT/preview.gif` for a path). The camera
//! path is read and the video's file opened before anything is rendered, so bad input fails
//! before any output is written. `--outputs rgb,depth` adds depth maps under `OUT/depth/`
//! (`homer::render::depth`), for the test views and for a path alike.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use homer::field::gs::ply;
use homer::field::nerf::model::{NerfModel, is_nerf_file};
use homer::pipeline::render::{
    CAMERA_PATH_FILE, Model, RenderOutputs, render_camera_path, render_outputs_with, scene_path,
    scene_test_jobs,
};
use homer::render::outputs::Outputs;
use homer::render::{CameraPath, PathKind};
use homer::scene::{LoadOptions, Scene};
use homer::video::{DEFAULT_FPS, VideoWriter};

use super::CommonArgs;

/// A generated path's length when neither `--frames` nor `--seconds` says.
const DEFAULT_SECONDS: f64 = 4.0;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The model: a 3DGS .ply or a NeRF model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Scene whose cameras to render (not needed with --camera-path).
    #[arg(long, required_unless_present = "camera_path")]
    pub scene: Option<PathBuf>,
    #[arg(long)]
    pub images: Option<String>,
    #[arg(long)]
    pub out: PathBuf,
    /// Render a camera path instead of the test views: `interp` through all views in name order,
    /// `spiral` (LLFF's, for forward-facing captures) or `ellipse` (around what the cameras look
    /// at, for 360° captures).
    #[arg(long, value_name = "KIND", value_parser = parse_path_kind, conflicts_with = "camera_path")]
    pub path: Option<PathKind>,
    /// Render the camera path of a nerfstudio camera-path JSON (its `camera_path` frames, or its
    /// `keyframes` interpolated to fps × seconds frames).
    #[arg(long, value_name = "FILE.json")]
    pub camera_path: Option<PathBuf>,
    /// Frames of a generated path (default: --seconds × --fps).
    #[arg(long, value_name = "N", conflicts_with_all = ["seconds", "camera_path"])]
    pub frames: Option<usize>,
    /// Length of a generated path in seconds (default 4).
    #[arg(long, value_name = "S", conflicts_with = "camera_path")]
    pub seconds: Option<f64>,
    /// Frames a second of the video (default 30, or the camera-path file's `fps`).
    #[arg(long, value_name = "F")]
    pub fps: Option<f64>,
    /// Also encode the frames as an H.264 MP4 video at FILE.
    #[arg(long, value_name = "FILE.mp4")]
    pub video: Option<PathBuf>,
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

/// `--path` takes a kind; the old `--path N` (a frame count) is answered with the new spelling.
fn parse_path_kind(s: &str) -> Result<PathKind, String> {
    if let Ok(n) = s.parse::<usize>() {
        return Err(format!(
            "`--path {n}` is now `--path interp --frames {n}` (--path names the kind of path: \
             interp, spiral or ellipse)"
        ));
    }
    <PathKind as clap::ValueEnum>::from_str(s, true)
        .map_err(|_| format!("`{s}` is not a path kind: interp, spiral or ellipse"))
}

pub fn run(common: &CommonArgs, args: RenderArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    // Input that can be wrong is checked before the model is loaded and anything written.
    if let Some(fps) = args.fps
        && !(fps.is_finite() && fps > 0.0)
    {
        anyhow::bail!("--fps {fps}: a frame rate must be above 0");
    }
    if let Some(s) = args.seconds
        && !(s.is_finite() && s > 0.0)
    {
        anyhow::bail!("--seconds {s}: a path's length must be above 0");
    }
    if args.frames == Some(0) {
        anyhow::bail!("--frames 0: a path needs at least one frame");
    }
    let file_path = match &args.camera_path {
        Some(file) => Some(
            CameraPath::read(file, args.fps)
                .with_context(|| format!("reading the camera path {}", file.display()))?,
        ),
        None => None,
    };
    let scene = match &args.scene {
        Some(dir) => Some(
            Scene::load(
                dir,
                &LoadOptions {
                    image_folder: args.images.clone(),
                },
            )
            .with_context(|| format!("loading the scene {}", dir.display()))?,
        ),
        None => None,
    };
    let fps = args.fps.unwrap_or(DEFAULT_FPS);
    let path = match (file_path, args.path, &scene) {
        (Some(p), ..) => Some(p),
        (None, Some(kind), Some(scene)) => {
            let frames = args.frames.unwrap_or_else(|| {
                (args.seconds.unwrap_or(DEFAULT_SECONDS) * fps)
                    .round()
                    .max(1.0) as usize
            });
            Some(scene_path(scene, kind, frames, fps)?)
        }
        _ => None,
    };
    if path.is_none() && (args.frames.is_some() || args.seconds.is_some()) {
        anyhow::bail!("--frames and --seconds set a camera path's length: add --path KIND");
    }

    let device = homer::compute::select(args.device)?;
    tracing::info!("rendering on {}", device.description);
    let model = if is_nerf_file(&args.model) {
        Model::Nerf(Box::new(NerfModel::load(&args.model)?), device.device)
    } else {
        let (splats, degree) =
            ply::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
        Model::Splats(splats, degree, device.device)
    };
    let background = config.gs.background;
    let what = RenderOutputs {
        outputs: args.outputs,
        depth_scale: args.depth_scale,
    };
    if args.video.is_some() && !what.outputs.rgb {
        anyhow::bail!("--video encodes the colour frames: add rgb to --outputs");
    }
    let (count, video) = match (&path, &scene) {
        (Some(path), _) => {
            let done = render_camera_path(
                &model,
                path,
                background,
                &args.out,
                args.video.as_deref(),
                &what,
            )?;
            if done.video.is_none() && !done.frames.is_empty() {
                // An animated preview beside the frames when no video was asked for.
                let gif = args.out.join("preview.gif");
                homer::report::html::write_gif(&gif, &done.frames, 12)
                    .with_context(|| format!("writing {}", gif.display()))?;
            }
            println!(
                "camera path ({}, {} frames at {} fps) -> {}",
                path.source,
                path.frames.len(),
                path.fps,
                args.out.join(CAMERA_PATH_FILE).display()
            );
            (path.frames.len(), done.video)
        }
        (None, Some(scene)) => {
            let jobs = scene_test_jobs(scene);
            let mut writer = args
                .video
                .as_deref()
                .map(|v| VideoWriter::create(v, fps))
                .transpose()?;
            render_outputs_with(&model, &jobs, background, &args.out, &what, &mut |img| {
                if let Some(w) = writer.as_mut() {
                    w.push(img)?;
                }
                Ok(())
            })?;
            (jobs.len(), writer.map(VideoWriter::finish).transpose()?)
        }
        (None, None) => anyhow::bail!("nothing to render: give --scene, or --camera-path"),
    };
    let what = match &model {
        Model::Splats(splats, ..) => format!("{} splats", splats.len()),
        Model::Nerf(nerf, _) => format!("a NeRF trained {} steps", nerf.steps),
    };
    println!(
        "rendered {count} frames ({}) of {what} to {}",
        args.outputs,
        args.out.display()
    );
    if let Some(v) = video {
        println!(
            "video {} ({}×{}, {} frames at {} fps, {:.1} MB, {:.1} ms a frame to encode)",
            v.path.display(),
            v.width,
            v.height,
            v.frames,
            v.fps,
            v.bytes as f64 / 1e6,
            1000.0 * v.encode_seconds / v.frames.max(1) as f64
        );
    }
    Ok(())
}
