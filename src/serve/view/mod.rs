//! `homer view`'s page: a trained model in 3D in the browser, served by the same local server as
//! `homer prompt` (`super::conn`: 127.0.0.1 by default, one request per connection, the Host
//! guard, 408/413/503 bounds).
//!
//! Why it is built this way:
//! * The renderer is Spark (`@sparkjsdev/spark`, three.js), fetched from npm by
//!   `scripts/fetch_viewer.sh` into `.cache/viewer/` and served from there under `/vendor/`: it
//!   reads homer's `.ply`, `.spz` and `.splat` as they are, so the server hands the model file over
//!   unchanged, and nothing is loaded from the network. Writing a WebGL splat rasteriser here
//!   would duplicate one that is maintained.
//! * The model is read and checked before the server starts (`field::gs::export::load_model`,
//!   which picks the format by magic, not by name): a truncated or wrong file is refused with its
//!   name instead of reaching the page as a blank canvas.
//! * The camera convention is converted once, here ([`three_camera`]): homer's poses are
//!   camera-to-world in OpenCV axes (x right, y down, looking down +z), three.js cameras look down
//!   −z with y up, so the camera's matrix is the pose with its y and z axes negated. The splat
//!   files keep homer's world frame (`export` writes no conversion and Spark applies none), so
//!   the model needs no transform of its own.
//! * The page gets every training pose and photo URL in one JSON (`/api/view`); the nearest pose
//!   for the before/after toggle is picked on the page, where the camera is.
//! * A NeRF model has no web renderer: the page plays `renders/path.mp4` next to the model when it
//!   is there and otherwise says which command makes it.

mod assets;
mod routes;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use super::{Listener, ServeOptions};
use crate::field::gs::export::{self, ExportError};
use crate::scene::{LoadOptions, Pose, Scene, SceneError};

/// Where `homer train`/`homer render --video` put the camera path's video, next to the model.
pub const PATH_VIDEO: &str = "renders/path.mp4";
/// The environment variable naming the fetched renderer's folder (what `--assets` sets).
pub const ASSETS_ENV: &str = "HOMER_VIEWER_DIR";
/// Spark and three.js inside the fetched folder.
const SPARK_DIR: &str = "node_modules/@sparkjsdev/spark";
const THREE_DIR: &str = "node_modules/three";
const SPARK_ENTRY: &str = "dist/spark.module.min.js";
const THREE_ENTRY: &str = "build/three.module.js";

#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("{path}: no such file")]
    Missing { path: PathBuf },
    #[error(transparent)]
    Model(#[from] ExportError),
    #[error("loading scene {path}: {source}")]
    Scene { path: PathBuf, source: SceneError },
    #[error("scene {0} has no views")]
    NoViews(PathBuf),
    #[error(
        "the viewer's renderer (Spark and three.js from npm) is not set up: looked in {looked}; \
         run scripts/setup.sh (or scripts/fetch_viewer.sh), or name the folder with --assets / {ASSETS_ENV}"
    )]
    Assets { looked: String },
    #[error("view `{0}` is not one of the scene's views")]
    StartView(String),
}

/// What the page shows.
pub enum ModelKind {
    /// A splat file, served as it is; `ext` names its format for the renderer.
    Splats {
        bytes: Vec<u8>,
        ext: &'static str,
        count: usize,
    },
    /// A NeRF model: its path video when there is one.
    Nerf { video: Option<PathBuf> },
}

/// A training pose as the page uses it.
#[derive(Clone, Debug, Serialize)]
pub struct ViewCamera {
    pub name: String,
    /// `train` or `test`.
    pub split: String,
    /// The three.js camera's world matrix, column-major (`Matrix4.fromArray`).
    pub matrix: [f64; 16],
    pub center: [f64; 3],
    /// Unit viewing direction in the world.
    pub forward: [f64; 3],
    /// Vertical field of view, degrees, and width / height.
    pub fov_y_deg: f64,
    pub aspect: f64,
    /// How far ahead the orbit centre sits: the median depth of the splats in front.
    pub focus: f64,
    /// Where the page gets this view's photograph (none without a scene).
    pub photo: Option<String>,
}

