//! `Scene::load`: one scene folder → one `Scene`, whatever produced the folder.
//!
//! Pose source, first that exists:
//! 1. COLMAP `images.bin` / `images.txt` in `sparse/0/` (or `sparse/` itself): poses and cameras
//!    from COLMAP, binary preferred when both encodings are present. Images COLMAP did not
//!    register are left out (logged); an image COLMAP names that is not in the folder is an error.
//!    A `poses_bounds.npy` beside it only contributes the near/far bounds.
//! 2. LLFF `poses_bounds.npy`: rows map to the image folder's files in sorted order, one row per
//!    image. Intrinsics are LLFF's: pinhole f, f, w/2, h/2 from each row's hwf (the full-size
//!    resolution), scaled to the images. A `cameras.bin|txt` beside it (both real scenes ship one)
//!    is only cross-checked: the poses were solved with its focal length, and NeRF-style LLFF
//!    pipelines, whose published numbers homer compares against, drop its distortion; a
//!    distortion coefficient or focal length that disagrees is logged (`tracing::warn!`) and
//!    `homer info` prints the file's model, so the choice is never silent.
//! 3. nerfstudio / instant-ngp `transforms.json` (see `nerfstudio.rs`).
//!
//! Then, whatever the source: intrinsics are scaled to the resolution of the images actually
//! used (after checking the aspect ratio agrees), all images must share one size (EXIF
//! orientation applied; a view of another size is refused by name, not resized), splits come
//! from `split.rs`, masks from `images.rs` (paired by `image::pairing`: by name, else by sorted
//! order for numbered names, near sizes resized), points from COLMAP `points3D` when present.
//! What was decided about masks and orientation is kept in `Scene::notes` for `homer info`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::colmap::{self, ColmapFormat, ColmapModel};
use super::images::{self, choose_image_dir, common_size, list_images, pair_mask_folder};
use super::llff::{self, LlffPose};
use super::nerfstudio::{self, TRANSFORMS_FILE};
use super::split::{self, SplitRule};
use super::{
    Camera, CameraModel, LoadNotes, MaskFolderNote, PoseSource, Scene, SceneError, ScenePoint,
    Split, View,
};
use crate::image::{Mask, MaskPairing, MaskTarget, RgbImage};

pub const POSES_BOUNDS_FILE: &str = "poses_bounds.npy";

/// How to load a scene; `Default` decides everything from the folder's content.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Image folder under the root (e.g. `images_4`); `None` = first of
    /// [`images::IMAGE_FOLDER_PREFERENCE`] that exists. For `transforms.json` scenes, `None`
    /// keeps each frame's `file_path`, a name looks the frames' file names up in that folder.
    pub image_folder: Option<String>,
}

impl LoadOptions {
    pub fn with_image_folder(name: impl Into<String>) -> Self {
        Self {
            image_folder: Some(name.into()),
        }
    }
}

/// The COLMAP model folder of a scene: `sparse/0` if it exists, else `sparse` if it holds a
/// model file.
pub fn colmap_dir(root: &Path) -> Option<PathBuf> {
    let sparse0 = root.join("sparse").join("0");
    if sparse0.is_dir() {
        return Some(sparse0);
    }
    let sparse = root.join("sparse");
    let has_model = ["cameras", "images", "points3D"].iter().any(|part| {
        [ColmapFormat::Binary, ColmapFormat::Text]
            .iter()
            .any(|&f| colmap::part_path(&sparse, part, f).is_file())
    });
    has_model.then_some(sparse)
}

/// The encoding of a COLMAP part present in `dir` (binary first).
fn colmap_part_format(dir: &Path, part: &str) -> Option<ColmapFormat> {
    [ColmapFormat::Binary, ColmapFormat::Text]
        .into_iter()
        .find(|&f| colmap::part_path(dir, part, f).is_file())
}

/// The COLMAP cameras a scene folder ships, and the file they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct ShippedCameras {
    pub path: PathBuf,
    pub cameras: BTreeMap<u32, Camera>,
}

