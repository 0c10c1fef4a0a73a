//! Rendering a trained model of either backend to PNG frames: at a scene's test poses (what
//! `homer train` scores), or along a camera path through all its poses (`homer render --path`,
//! the demo's path). The model is uploaded to its device once for all frames.

use std::path::Path;

use super::error::{Context, PipelineError};
use super::views::render_name;
use crate::field::nerf::model::NerfModel;
use crate::image::RgbImage;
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

/// One frame of a model for a camera and pose.
type RenderFrame<'a> = Box<dyn Fn(&Camera, &Pose) -> Result<RgbImage, PipelineError> + 'a>;

/// Renders every job into `out` (with a progress bar) and returns the frames.
pub fn render_jobs(
    model: &Model,
    jobs: &[Job],
    background: [f32; 3],
    out: &Path,
) -> Result<Vec<RgbImage>, PipelineError> {
    crate::fsutil::ensure_dir(out)?;
    let bar = crate::progress::bar(jobs.len() as u64, "render");
    let mut frames = Vec::with_capacity(jobs.len());
    // Splats are uploaded to their device once, for every frame.
    let splat_renderer;
    let render: RenderFrame = match model {
        Model::Splats(splats, degree, device) => {
            splat_renderer = crate::train::gs::SplatRenderer::new(splats, *degree, device);
            Box::new(|camera, pose| Ok(splat_renderer.render(camera, pose, background)?))
        }
        Model::Nerf(nerf, device) => Box::new(move |camera, pose| {
            Ok(crate::field::nerf::render::render_image(
                nerf, camera, pose, device,
            )?)
        }),
    };
    for (name, camera, pose) in jobs {
        let img = render(camera, pose).with_context(|| format!("rendering {name}"))?;
        crate::image::save_rgb(&img, &out.join(name))?;
        frames.push(img);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(frames)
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
