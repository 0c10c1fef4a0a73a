//! Rendering a trained model of either backend to PNG frames: at a scene's test poses (what
//! `homer train` scores), or along a camera path (`homer render --path|--camera-path`, the
//! demo's path), with the path written beside the frames as nerfstudio's JSON and, when asked,
//! the frames as an MP4; and the training views beside their renders as `before_after.mp4`. The
//! model is uploaded to its device once for all frames.

use std::path::Path;

use super::error::{Context, PipelineError};
use super::views::render_name;
use crate::field::nerf::model::NerfModel;
use crate::image::RgbImage;
use crate::render::path::{ellipse, interp, spiral};
use crate::render::path_file::vertical_fov;
use crate::render::{CameraPath, PathFrame, PathKind};
use crate::scene::{Camera, Pose, Scene, Split};
use crate::train::TrainView;
use crate::video::{VideoInfo, VideoWriter, side_by_side};

/// The name of the camera-path JSON written beside a path's frames.
pub const CAMERA_PATH_FILE: &str = "camera_path.json";

/// The side-by-side video of the training views and their renders, in a run's output folder.
pub const BEFORE_AFTER_FILE: &str = "before_after.mp4";

/// Frames a second of `before_after.mp4`: one a training view, slow enough to compare the two
/// halves (a capture is a few dozen views, not a continuous film).
pub const BEFORE_AFTER_FPS: f64 = 10.0;

/// A frame to render: file name, camera, pose.
pub type Job = (String, Camera, Pose);

/// A path of `frames` frames at `fps` through the scene, of `kind` (see `render::path`), at the
/// scene's image size with the first view's vertical field of view (nerfstudio's centred pinhole:
/// see `render::path_file`). The key poses are the views in name order.
pub fn scene_path(
    scene: &Scene,
    kind: PathKind,
    frames: usize,
    fps: f64,
) -> Result<CameraPath, PipelineError> {
    let first = scene.views.first().context("the scene has no views")?;
    if frames == 0 {
        super::error::bail!("a camera path needs at least one frame");
    }
    let camera = scene.camera(first);
    let fov = vertical_fov(camera.fy(), camera.height);
    let poses: Vec<Pose> = scene.views.iter().map(|v| v.cam_to_world).collect();
    let generated = match kind {
        PathKind::Interp => Some(interp(&poses, frames)),
        PathKind::Spiral => spiral(&poses, scene_bounds(scene), frames),
        PathKind::Ellipse => ellipse(&poses, frames),
    }
    .with_context(|| {
        format!(
            "the scene's cameras give no {} path (no common viewing direction)",
            kind.name()
        )
    })?;
    let frame = |pose| PathFrame { pose, fov };
    Ok(CameraPath {
        width: camera.width,
        height: camera.height,
        fps,
        keyframes: poses.into_iter().map(frame).collect(),
        frames: generated.into_iter().map(frame).collect(),
        source: kind.name().to_string(),
    })
}

/// The nearest and farthest depth of the scene: its views' bounds (LLFF), else the depths of its
/// points in front of each view.
fn scene_bounds(scene: &Scene) -> Option<(f64, f64)> {
    scene
        .views
        .iter()
        .filter_map(|v| {
            v.near_far
                .or_else(|| crate::scene::llff::near_far_from_points(scene, &v.cam_to_world))
        })
        .reduce(|(n0, f0), (n1, f1)| (n0.min(n1), f0.max(f1)))
}

/// A path's frames as jobs, named `frame_NNNNN.png`.
pub fn camera_path_jobs(path: &CameraPath) -> Vec<Job> {
    path.frames
        .iter()
        .enumerate()
        .map(|(i, f)| (format!("frame_{i:05}.png"), path.camera(f.fov), f.pose))
        .collect()
}

/// What rendering a path produced.
pub struct PathRender {
    /// The frames, kept only when no video was asked for (for a GIF preview).
    pub frames: Vec<RgbImage>,
    pub video: Option<VideoInfo>,
}