impl ShippedCameras {
    /// One line: count, models, sizes, focal range, largest distortion coefficient.
    pub fn describe(&self) -> String {
        let mut models: Vec<&str> = self
            .cameras
            .values()
            .map(|c| c.model.colmap_name())
            .collect();
        models.sort_unstable();
        models.dedup();
        let mut sizes: Vec<(u32, u32)> =
            self.cameras.values().map(|c| (c.width, c.height)).collect();
        sizes.sort_unstable();
        sizes.dedup();
        let sizes: Vec<String> = sizes.iter().map(|(w, h)| format!("{w}×{h}")).collect();
        let (f_min, f_max) = self
            .cameras
            .values()
            .map(Camera::fx)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
                (lo.min(f), hi.max(f))
            });
        let k_max = self
            .cameras
            .values()
            .flat_map(|c| c.distortion().iter().map(|k| k.abs()))
            .fold(0.0f64, f64::max);
        format!(
            "{} camera(s), {} at {}, focal {f_min:.2}..{f_max:.2} px, largest |distortion| {k_max:.4}",
            self.cameras.len(),
            models.join("/"),
            sizes.join(", ")
        )
    }
}

/// COLMAP cameras shipped with a scene, whatever the pose source (for cross-checks and `info`).
pub fn colmap_cameras(root: &Path) -> Result<Option<ShippedCameras>, SceneError> {
    let Some(dir) = colmap_dir(root) else {
        return Ok(None);
    };
    let Some(format) = colmap_part_format(&dir, "cameras") else {
        return Ok(None);
    };
    let path = colmap::part_path(&dir, "cameras", format);
    let cameras = match format {
        ColmapFormat::Binary => colmap::binary::read_cameras(&path)?,
        ColmapFormat::Text => colmap::text::read_cameras(&path)?,
    };
    Ok(Some(ShippedCameras { path, cameras }))
}

fn colmap_points(dir: Option<&Path>) -> Result<Vec<ScenePoint>, SceneError> {
    let Some(dir) = dir else {
        return Ok(Vec::new());
    };
    let Some(format) = colmap_part_format(dir, "points3D") else {
        return Ok(Vec::new());
    };
    let path = colmap::part_path(dir, "points3D", format);
    let points = match format {
        ColmapFormat::Binary => colmap::binary::read_points3d(&path)?,
        ColmapFormat::Text => colmap::text::read_points3d(&path)?,
    };
    Ok(ColmapModel {
        points,
        ..Default::default()
    }
    .scene_points())
}

/// A view before splits, masks and scaling are settled.
struct PosedImage {
    name: String,
    image_path: PathBuf,
    camera_id: u32,
    cam_to_world: super::Pose,
    near_far: Option<(f64, f64)>,
}

/// What a pose source yields.
struct Posed {
    source: PoseSource,
    image_dir: PathBuf,
    cameras: BTreeMap<u32, Camera>,
    images: Vec<PosedImage>,
    points: Vec<ScenePoint>,
}

impl Scene {
    /// Loads the scene in `root` (see the module documentation of `scene::load` for the rules).
    pub fn load(root: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
        if !root.is_dir() {
            return Err(SceneError::invalid(root, "scene folder does not exist"));
        }
        let sparse = colmap_dir(root);
        let posed = if let Some(format) = sparse
            .as_deref()
            .and_then(|dir| colmap_part_format(dir, "images"))
        {
            let dir = sparse.as_deref().unwrap_or(root);
            from_colmap(root, dir, format, options)?
        } else if root.join(POSES_BOUNDS_FILE).is_file() {
            from_llff(root, sparse.as_deref(), options)?
        } else if root.join(TRANSFORMS_FILE).is_file() {
            from_nerfstudio(root, options)?
        } else {
            return Err(SceneError::invalid(
                root,
                format!(
                    "no poses: expected sparse/0/images.bin|txt, {POSES_BOUNDS_FILE} or \
                     {TRANSFORMS_FILE}"
                ),
            ));
        };
        finish(root, posed)
    }

    /// Loads view `index`'s image as RGB `f32`.
    pub fn load_image(&self, index: usize) -> Result<RgbImage, SceneError> {
        let view = self.view_at(index)?;
        Ok(crate::image::load_rgb(&view.image_path)?)
    }

    /// Loads view `index`'s image and, when the file has an alpha channel, the mask of its
    /// transparent pixels (the image is composited on black either way).
    pub fn load_image_and_alpha(
        &self,
        index: usize,
    ) -> Result<(RgbImage, Option<Mask>), SceneError> {
        let view = self.view_at(index)?;
        Ok(crate::image::load_rgba(&view.image_path)?)
    }

    /// Loads view `index`'s mask, `None` when the view has none, at the view's size (see
    /// `image::load_mask` for near sizes).
    pub fn load_mask(&self, index: usize) -> Result<Option<Mask>, SceneError> {
        let view = self.view_at(index)?;
        self.load_view_mask(view, view.mask_path.as_deref())
    }

