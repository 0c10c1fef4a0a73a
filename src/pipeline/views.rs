//! The pipeline's first step: a scene folder and a prompt file become the views taking part in a
//! removal (chosen by [`Scene::removal_views`]), their images and the prompts. `homer masks`,
//! `homer remove` and the evaluations all start here; file names of the outputs are decided here
//! too, so masks and inpainted images line up with the views by name whatever the image format.

use crate::geometry::PosedCamera;
use crate::inpaint::FillGeometry;
use std::path::{Path, PathBuf};

use super::error::{Context, PipelineError, bail};
use crate::homm::{ObjectPrompt, Prompts};
use crate::image::RgbImage;
use crate::report::RunReport;
use crate::scene::{LoadOptions, Scene};

/// Where the prompts come from.
#[derive(Clone, Debug)]
pub enum PromptSource {
    /// A prompt file (JSON; see `homm::prompts`).
    File(PathBuf),
    /// One object on view NAME from that view's mask in the scene (its box and a few interior
    /// points, as a user would click): for evaluations.
    SceneMask(String),
}

/// What a removal is asked to work on.
#[derive(Clone, Debug)]
pub struct ViewsRequest {
    pub scene: PathBuf,
    pub prompts: PromptSource,
    /// Image folder under the scene (e.g. `images_4`); default: the loader's choice.
    pub images: Option<String>,
    /// Test views too (see [`Scene::removal_views`]).
    pub all_views: bool,
}

/// The scene, the views taking part (in scene order), their images and the prompts.
pub struct LoadedViews {
    pub scene: Scene,
    pub indices: Vec<usize>,
    pub names: Vec<String>,
    pub images: Vec<RgbImage>,
    pub prompts: Prompts,
}

impl LoadedViews {
    /// The views' cameras (scaled to the images as loaded) and the scene's points, for the
    /// depth-based fill (`inpaint.propagation = "depth"`).
    pub fn fill_geometry(&self) -> FillGeometry {
        scene_geometry(&self.scene, &self.indices, &self.images)
    }
}

/// The cameras of the scene's views `indices` (scaled to `images`, one per index) and the scene's
/// points: what the depth-based fill and HoMM's check by the cameras take.
pub fn scene_geometry(scene: &Scene, indices: &[usize], images: &[RgbImage]) -> FillGeometry {
    FillGeometry {
        cameras: indices
            .iter()
            .zip(images)
            .map(|(&i, image)| {
                let view = &scene.views[i];
                PosedCamera {
                    camera: scene.camera(view).scaled_to(image.width(), image.height()),
                    pose: view.cam_to_world,
                }
            })
            .collect(),
        points: scene
            .points
            .iter()
            .map(|p| [p.xyz.x as f32, p.xyz.y as f32, p.xyz.z as f32])
            .collect(),
    }
}

/// `<image name>.png`: the view's file name with its extension replaced.
pub fn mask_file_name(view_name: &str) -> String {
    let file = Path::new(view_name)
        .file_name()
        .map(PathBuf::from)
        .unwrap_or_else(|| view_name.into());
    file.with_extension("png").to_string_lossy().into_owned()
}

/// File name of a render for view `name`: its stem with `.png`.
pub fn render_name(name: &str) -> String {
    let stem = Path::new(name)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(name);
    format!("{stem}.png")
}

/// Loads the scene, picks the views and reads their images and the prompts.
pub fn load_views(
    request: &ViewsRequest,
    report: &mut RunReport,
) -> Result<LoadedViews, PipelineError> {
    let options = LoadOptions {
        image_folder: request.images.clone(),
    };
    let scene = Scene::load(&request.scene, &options)
        .with_context(|| format!("loading scene {}", request.scene.display()))?;
    let prompts = match &request.prompts {
        PromptSource::File(path) => Prompts::load(path)?,
        PromptSource::SceneMask(view) => prompts_from_scene_mask(&scene, view)?,
    };
    let indices = scene.removal_views(request.all_views, Some(&prompts.view));
    if indices.is_empty() {
        bail!("scene {} has no views", request.scene.display());
    }
    let names: Vec<String> = indices
        .iter()
        .map(|&i| scene.views[i].name.clone())
        .collect();
    if !names.contains(&prompts.view) {
        let source = match &request.prompts {
            PromptSource::File(path) => path.display().to_string(),
            PromptSource::SceneMask(_) => "--prompt-from-mask".to_string(),
        };
        bail!(
            "{source}: view {} is not among the scene's {} views (e.g. {})",
            prompts.view,
            names.len(),
            names[0]
        );
    }
    let images = report.stage("load_images", || {
        indices
            .iter()
            .map(|&i| {
                scene
                    .load_image(i)
                    .with_context(|| format!("loading image of view {}", scene.views[i].name))
            })
            .collect::<Result<Vec<_>, PipelineError>>()
    })?;
    Ok(LoadedViews {
        scene,
        indices,
        names,
        images,
        prompts,
    })
}

/// One object's prompt on `view`, from the scene's own mask of that view.
pub fn prompts_from_scene_mask(scene: &Scene, view: &str) -> Result<Prompts, PipelineError> {
    let index = scene
        .views
        .iter()
        .position(|v| v.name == view)
        .with_context(|| format!("--prompt-from-mask: no view named {view}"))?;
    let mask = scene
        .load_mask(index)?
        .with_context(|| format!("--prompt-from-mask: view {view} has no mask in the scene"))?;
    let object = ObjectPrompt::from_mask(&mask)
        .with_context(|| format!("--prompt-from-mask: the mask of {view} is empty"))?;
    Ok(Prompts {
        view: view.to_string(),
        objects: vec![object],
        keep_points: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_names_follow_the_view_whatever_its_format() {
        assert_eq!(mask_file_name("IMG_0042.JPG"), "IMG_0042.png");
        assert_eq!(mask_file_name("sub/view.jpeg"), "view.png");
        assert_eq!(render_name("view_003.jpg"), "view_003.png");
    }
}
