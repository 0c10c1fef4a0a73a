//! Rendering a trained model of either backend to PNG frames: at a scene's test poses (what
//! `homer train` scores), or along a camera path through all its poses (`homer render --path`,
//! the demo's path). The model is uploaded to its device once for all frames. [`render_outputs`]
//! also writes depth maps (`render::depth`) when asked.

use std::path::Path;

use super::error::{Context, PipelineError};
use super::views::render_name;
use crate::field::nerf::model::NerfModel;
use crate::image::RgbImage;
use crate::image::depth::{DEFAULT_SCALE, DepthMap};
use crate::render::depth::{DepthMethod, DepthRecord, DepthWriter};
use crate::render::outputs::Outputs;
use crate::scene::{Camera, Pose, Scene, Split};
use crate::train::TrainView;

/// A frame to render: file name, camera, pose.
pub type Job = (String, Camera, Pose);

/// `frames` frames along the path through all views (in name order), named `frame_NNNNN.png`.
pub fn path_jobs(scene: &Scene, frames: usize) -> Result<Vec<Job>, PipelineError> {
    let first = scene.views.first().context("the scene has no views")?;
    let camera = scene.camera(first).clone();
    let poses: Vec<_> = scene.views.iter().map(|v| v.cam_to_world).collect();
    Ok(crate::render::camera_path(&poses, frames)
        .into_iter()
        .enumerate()
        .map(|(i, p)| (format!("frame_{i:05}.png"), camera.clone(), p))
        .collect())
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

/// Renders every job's colour frame into `out` (with a progress bar) and returns the frames.
pub fn render_jobs(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
) -> Result<Vec<RgbImage>, PipelineError> {
    Ok(render_outputs(model, jobs, background, out, &RenderOutputs::default())?.frames)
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
    crate::fsutil::ensure_dir(out)?;
    let Outputs { rgb, depth } = what.outputs;
    let bar = crate::progress::bar(jobs.len() as u64, "render");
    let mut frames = Vec::with_capacity(jobs.len());
    // Splats are uploaded to their device once, for every frame.
    let splat_renderer;
    let (render, method): (RenderFrame, _) = match model {
        Model::Splats(splats, degree, device) => {
            splat_renderer = crate::train::gs::SplatRenderer::new(splats, *degree, device);
            let r = &splat_renderer;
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
    };
    let mut depth_writer = depth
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
            frames.push(img);
        }
        if let (Some(writer), Some(map)) = (depth_writer.as_mut(), depth_map) {
            writer
                .write(name, &map)
                .with_context(|| format!("writing the depth of {name}"))?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let depth = depth_writer
        .map(DepthWriter::finish)
        .transpose()
        .context("writing the depth record")?;
    Ok(RenderedJobs { frames, depth })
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