    /// Loads view `index`'s SPIn-NeRF evaluation mask (`<image folder>/test_label/`), `None`
    /// when it has none: the region the bbox metrics are computed in.
    pub fn load_test_mask(&self, index: usize) -> Result<Option<Mask>, SceneError> {
        let view = self.view_at(index)?;
        self.load_view_mask(view, view.test_mask_path.as_deref())
    }

    fn load_view_mask(&self, view: &View, path: Option<&Path>) -> Result<Option<Mask>, SceneError> {
        let Some(path) = path else {
            return Ok(None);
        };
        let camera = self.cameras.get(&view.camera_id).ok_or_else(|| {
            SceneError::invalid(&self.root, format!("view {} has no camera", view.name))
        })?;
        Ok(Some(crate::image::load_mask(
            path,
            Some((camera.width, camera.height)),
        )?))
    }

    /// The SPIn-NeRF evaluation mask file of view `index`, if any (as paired at load time).
    pub fn test_label_path(&self, index: usize) -> Result<Option<PathBuf>, SceneError> {
        Ok(self.view_at(index)?.test_mask_path.clone())
    }

    fn view_at(&self, index: usize) -> Result<&View, SceneError> {
        self.views.get(index).ok_or_else(|| {
            SceneError::invalid(
                &self.root,
                format!(
                    "view index {index} out of range ({} views)",
                    self.views.len()
                ),
            )
        })
    }

    /// Which split rule this scene's folder implies (see `split.rs`).
    pub fn split_rule(&self) -> SplitRule {
        if self.root.join(split::SPLIT_FILE).is_file() {
            SplitRule::SplitFile
        } else if self
            .image_dir
            .join(images::SPINNERF_TEST_MASK_FOLDER)
            .is_dir()
        {
            SplitRule::SpinNerf
        } else {
            SplitRule::LlffEvery8
        }
    }

    /// The views a removal works on, in scene order: every view, except that test views are left
    /// out where they are photographed without the objects (a SPIn-NeRF layout, or a split.json
    /// as homer's generator writes) unless `all_views`; LLFF's every-8th held-out views show the
    /// objects like every other view, so they stay. `also` (the prompted view) is always in.
    /// `homer masks`, `homer remove` and the prompt page all choose their views here.
    pub fn removal_views(&self, all_views: bool, also: Option<&str>) -> Vec<usize> {
        let has_split = self.views.iter().any(|v| v.split == Split::Train)
            && self.views.iter().any(|v| v.split == Split::Test)
            && self.split_rule() != SplitRule::LlffEvery8;
        (0..self.views.len())
            .filter(|&i| {
                all_views
                    || !has_split
                    || self.views[i].split == Split::Train
                    || also == Some(self.views[i].name.as_str())
            })
            .collect()
    }
}

fn from_colmap(
    root: &Path,
    dir: &Path,
    format: ColmapFormat,
    options: &LoadOptions,
) -> Result<Posed, SceneError> {
    let image_dir = choose_image_dir(root, options.image_folder.as_deref())?;
    let model = ColmapModel::read_dir(dir, format)?;
    let images_file = colmap::part_path(dir, "images", format);
    let cameras_file = colmap::part_path(dir, "cameras", format);
    if model.cameras.is_empty() {
        return Err(SceneError::invalid(
            &cameras_file,
            "no cameras (file missing or empty) for the images in images file",
        ));
    }
    let available: std::collections::BTreeSet<String> =
        list_images(&image_dir)?.into_iter().collect();
    let mut posed = Vec::with_capacity(model.images.len());
    for image in &model.images {
        if !model.cameras.contains_key(&image.camera_id) {
            return Err(SceneError::UnknownCamera {
                path: images_file.clone(),
                image: image.name.clone(),
                camera_id: image.camera_id,
            });
        }
        let image_path = image_dir.join(&image.name);
        if !available.contains(&image.name) && !image_path.is_file() {
            return Err(SceneError::MissingImage {
                path: images_file.clone(),
                image: image.name.clone(),
                image_dir: image_dir.clone(),
            });
        }
        if image.qvec.iter().chain(&image.tvec).any(|v| !v.is_finite())
            || image.qvec.iter().map(|q| q * q).sum::<f64>() < 1e-12
        {
            return Err(SceneError::invalid(
                &images_file,
                format!("image `{}` has an invalid pose", image.name),
            ));
        }
        posed.push(PosedImage {
            name: image.name.clone(),
            image_path,
            camera_id: image.camera_id,
            cam_to_world: image.cam_to_world(),
            near_far: None,
        });
    }
    let unregistered = available.len().saturating_sub(posed.len());
    if unregistered > 0 {
        tracing::warn!(
            "{}: {unregistered} images in {} are not registered by COLMAP and are left out",
            images_file.display(),
            image_dir.display()
        );
    }
    add_llff_bounds(root, &image_dir, &available, &mut posed);
    Ok(Posed {
        source: match format {
            ColmapFormat::Text => PoseSource::ColmapText,
            ColmapFormat::Binary => PoseSource::ColmapBinary,
        },
        image_dir,
        cameras: model.cameras.clone(),
        images: posed,
        points: model.scene_points(),
    })
}