/// The scene's views and their photographs (JPEG, encoded on first request).
pub struct SceneViews {
    pub scene: Scene,
    /// One per scene view, in the scene's order.
    pub cameras: Vec<ViewCamera>,
    photos: Vec<OnceLock<Result<Vec<u8>, String>>>,
}

/// The fetched renderer's two package folders.
pub struct ViewerAssets {
    pub spark: PathBuf,
    pub three: PathBuf,
}

impl ViewerAssets {
    /// `explicit` (`--assets`), else `$HOMER_VIEWER_DIR`, else `.cache/viewer` under the working
    /// directory, else under the source checkout the binary was built from.
    pub fn locate(explicit: Option<&Path>) -> Result<Self, ViewError> {
        let mut candidates: Vec<PathBuf> = Vec::new();
        if let Some(p) = explicit {
            candidates.push(p.to_path_buf());
        } else {
            if let Some(p) = std::env::var_os(ASSETS_ENV).filter(|p| !p.is_empty()) {
                candidates.push(p.into());
            }
            candidates.push(PathBuf::from(".cache/viewer"));
            candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(".cache/viewer"));
        }
        for root in &candidates {
            let (spark, three) = (root.join(SPARK_DIR), root.join(THREE_DIR));
            if spark.join(SPARK_ENTRY).is_file() && three.join(THREE_ENTRY).is_file() {
                return Ok(Self { spark, three });
            }
        }
        Err(ViewError::Assets {
            looked: candidates
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
    }
}

/// Everything the page serves, loaded and checked up front.
pub struct ViewSite {
    pub model_path: PathBuf,
    pub kind: ModelKind,
    pub views: Option<SceneViews>,
    pub assets: ViewerAssets,
    /// Index into `views.cameras` of the pose the camera starts at.
    pub start: usize,
    /// A camera for a model opened without a scene (looking at the splats' centre).
    fallback: ViewCamera,
}

/// How [`ViewSite::load`] is asked.
#[derive(Clone, Debug, Default)]
pub struct ViewOptions {
    pub scene: Option<PathBuf>,
    /// Image folder under the scene.
    pub images: Option<String>,
    /// The renderer's folder (`--assets`).
    pub assets: Option<PathBuf>,
    /// The view to start at (default: the first training view).
    pub start: Option<String>,
}

impl ViewSite {
    pub fn load(model: &Path, options: &ViewOptions) -> Result<Self, ViewError> {
        if !model.is_file() {
            return Err(ViewError::Missing {
                path: model.to_path_buf(),
            });
        }
        let (kind, means) = if crate::field::nerf::model::is_nerf_file(model) {
            let video = model
                .parent()
                .map(|d| d.join(PATH_VIDEO))
                .filter(|p| p.is_file());
            (ModelKind::Nerf { video }, Vec::new())
        } else {
            let bytes = std::fs::read(model).map_err(|source| ExportError::Read {
                path: model.to_path_buf(),
                source,
            })?;
            // The bytes checked are the bytes served.
            let (splats, _) = export::parse_model(&bytes, model)?;
            let ext = export::model_format(&bytes, model).unwrap_or("splat");
            let means: Vec<[f32; 3]> = (0..splats.len()).map(|i| splats.mean(i)).collect();
            (
                ModelKind::Splats {
                    bytes,
                    ext,
                    count: splats.len(),
                },
                means,
            )
        };
        // After the model: a bad file is reported as such even where set-up has not run.
        let assets = ViewerAssets::locate(options.assets.as_deref())?;
        let views = match &options.scene {
            Some(dir) => Some(SceneViews::load(dir, options.images.clone(), &means)?),
            None => None,
        };
        let start = match (&views, &options.start) {
            (Some(v), Some(name)) => v
                .cameras
                .iter()
                .position(|c| &c.name == name)
                .ok_or_else(|| ViewError::StartView(name.clone()))?,
            (Some(v), None) => v
                .cameras
                .iter()
                .position(|c| c.split == "train")
                .unwrap_or(0),
            (None, _) => 0,
        };
        Ok(Self {
            model_path: model.to_path_buf(),
            kind,
            views,
            assets,
            start,
            fallback: overview_camera(&means),
        })
    }

