//! Rendering a trained model of either backend to PNG frames: at a scene's test poses (what
//! `homer train` scores), or along a camera path (`homer render --path|--camera-path`, the
//! demo's path), with the path written beside the frames as nerfstudio's JSON and, when asked,
//! the frames as an MP4; and the training views beside their renders as `before_after.mp4`. The
//! model is uploaded to its device once for all frames. [`render_outputs`] (and a path's render)
//! also writes depth maps (`render::depth`) when asked.

use std::path::Path;

use super::error::{Context, PipelineError};
use super::views::render_name;
use crate::field::nerf::model::NerfModel;
use crate::image::RgbImage;
use crate::image::depth::{DEFAULT_SCALE, DepthMap};
use crate::render::depth::{DepthMethod, DepthRecord, DepthWriter};
use crate::render::outputs::Outputs;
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
    /// The depth record, when depth was asked for.
    pub depth: Option<DepthRecord>,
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
    what: &RenderOutputs,
) -> Result<PathRender, PipelineError> {
    let mut writer = video
        .map(|v| VideoWriter::create(v, path.fps))
        .transpose()?;
    crate::fsutil::ensure_dir(out)?;
    let json = out.join(CAMERA_PATH_FILE);
    path.write(&json)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut frames = Vec::new();
    let depth = render_outputs_with(
        model,
        &camera_path_jobs(path),
        background,
        out,
        what,
        &mut |img| {
            match writer.as_mut() {
                Some(w) => w.push(img)?,
                None => frames.push(img.clone()),
            }
            Ok(())
        },
    )?;
    let video = writer.map(VideoWriter::finish).transpose()?;
    Ok(PathRender {
        frames,
        video,
        depth,
    })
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
    let (render, _) = frame_renderer(model, background, Outputs::RGB);
    let train: Vec<usize> = (0..scene.views.len())
        .filter(|&i| scene.views[i].split == Split::Train)
        .collect();
    let bar = crate::progress::bar(train.len() as u64, "before/after video");
    for i in train {
        let view = &scene.views[i];
        let (captured, _) = scene.load_image_and_alpha(i)?;
        let (rendered, _) = render(scene.camera(view), &view.cam_to_world)
            .with_context(|| format!("rendering training view {}", view.name))?;
        let rendered = rendered.context("the renderer gave no colour frame")?;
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

/// What a render writes per frame: which outputs, and the depth files' scale (file value per
/// scene unit, `image::depth`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOutputs {
    pub outputs: Outputs,
    pub depth_scale: f32,
}

impl Default for RenderOutputs {
    fn default() -> Self {
        Self {
            outputs: Outputs::RGB,
            depth_scale: DEFAULT_SCALE,
        }
    }
}

/// What [`render_outputs`] wrote: the colour frames (none unless asked for) and the depth
/// record (when depth was asked for).
pub struct RenderedJobs {
    pub frames: Vec<RgbImage>,
    pub depth: Option<DepthRecord>,
}

/// One frame of a model for a camera and pose: colour and depth, each when asked for.
type RenderFrame<'a> =
    Box<dyn Fn(&Camera, &Pose) -> Result<(Option<RgbImage>, Option<DepthMap>), PipelineError> + 'a>;

/// The model's renderer for `outputs` and how its depth is made (splats are uploaded to their
/// device once, for every frame).
fn frame_renderer(
    model: &Model,
    background: [f32; 3],
    outputs: Outputs,
) -> (RenderFrame<'_>, DepthMethod) {
    let Outputs { rgb, depth } = outputs;
    match model {
        Model::Splats(splats, degree, device) => {
            let r = crate::train::gs::SplatRenderer::new(splats, *degree, device);
            let frame: RenderFrame = Box::new(move |camera, pose| {
                let image = rgb
                    .then(|| r.render(camera, pose, background))
                    .transpose()?;
                let depth = depth.then(|| r.render_depth(camera, pose)).transpose()?;
                Ok((image, depth))
            });
            (frame, DepthMethod::Splats)
        }
        Model::Nerf(nerf, device) => {
            let frame: RenderFrame = Box::new(move |camera, pose| {
                // Depth comes from the colour's own samples, so colour is always rendered.
                let (image, depth_map) =
                    crate::field::nerf::render::render_frame(nerf, camera, pose, device, depth)?;
                Ok((rgb.then_some(image), depth_map))
            });
            (frame, DepthMethod::Nerf)
        }
    }
}

/// Renders every job's colour frame into `out` (with a progress bar) and returns the frames.
pub fn render_jobs(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
) -> Result<Vec<RgbImage>, PipelineError> {
    Ok(render_outputs(model, jobs, background, out, &RenderOutputs::default())?.frames)
}

/// Renders every job's colour frame into `out` (with a progress bar), handing each frame to
/// `each` as it is written, so a long path need not be held in memory.
pub fn render_jobs_with(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
    each: &mut dyn FnMut(&RgbImage) -> Result<(), PipelineError>,
) -> Result<(), PipelineError> {
    render_outputs_with(
        model,
        jobs,
        background,
        out,
        &RenderOutputs::default(),
        each,
    )?;
    Ok(())
}

/// Renders every job into `out` as `what` asks: colour frames `out/<name>`, depth maps under
/// `out/depth/` (`render::depth`).
pub fn render_outputs(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
    what: &RenderOutputs,
) -> Result<RenderedJobs, PipelineError> {
    let mut frames = Vec::with_capacity(jobs.len());
    let depth = render_outputs_with(model, jobs, background, out, what, &mut |img| {
        frames.push(img.clone());
        Ok(())
    })?;
    Ok(RenderedJobs { frames, depth })
}

/// The one render loop: every job into `out` as `what` asks, each colour frame handed to
/// `each` as it is written; the depth record when depth was asked for.
pub fn render_outputs_with(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
    what: &RenderOutputs,
    each: &mut dyn FnMut(&RgbImage) -> Result<(), PipelineError>,
) -> Result<Option<DepthRecord>, PipelineError> {
    crate::fsutil::ensure_dir(out)?;
    let bar = crate::progress::bar(jobs.len() as u64, "render");
    let (render, method) = frame_renderer(model, background, what.outputs);
    let mut depth_writer = what
        .outputs
        .depth
        .then(|| DepthWriter::new(out, what.depth_scale, method))
        .transpose()
        .with_context(|| {
            format!(
                "preparing {}",
                out.join(crate::render::depth::DIR).display()
            )
        })?;
    for (name, camera, pose) in jobs {
        let (img, depth_map) = render(camera, pose).with_context(|| format!("rendering {name}"))?;
        if let Some(img) = img {
            crate::image::save_rgb(&img, &out.join(name))?;
            each(&img)?;
        }
        if let (Some(writer), Some(map)) = (depth_writer.as_mut(), depth_map) {
            writer
                .write(name, &map)
                .with_context(|| format!("writing the depth of {name}"))?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    depth_writer
        .map(DepthWriter::finish)
        .transpose()
        .context("writing the depth record")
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