/// Near/far bounds for COLMAP-posed views from a `poses_bounds.npy` beside them (homer's
/// generator writes both; NeRF training wants the bounds). Rows map to the sorted image names
/// as in LLFF; a file that does not fit is skipped with a warning, since it is not the source of
/// the poses.
fn add_llff_bounds(
    root: &Path,
    image_dir: &Path,
    available: &std::collections::BTreeSet<String>,
    posed: &mut [PosedImage],
) {
    let path = root.join(POSES_BOUNDS_FILE);
    if !path.is_file() {
        return;
    }
    let rows = match llff::read_poses_bounds(&path) {
        Ok(rows) if rows.len() == available.len() => rows,
        Ok(rows) => {
            tracing::warn!(
                "{}: {} rows for {} images in {}; near/far bounds not used",
                path.display(),
                rows.len(),
                available.len(),
                image_dir.display()
            );
            return;
        }
        Err(err) => {
            tracing::warn!("{err}; near/far bounds not used");
            return;
        }
    };
    // `available` iterates in sorted order, the order LLFF rows follow.
    let bounds: BTreeMap<&str, (f64, f64)> = available
        .iter()
        .map(String::as_str)
        .zip(rows.iter().map(|r| r.near_far))
        .collect();
    for image in posed {
        image.near_far = bounds.get(image.name.as_str()).copied();
    }
}

fn from_llff(
    root: &Path,
    sparse: Option<&Path>,
    options: &LoadOptions,
) -> Result<Posed, SceneError> {
    let image_dir = choose_image_dir(root, options.image_folder.as_deref())?;
    let path = root.join(POSES_BOUNDS_FILE);
    let poses = llff::read_poses_bounds(&path)?;
    let names = list_images(&image_dir)?;
    if poses.len() != names.len() {
        return Err(SceneError::PoseCount {
            path,
            poses: poses.len(),
            images: names.len(),
            image_dir,
        });
    }
    // One camera per distinct hwf, numbered in order of first use.
    let mut cameras: BTreeMap<u32, Camera> = BTreeMap::new();
    let mut images = Vec::with_capacity(poses.len());
    for (pose, name) in poses.iter().zip(names) {
        let camera = llff_camera(&path, pose)?;
        let id = match cameras.values().find(|c| {
            c.params == camera.params && (c.width, c.height) == (camera.width, camera.height)
        }) {
            Some(existing) => existing.id,
            None => {
                let id = cameras.len() as u32 + 1;
                cameras.insert(id, Camera { id, ..camera });
                id
            }
        };
        images.push(PosedImage {
            image_path: image_dir.join(&name),
            name,
            camera_id: id,
            cam_to_world: pose.cam_to_world,
            near_far: Some(pose.near_far),
        });
    }
    cross_check_colmap_cameras(root, &cameras)?;
    Ok(Posed {
        source: PoseSource::LlffPosesBounds,
        image_dir,
        cameras,
        images,
        points: colmap_points(sparse)?,
    })
}

fn llff_camera(path: &Path, pose: &LlffPose) -> Result<Camera, SceneError> {
    let (w, h) = (pose.width.round(), pose.height.round());
    if w > f64::from(u32::MAX) || h > f64::from(u32::MAX) || w < 1.0 || h < 1.0 {
        return Err(SceneError::invalid(
            path,
            format!("impossible image size {}×{}", pose.width, pose.height),
        ));
    }
    Ok(Camera {
        id: 0,
        model: CameraModel::Pinhole,
        width: w as u32,
        height: h as u32,
        params: vec![pose.focal, pose.focal, pose.width / 2.0, pose.height / 2.0],
    })
}