    /// The page's JSON: the model, the poses, where to start.
    pub fn page_json(&self) -> serde_json::Value {
        let model = match &self.kind {
            ModelKind::Splats { ext, count, bytes } => serde_json::json!({
                "kind": "splats", "url": format!("/model.{ext}"), "format": ext,
                "splats": count, "bytes": bytes.len(),
            }),
            ModelKind::Nerf { video } => serde_json::json!({
                "kind": "nerf",
                "video": video.as_ref().map(|_| "/video"),
                "hint": format!(
                    "no {PATH_VIDEO} next to {}: make it with `homer render --model {} --scene SCENE --out {} --video` \
                     (or train again: homer train writes it)",
                    self.model_path.display(),
                    self.model_path.display(),
                    self.model_path.parent().unwrap_or(Path::new(".")).join("renders").display()
                ),
            }),
        };
        let (cameras, scene) = match &self.views {
            Some(v) => (
                v.cameras.clone(),
                Some(v.scene.root.to_string_lossy().into_owned()),
            ),
            None => (vec![self.fallback.clone()], None),
        };
        serde_json::json!({
            "model": model,
            "model_path": self.model_path.to_string_lossy(),
            "scene": scene,
            "photos": self.views.is_some(),
            "views": cameras,
            "start": self.start,
        })
    }