/// Renders `path` into `out` (`frame_NNNNN.png`, and `camera_path.json`: the path as rendered,
/// to edit and render again) and, with `video`, encodes the frames there as they come. The
/// video's file is opened before the first frame, so an unwritable path fails at once.
pub fn render_camera_path(
    model: &Model,
    path: &CameraPath,
    background: [f32; 3],
    out: &Path,
    video: Option<&Path>,
) -> Result<PathRender, PipelineError> {
    let mut writer = video
        .map(|v| VideoWriter::create(v, path.fps))
        .transpose()?;
    crate::fsutil::ensure_dir(out)?;
    let json = out.join(CAMERA_PATH_FILE);
    path.write(&json)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut frames = Vec::new();
    render_jobs_with(
        model,
        &camera_path_jobs(path),
        background,
        out,
        &mut |img| {
            match writer.as_mut() {
                Some(w) => w.push(img)?,
                None => frames.push(img.clone()),
            }
            Ok(())
        },
    )?;
    let video = writer.map(VideoWriter::finish).transpose()?;
    Ok(PathRender { frames, video })
}

/// `out/before_after.mp4`-style video at `video`: every training view of `scene` in capture
/// (name) order as captured, with the objects, beside the same pose rendered from `model`, at
/// `fps` frames a second.
pub fn before_after_video(
    model: &Model,
    scene: &Scene,
    background: [f32; 3],
    video: &Path,
    fps: f64,
) -> Result<VideoInfo, PipelineError> {
    let mut writer = VideoWriter::create(video, fps)?;
    let render = frame_renderer(model, background);
    let train: Vec<usize> = (0..scene.views.len())
        .filter(|&i| scene.views[i].split == Split::Train)
        .collect();
    let bar = crate::progress::bar(train.len() as u64, "before/after video");
    for i in train {
        let view = &scene.views[i];
        let (captured, _) = scene.load_image_and_alpha(i)?;
        let rendered = render(scene.camera(view), &view.cam_to_world)
            .with_context(|| format!("rendering training view {}", view.name))?;
        writer.push(&side_by_side(&captured, &rendered))?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(writer.finish()?)
}

/// A trained model of either backend.
pub enum Model {
    /// The splats, their SH degree and the device they render on.
    Splats(crate::field::gs::splats::Splats, u32, burn::tensor::Device),
    /// The model and the device it renders on.
    Nerf(Box<NerfModel>, burn::tensor::Device),
}

/// One frame of a model for a camera and pose.
type RenderFrame<'a> = Box<dyn Fn(&Camera, &Pose) -> Result<RgbImage, PipelineError> + 'a>;

/// The model's renderer (splats are uploaded to their device once, for every frame).
fn frame_renderer(model: &Model, background: [f32; 3]) -> RenderFrame<'_> {
    match model {
        Model::Splats(splats, degree, device) => {
            let splat_renderer = crate::train::gs::SplatRenderer::new(splats, *degree, device);
            Box::new(move |camera, pose| Ok(splat_renderer.render(camera, pose, background)?))
        }
        Model::Nerf(nerf, device) => Box::new(move |camera, pose| {
            Ok(crate::field::nerf::render::render_image(
                nerf, camera, pose, device,
            )?)
        }),
    }
}

/// Renders every job into `out` (with a progress bar) and returns the frames.
pub fn render_jobs(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
) -> Result<Vec<RgbImage>, PipelineError> {
    let mut frames = Vec::with_capacity(jobs.len());
    render_jobs_with(model, jobs, background, out, &mut |img| {
        frames.push(img.clone());
        Ok(())
    })?;
    Ok(frames)
}

/// Renders every job into `out` (with a progress bar), handing each frame to `each` as it is
/// written, so a long path need not be held in memory.
pub fn render_jobs_with(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
    each: &mut dyn FnMut(&RgbImage) -> Result<(), PipelineError>,
) -> Result<(), PipelineError> {
    crate::fsutil::ensure_dir(out)?;
    let bar = crate::progress::bar(jobs.len() as u64, "render");
    let render = frame_renderer(model, background);
    for (name, camera, pose) in jobs {
        let img = render(camera, pose).with_context(|| format!("rendering {name}"))?;
        crate::image::save_rgb(&img, &out.join(name))?;
        each(&img)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}

/// The test views of `scene`, each named as its render is (`<stem>.png`).
pub fn scene_test_jobs(scene: &Scene) -> Vec<Job> {
    scene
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
        .collect()
}

/// Loaded views (e.g. the held-out ones a training scores), each named as its render is.
pub fn test_jobs(views: &[TrainView]) -> Vec<Job> {
    views
        .iter()
        .map(|v| (render_name(&v.name), v.camera.clone(), v.cam_to_world))
        .collect()
}