/// Logs how the COLMAP cameras beside `poses_bounds.npy` differ from the LLFF intrinsics in use.
fn cross_check_colmap_cameras(
    root: &Path,
    llff_cameras: &BTreeMap<u32, Camera>,
) -> Result<(), SceneError> {
    let Some(shipped) = colmap_cameras(root)? else {
        return Ok(());
    };
    let distorted = shipped
        .cameras
        .values()
        .any(|c| c.distortion().iter().any(|&k| k != 0.0));
    if distorted {
        tracing::warn!(
            "{}: {}; poses come from {POSES_BOUNDS_FILE}, so homer uses LLFF's pinhole \
             intrinsics and ignores the distortion",
            shipped.path.display(),
            shipped.describe()
        );
    }
    for llff_camera in llff_cameras.values() {
        let disagreeing = shipped
            .cameras
            .values()
            .map(|c| c.scaled_to(llff_camera.width, llff_camera.height).fx())
            .filter(|f| (f - llff_camera.fx()).abs() > 0.01 * llff_camera.fx())
            .count();
        if disagreeing > 0 {
            tracing::warn!(
                "{}: {disagreeing} of {} cameras differ by more than 1 % from the focal length \
                 {:.2} px that {POSES_BOUNDS_FILE} gives at {}×{}; using {POSES_BOUNDS_FILE}'s",
                shipped.path.display(),
                shipped.cameras.len(),
                llff_camera.fx(),
                llff_camera.width,
                llff_camera.height
            );
        }
    }
    Ok(())
}

fn from_nerfstudio(root: &Path, options: &LoadOptions) -> Result<Posed, SceneError> {
    let path = root.join(TRANSFORMS_FILE);
    let mut frames = nerfstudio::read_transforms(&path)?;
    if frames.is_empty() {
        return Err(SceneError::invalid(&path, "no frames"));
    }
    if let Some(folder) = &options.image_folder {
        let dir = choose_image_dir(root, Some(folder))?;
        for frame in &mut frames {
            frame.image_path = dir.join(&frame.name);
        }
    }
    frames.sort_by(|a, b| a.name.cmp(&b.name));
    if let Some(pair) = frames.windows(2).find(|w| w[0].name == w[1].name) {
        return Err(SceneError::invalid(
            &path,
            format!("two frames share the image name `{}`", pair[0].name),
        ));
    }
    let image_dir = frames[0]
        .image_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| root.to_path_buf());
    let mut cameras: BTreeMap<u32, Camera> = BTreeMap::new();
    let mut images = Vec::with_capacity(frames.len());
    for frame in frames {
        if !frame.image_path.is_file() {
            return Err(SceneError::MissingImage {
                path: path.clone(),
                image: frame.name,
                image_dir: frame
                    .image_path
                    .parent()
                    .map(Path::to_path_buf)
                    .unwrap_or_default(),
            });
        }
        let id = match cameras.values().find(|c| {
            c.model == frame.camera.model
                && c.params == frame.camera.params
                && (c.width, c.height) == (frame.camera.width, frame.camera.height)
        }) {
            Some(existing) => existing.id,
            None => {
                let id = cameras.len() as u32 + 1;
                cameras.insert(
                    id,
                    Camera {
                        id,
                        ..frame.camera.clone()
                    },
                );
                id
            }
        };
        images.push(PosedImage {
            name: frame.name,
            image_path: frame.image_path,
            camera_id: id,
            cam_to_world: frame.cam_to_world,
            near_far: None,
        });
    }
    Ok(Posed {
        source: PoseSource::Nerfstudio,
        image_dir,
        cameras,
        images,
        points: colmap_points(colmap_dir(root).as_deref())?,
    })
}

/// Whether `image` (w, h) is `camera` (w, h) resized: each side predicted from the other's scale
/// factor must land within one pixel (downscaled folders round their sizes).
fn same_aspect(image: (u32, u32), camera: (u32, u32)) -> bool {
    let (iw, ih) = (f64::from(image.0), f64::from(image.1));
    let (cw, ch) = (f64::from(camera.0), f64::from(camera.1));
    (cw * ih / ch - iw).abs() <= 1.0 + 1e-9 && (ch * iw / cw - ih).abs() <= 1.0 + 1e-9
}