    /// The JPEG of camera `k`'s photograph.
    pub fn photo(&self, k: usize) -> Option<Result<&[u8], String>> {
        let v = self.views.as_ref()?;
        let slot = v.photos.get(k)?;
        let bytes = slot.get_or_init(|| {
            let image = v.scene.load_image(k).map_err(|e| e.to_string())?;
            super::encode::jpeg(&crate::image::io::to_rgb8(&image), 92).map_err(|e| e.to_string())
        });
        Some(bytes.as_deref().map_err(Clone::clone))
    }
}

impl SceneViews {
    fn load(dir: &Path, images: Option<String>, means: &[[f32; 3]]) -> Result<Self, ViewError> {
        let scene = Scene::load(
            dir,
            &LoadOptions {
                image_folder: images,
            },
        )
        .map_err(|source| ViewError::Scene {
            path: dir.to_path_buf(),
            source,
        })?;
        if scene.views.is_empty() {
            return Err(ViewError::NoViews(dir.to_path_buf()));
        }
        let cameras: Vec<ViewCamera> = scene
            .views
            .iter()
            .enumerate()
            .map(|(k, view)| {
                let cam = scene.camera(view);
                let mut c = view_camera(&view.cam_to_world, cam.fy(), cam.width, cam.height, means);
                c.name = view.name.clone();
                c.photo = Some(format!("/photo?view={k}"));
                c.split = match view.split {
                    crate::scene::Split::Train => "train",
                    _ => "test",
                }
                .into();
                c
            })
            .collect();
        Ok(Self {
            photos: cameras.iter().map(|_| OnceLock::new()).collect(),
            scene,
            cameras,
        })
    }
}

/// The three.js camera matrix for a homer pose: the camera's y (down) and z (forward) axes
/// negated, so it looks down −z with y up, as three.js cameras do; column-major.
pub fn three_camera(pose: &Pose) -> [f64; 16] {
    let r = &pose.rotation;
    let t = &pose.translation;
    let signs = [1.0, -1.0, -1.0];
    let mut m = [0.0; 16];
    for col in 0..3 {
        for row in 0..3 {
            m[col * 4 + row] = r[(row, col)] * signs[col];
        }
    }
    m[12] = t.x;
    m[13] = t.y;
    m[14] = t.z;
    m[15] = 1.0;
    m
}

/// The page's camera for a pose: matrix, centre, direction, field of view, and the orbit centre's
/// distance (the median depth of the splats ahead; 1 when there are none).
fn view_camera(pose: &Pose, fy: f64, width: u32, height: u32, means: &[[f32; 3]]) -> ViewCamera {
    let forward = pose.rotation.column(2).into_owned();
    let center = pose.center();
    // A sample is plenty for a median and keeps start-up quick on big models.
    let step = (means.len() / 20_000).max(1);
    let mut depths: Vec<f64> = means
        .iter()
        .step_by(step)
        .map(|m| (Point3::new(m[0] as f64, m[1] as f64, m[2] as f64) - center).dot(&forward))
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    depths.sort_by(f64::total_cmp);
    let focus = depths.get(depths.len() / 2).copied().unwrap_or(1.0);
    ViewCamera {
        name: String::new(),
        split: "train".into(),
        matrix: three_camera(pose),
        center: [center.x, center.y, center.z],
        forward: [forward.x, forward.y, forward.z],
        fov_y_deg: (2.0 * (height as f64 / (2.0 * fy)).atan()).to_degrees(),
        aspect: width as f64 / height.max(1) as f64,
        focus,
        photo: None,
    }
}

/// For a model opened without a scene: a 60° camera on the −z side of the splats' centre (homer's
/// camera convention), far enough back to see most of them.
fn overview_camera(means: &[[f32; 3]]) -> ViewCamera {
    let n = means.len().max(1) as f64;
    let c = means.iter().fold(Vector3::zeros(), |acc, m| {
        acc + Vector3::new(m[0] as f64, m[1] as f64, m[2] as f64)
    }) / n;
    let mut r: Vec<f64> = means
        .iter()
        .map(|m| (Vector3::new(m[0] as f64, m[1] as f64, m[2] as f64) - c).norm())
        .filter(|d| d.is_finite())
        .collect();
    r.sort_by(f64::total_cmp);
    let radius = r.get(r.len() * 9 / 10).copied().unwrap_or(1.0).max(1e-3);
    let eye = Point3::from(c - Vector3::new(0.0, 0.0, 2.5 * radius));
    let pose = Pose::look_at(eye, Point3::from(c), Vector3::new(0.0, -1.0, 0.0));
    let mut cam = view_camera(
        &pose,
        480.0 / (2.0 * 30f64.to_radians().tan()),
        640,
        480,
        means,
    );
    cam.name = "overview".into();
    cam
}

/// The `homer view` command for `model` with `scene`'s photographs, as a person would paste it
/// into a shell (what `homer prompt`'s page shows after a removal that trained a model).
pub fn view_command(model: &Path, scene: &Path) -> String {
    format!(
        "homer view {} --scene {}",
        shell_word(model),
        shell_word(scene)
    )
}

/// The commands that train on a removal made from `prompts` and then view it: what the prompt
/// page suggests after a removal without training.
pub fn train_then_view_commands(scene: &Path, prompts: &Path, out: &Path) -> String {
    let train = out.join("train");
    format!(
        "homer train --scene {} --prompts {} --out {} && {}",
        shell_word(scene),
        shell_word(prompts),
        shell_word(&train),
        view_command(&train.join("model.spz"), scene)
    )
}

/// A path as one POSIX shell word: as it is when it is plain, else in single quotes.
fn shell_word(path: &Path) -> String {
    let s = path.to_string_lossy();
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./+:@%=,".contains(c));
    if plain {
        s.into_owned()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Serves the page until `stop` is set (blocks).
pub fn serve(listener: &Listener, site: &ViewSite, options: &ServeOptions, stop: &AtomicBool) {
    let hosts = super::conn::Hosts::for_addr(listener.local_addr());
    let handle = |request: super::conn::Request| {
        super::conn::answer(&request, |r| routes::route(site, &hosts, r))
    };
    super::conn::serve(
        &listener.bound,
        options.max_body,
        options.request_deadline,
        stop,
        &handle,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(m: &[f64; 16], p: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|r| m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r])
    }

    #[test]
    fn three_cameras_look_down_minus_z_with_image_up_as_y() {
        // A homer camera at (1, 2, 3) looking at the origin, image up along world +z.
        let eye = Point3::new(1.0, 2.0, 3.0);
        let pose = Pose::look_at(eye, Point3::origin(), Vector3::new(0.0, 0.0, 1.0));
        let m = three_camera(&pose);
        // three.js: the camera's local −z is where it looks, local +y is the image's up.
        let ahead = apply(&m, [0.0, 0.0, -1.0]);
        let dir = Vector3::from(ahead) - eye.coords;
        assert!(
            (dir.normalize() - (-eye.coords).normalize()).norm() < 1e-9,
            "{dir:?}"
        );
        let up = Vector3::from(apply(&m, [0.0, 1.0, 0.0])) - eye.coords;
        // Image up of the homer camera is its −y axis.
        let homer_up = -pose.rotation.column(1).into_owned();
        assert!((up - homer_up).norm() < 1e-9);
        assert!(up.z > 0.5, "image up follows world +z: {up:?}");
        // The matrix is a rotation (orthonormal columns) with the translation last.
        for c in 0..3 {
            let col = Vector3::new(m[c * 4], m[c * 4 + 1], m[c * 4 + 2]);
            assert!((col.norm() - 1.0).abs() < 1e-12);
        }
        assert_eq!([m[12], m[13], m[14], m[15]], [1.0, 2.0, 3.0, 1.0]);
    }

    #[test]
    fn cameras_get_fov_and_focus() {
        let pose = Pose::look_at(
            Point3::new(0.0, 0.0, -4.0),
            Point3::origin(),
            Vector3::new(0.0, -1.0, 0.0),
        );
        // Splats at depths 3, 4 and 5 ahead, one behind.
        let means = [
            [0.0, 0.0, -1.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -9.0],
        ];
        let c = view_camera(&pose, 50.0, 100, 50, &means);
        assert!((c.focus - 4.0).abs() < 1e-9, "{}", c.focus);
        assert!((c.fov_y_deg - 2.0 * (0.5f64).atan().to_degrees()).abs() < 1e-9);
        assert!((c.aspect - 2.0).abs() < 1e-12);
        assert_eq!(c.forward, [0.0, 0.0, 1.0]);
        // Image up (the matrix's y column) is world −y for this camera.
        assert_eq!([c.matrix[4], c.matrix[5], c.matrix[6]], [0.0, -1.0, 0.0]);
        let over = overview_camera(&means[..3]);
        assert!(over.center[2] < -1.0 && over.forward[2] > 0.99);
    }

    #[test]
    fn commands_quote_what_a_shell_would_split() {
        assert_eq!(
            view_command(Path::new("out/train/model.spz"), Path::new("data/my scene")),
            "homer view out/train/model.spz --scene 'data/my scene'"
        );
        assert_eq!(shell_word(Path::new("it's")), "'it'\\''s'");
        let both =
            train_then_view_commands(Path::new("s"), Path::new("o/prompts.json"), Path::new("o"));
        assert_eq!(
            both,
            "homer train --scene s --prompts o/prompts.json --out o/train && \
             homer view o/train/model.spz --scene s"
        );
    }

    #[test]
    fn missing_assets_say_how_to_fetch_them() {
        let dir = tempfile::tempdir().unwrap();
        let e = ViewerAssets::locate(Some(dir.path()))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("scripts/setup.sh") && e.contains(&dir.path().display().to_string()),
            "{e}"
        );
    }
}