fn finish(root: &Path, mut posed: Posed) -> Result<Scene, SceneError> {
    posed.images.sort_by(|a, b| a.name.cmp(&b.name));
    if posed.images.is_empty() {
        return Err(SceneError::invalid(
            &posed.image_dir,
            "the scene has no posed images",
        ));
    }
    let paths: Vec<PathBuf> = posed.images.iter().map(|i| i.image_path.clone()).collect();
    let (size, infos) = common_size(&paths)?;
    let mut notes = LoadNotes::default();
    for (image, info) in posed.images.iter().zip(&infos) {
        if let Some(what) = crate::image::orientation_name(info.orientation) {
            notes.oriented.push((image.name.clone(), what.to_string()));
        }
    }
    if let Some((name, what)) = notes.oriented.first() {
        tracing::info!(
            "{}: {} views are turned upright by their EXIF orientation (e.g. {name}: {what})",
            posed.image_dir.display(),
            notes.oriented.len()
        );
    }
    let mut cameras = BTreeMap::new();
    for (id, camera) in &posed.cameras {
        if !posed.images.iter().any(|i| i.camera_id == *id) {
            continue;
        }
        if !same_aspect(size, (camera.width, camera.height)) {
            let first = posed.images.iter().find(|i| i.camera_id == *id);
            return Err(SceneError::AspectMismatch {
                path: first.map(|i| i.image_path.clone()).unwrap_or_default(),
                image_w: size.0,
                image_h: size.1,
                camera_w: u64::from(camera.width),
                camera_h: u64::from(camera.height),
            });
        }
        cameras.insert(*id, camera.scaled_to(size.0, size.1));
    }
    let names: Vec<String> = posed.images.iter().map(|i| i.name.clone()).collect();
    let (_, splits) = split::assign_splits(root, &posed.image_dir, &names)?;
    let all: Vec<usize> = (0..names.len()).collect();
    let test: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| splits[i] == Split::Test)
        .collect();
    let mask_paths = pair_scene_masks(
        &posed.image_dir,
        (images::MASK_FOLDER, "removal masks"),
        &names,
        &all,
        size,
        &mut notes,
    )?;
    let test_mask_paths = pair_scene_masks(
        &posed.image_dir,
        (images::SPINNERF_TEST_MASK_FOLDER, "test-view masks"),
        &names,
        &test,
        size,
        &mut notes,
    )?;
    let mut views = Vec::with_capacity(posed.images.len());
    for (((image, split), mask_path), test_mask_path) in posed
        .images
        .into_iter()
        .zip(splits)
        .zip(mask_paths)
        .zip(test_mask_paths)
    {
        views.push(View {
            name: image.name,
            image_path: image.image_path,
            camera_id: image.camera_id,
            cam_to_world: image.cam_to_world,
            mask_path,
            test_mask_path,
            split,
            near_far: image.near_far,
        });
    }
    Ok(Scene {
        root: root.to_path_buf(),
        image_dir: posed.image_dir,
        pose_source: posed.source,
        cameras,
        views,
        points: posed.points,
        notes,
    })
}

/// The masks of `image_dir/<folder>`, one entry per view (`None` where a view has none), paired
/// with the views at `indices` (see `image::pairing`); how is noted in `notes` as `role`.
/// `label/` is paired with every view, `test_label/` with the test views in order, as SPIn-NeRF
/// numbers its test masks.
fn pair_scene_masks(
    image_dir: &Path,
    (folder, role): (&str, &str),
    names: &[String],
    indices: &[usize],
    size: (u32, u32),
    notes: &mut LoadNotes,
) -> Result<Vec<Option<PathBuf>>, SceneError> {
    let targets: Vec<MaskTarget<'_>> = indices
        .iter()
        .map(|&i| MaskTarget {
            name: &names[i],
            size,
        })
        .collect();
    let mut per_view = vec![None; names.len()];
    if let Some(pairing) = pair_mask_folder(image_dir, folder, &targets)? {
        notes.masks.push(folder_note(&pairing, role));
        for (&i, mask) in indices.iter().zip(pairing.masks) {
            per_view[i] = mask;
        }
    }
    Ok(per_view)
}

fn folder_note(pairing: &MaskPairing, role: &str) -> MaskFolderNote {
    MaskFolderNote {
        folder: pairing.dir.clone(),
        role: role.to_string(),
        paired_by: pairing.by,
        found: pairing.found(),
        views: pairing.masks.len(),
        resized: pairing.resized,
        unpaired: pairing.unpaired,
        description: pairing.describe(),
    }
}

/// `Split` counts, for summaries.
pub fn split_counts(scene: &Scene) -> (usize, usize) {
    let test = scene
        .views
        .iter()
        .filter(|v| v.split == Split::Test)
        .count();
    (scene.views.len() - test, test)
}

#[cfg(test)]
mod tests;
