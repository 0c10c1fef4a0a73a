//! `homer prompt`'s local web server: a page where a person marks the objects to remove on one
//! view, sees the segmenter's masks as they click, propagates them (HoMM) and runs the removal.
//!
//! Why it is built this way:
//! * Blocking I/O, a thread per connection and `httparse` for the requests (`conn`) instead of an
//!   async stack: one person uses the page, the work behind each request is CPU-bound, and the
//!   build stays light. (`conn` says why not tiny_http's connection handling.)
//! * The server borrows everything it works with ([`Workspace`]: the views and their images;
//!   [`Models`]: segmenter, matcher, config, removal) and runs inside `std::thread::scope`, so the
//!   segmenter's prepared images (the expensive per-view step: SAM's encoder, the graph cut's
//!   edge weights) can be cached per view as plain borrows of those images (`cache`).
//! * Long work (propagation, removal) runs on one job thread, one job at a time (`jobs`); a
//!   second request while one runs is answered 409 "busy", and the page polls `/api/job`.
//! * The page calls the pipeline's own functions (`pipeline`): the source-view segmentation and
//!   propagation are HoMM's, the views are chosen as `homer masks` chooses them, and the removal
//!   is a [`Remover`], by default [`PipelineRemover`] (`homer remove`'s function), so the page
//!   and the commands write the same outputs; tests hand in others to exercise failures.
//! * Every request's failure is a typed `http::ApiError` turned into a 4xx/5xx JSON message;
//!   files are served only from the output folder (by relative path, checked) and views only by
//!   name from the loaded scene, never by a path the client gives.
//! * Load and abuse are bounded (`conn`, `gate`): 64 requests in progress, a whole request
//!   within [`ServeOptions::request_deadline`] (408), bodies up to [`ServeOptions::max_body`]
//!   (413), one overlay segmentation per core with a short queue; beyond that a clear 503
//!   "busy". `scripts/load_prompt_server.sh` measures it.
//!
//! The page (`assets/`) is plain HTML, CSS and JavaScript compiled into the binary.
//!
//! `homer view`'s page (`view`) is served by the same connection code (`conn`).

mod assets;
mod cache;
mod conn;
mod encode;
mod gate;
mod http;
mod jobs;
mod remove;
mod routes;
mod state;
pub mod view;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize};

use crate::homm::HommConfig;
use crate::image::RgbImage;
use crate::models::matcher::Matcher;
use crate::models::segmenter::Segmenter;
use crate::scene::{LoadOptions, Scene};

pub use encode::{rle_decode, rle_encode};
pub use jobs::JobProgress;
pub use remove::PipelineRemover;

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("loading scene {path}: {source}")]
    Scene {
        path: PathBuf,
        source: crate::scene::SceneError,
    },
    #[error("scene {0} has no views")]
    NoViews(PathBuf),
    #[error(
        "output folder {out} would be inside the scene's input folder {input}: choose another --out"
    )]
    OutInsideInput { out: PathBuf, input: PathBuf },
    #[error(transparent)]
    Write(#[from] crate::fsutil::WriteError),
    #[error("cannot listen on {addr}: {message}")]
    Bind { addr: String, message: String },
    #[error("{0}")]
    Prompt(#[from] crate::homm::PromptError),
    #[error("the initial prompt file {path}: view {view} is not one of the scene's views")]
    PromptView { path: PathBuf, view: String },
    #[error("points for the check by the cameras: {0}")]
    CheckPoints(#[from] crate::pipeline::PipelineError),
}

/// Which views the page works on.
#[derive(Clone, Debug, Default)]
pub struct WorkspaceOptions {
    /// Image folder under the scene (e.g. `images_4`); default: the loader's choice.
    pub images: Option<String>,
    /// Include test views too (by default only training views when the scene has a split, as
    /// `homer masks` does: test views are the ones photographed without the objects).
    pub all_views: bool,
    /// A prompt file to start from (else `out/prompts.json` when it exists).
    pub prompts: Option<PathBuf>,
}

/// The scene's views as the server uses them: names and images in scene order, and the folder
/// where the page's outputs go.
pub struct Workspace {
    pub scene_dir: PathBuf,
    pub out_dir: PathBuf,
    pub names: Vec<String>,
    pub images: Vec<RgbImage>,
    /// The prompt file the page starts from, when one was given or is already saved.
    pub initial_prompts: Option<crate::homm::Prompts>,
    /// The views' cameras and the scene's points (or, where it has none, the points
    /// [`Workspace::complete_points_for_the_check`] triangulates), so the page's masks are checked
    /// by the cameras (`homm.posed`) and its fills carried by depth as `homer masks` / `homer
    /// remove` do.
    pub geometry: crate::inpaint::FillGeometry,
    /// Each view's near/far bounds (LLFF), for the check when the scene has no points.
    pub near_far: Vec<Option<(f64, f64)>>,
    /// Where `geometry`'s points came from when [`Workspace::complete_points_for_the_check`]
    /// triangulated them (the scene had none).
    pub check_points: Option<crate::points::PointsOrigin>,
}

/// Where `Save` writes the prompt file (and where a later start picks it up).
pub const PROMPT_FILE: &str = "prompts.json";

impl Workspace {
    /// Loads the scene and the images of the views taking part, and creates `out_dir`.
    pub fn load(
        scene_dir: &Path,
        out_dir: &Path,
        options: &WorkspaceOptions,
    ) -> Result<Self, ServeError> {
        let scene = Scene::load(
            scene_dir,
            &LoadOptions {
                image_folder: options.images.clone(),
            },
        )
        .map_err(|source| ServeError::Scene {
            path: scene_dir.to_path_buf(),
            source,
        })?;
        // The views `homer masks` would propagate over.
        let indices = scene.removal_views(options.all_views, None);
        if indices.is_empty() {
            return Err(ServeError::NoViews(scene_dir.to_path_buf()));
        }
        check_out_dir(out_dir, &scene)?;
        crate::fsutil::ensure_dir(out_dir)?;
        let bar = crate::progress::bar(indices.len() as u64, "load views");
        let mut images = Vec::with_capacity(indices.len());
        for &i in &indices {
            images.push(scene.load_image(i).map_err(|source| ServeError::Scene {
                path: scene.views[i].image_path.clone(),
                source,
            })?);
            bar.inc(1);
        }
        bar.finish_and_clear();
        let names: Vec<String> = indices
            .iter()
            .map(|&i| scene.views[i].name.clone())
            .collect();
        let saved = out_dir.join(PROMPT_FILE);
        let initial = match &options.prompts {
            Some(p) => Some((p.clone(), crate::homm::Prompts::load(p)?)),
            None if saved.is_file() => Some((saved.clone(), crate::homm::Prompts::load(&saved)?)),
            None => None,
        };
        if let Some((path, p)) = &initial
            && !names.contains(&p.view)
        {
            return Err(ServeError::PromptView {
                path: path.clone(),
                view: p.view.clone(),
            });
        }
        let geometry = crate::pipeline::views::scene_geometry(&scene, &indices, &images);
        let near_far = indices.iter().map(|&i| scene.views[i].near_far).collect();
        Ok(Self {
            scene_dir: scene_dir.to_path_buf(),
            out_dir: out_dir.to_path_buf(),
            names,
            images,
            initial_prompts: initial.map(|(_, p)| p),
            geometry,
            near_far,
            check_points: None,
        })
    }

    /// Triangulates points for the check by the cameras when the scene has none, as `homer
    /// masks` and `homer remove` do (`pipeline::points::complete_for_the_check`), so the page's
    /// Propagate and Remove check the masks with the object's relief just as the commands do.
    pub fn complete_points_for_the_check(
        &mut self,
        config: &crate::config::Config,
    ) -> Result<(), ServeError> {
        self.check_points = crate::pipeline::points::complete_for_the_check_unrecorded(
            config,
            &self.images,
            &mut self.geometry,
        )?;
        Ok(())
    }

    /// Index of the view called `name`.
    pub fn view_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

/// Outputs never go into the scene's own folders (the "never overwrite inputs" rule).
fn check_out_dir(out: &Path, scene: &Scene) -> Result<(), ServeError> {
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    // The output folder may not exist yet: compare its nearest existing ancestor.
    let mut probe = out.to_path_buf();
    let mut tail = Vec::new();
    while !probe.exists() {
        match (probe.file_name(), probe.parent()) {
            (Some(name), Some(parent)) => {
                tail.push(name.to_os_string());
                probe = parent.to_path_buf();
            }
            _ => break,
        }
    }
    let mut resolved = canon(if probe.as_os_str().is_empty() {
        Path::new(".")
    } else {
        &probe
    });
    resolved.extend(tail.iter().rev());
    for input in [&scene.root, &scene.image_dir] {
        let input = canon(input);
        if resolved == input || (input != canon(&scene.root) && resolved.starts_with(&input)) {
            return Err(ServeError::OutInsideInput {
                out: out.to_path_buf(),
                input,
            });
        }
    }
    Ok(())
}

/// What a removal produced, for the page: where each view's inpainted image is and the report,
/// as paths relative to the output folder (served under `/out/`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RemoveOutcome {
    /// `(view name, inpainted image path relative to the output folder)`.
    pub inpainted: Vec<(String, PathBuf)>,
    pub report: Option<PathBuf>,
    /// A model trained on the inpainted views, when the removal trained one (relative to the
    /// output folder): the page then shows the `homer view` command for it.
    pub model: Option<PathBuf>,
    /// One line for the page (what the command would have printed).
    pub message: String,
}

/// Runs a removal for the page: the prompted objects out of every view, outputs under `out`.
/// [`PipelineRemover`] is `homer remove`'s own function; tests pass their own.
pub trait Remover: Send + Sync {
    #[allow(clippy::too_many_arguments)]
    fn remove(
        &self,
        images: &[RgbImage],
        names: &[String],
        geometry: Option<&crate::inpaint::FillGeometry>,
        prompts: &crate::homm::Prompts,
        out: &Path,
        progress: &JobProgress,
    ) -> Result<RemoveOutcome, Box<dyn std::error::Error + Send + Sync>>;
}

impl<F> Remover for F
where
    F: Fn(
            &[RgbImage],
            &[String],
            Option<&crate::inpaint::FillGeometry>,
            &crate::homm::Prompts,
            &Path,
            &JobProgress,
        ) -> Result<RemoveOutcome, Box<dyn std::error::Error + Send + Sync>>
        + Send
        + Sync,
{
    fn remove(
        &self,
        images: &[RgbImage],
        names: &[String],
        geometry: Option<&crate::inpaint::FillGeometry>,
        prompts: &crate::homm::Prompts,
        out: &Path,
        progress: &JobProgress,
    ) -> Result<RemoveOutcome, Box<dyn std::error::Error + Send + Sync>> {
        self(images, names, geometry, prompts, out, progress)
    }
}

/// The models the page uses: the configured segmenter and matcher (the page's overlay and
/// propagation use exactly these), HoMM's config, and the removal.
pub struct Models {
    pub segmenter: Box<dyn Segmenter>,
    pub matcher: Box<dyn Matcher>,
    pub homm: HommConfig,
    pub remover: Box<dyn Remover>,
}

impl Models {
    /// What `homer masks` and `homer remove` build for `config` (the pipeline's factories), with
    /// the pipeline's removal, which records `workspace`'s triangulated check points as `homer
    /// remove` records its own.
    pub fn from_config(
        config: &crate::config::Config,
        workspace: &Workspace,
    ) -> Result<Self, crate::pipeline::PipelineError> {
        let session = crate::pipeline::models::session_options(&config.homm);
        Ok(Self {
            matcher: crate::pipeline::models::homm_matcher(&config.homm, &session)?,
            segmenter: crate::pipeline::models::segmenter(&config.homm, &session)?.segmenter,
            homm: config.homm.clone(),
            remover: Box::new(PipelineRemover {
                config: config.clone(),
                check_points: workspace.check_points.clone(),
            }),
        })
    }
}

/// Server knobs (defaults suit one person on a laptop).
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// Views whose prepared image is kept (least recently used dropped first).
    pub cached_views: usize,
    /// Largest request body accepted, bytes; a larger one is answered 413 unread.
    pub max_body: usize,
    /// The longest a client may take to send a whole request (then 408).
    pub request_deadline: std::time::Duration,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            cached_views: 8,
            max_body: 1 << 20,
            request_deadline: conn::REQUEST_DEADLINE,
        }
    }
}

/// A bound listening socket (bind first, so the caller can print the address, port 0 included).
pub struct Listener {
    bound: conn::Bound,
}

impl Listener {
    pub fn bind(host: &str, port: u16) -> Result<Self, ServeError> {
        let addr = if host.contains(':') && !host.starts_with('[') {
            format!("[{host}]:{port}")
        } else {
            format!("{host}:{port}")
        };
        let bound = conn::Bound::bind(&addr).map_err(|e| ServeError::Bind {
            addr: addr.clone(),
            message: e.to_string(),
        })?;
        Ok(Self { bound })
    }

    pub fn local_addr(&self) -> std::net::SocketAddr {
        self.bound.addr
    }

    /// `http://host:port/` as a person would type it.
    pub fn url(&self) -> String {
        format!("http://{}/", self.bound.addr)
    }
}

/// Serves the page until `stop` is set (checked every 10 ms). Blocks; the job thread and every
/// connection end before it returns (a running job is finished first).
pub fn serve(
    listener: &Listener,
    workspace: &Workspace,
    models: &Models,
    options: &ServeOptions,
    stop: &AtomicBool,
) {
    let state = state::State::new(workspace, models, options, listener.bound.addr);
    let (jobs_tx, jobs_rx) = std::sync::mpsc::channel();
    let live = AtomicUsize::new(0);
    let handle = |request: conn::Request| routes::answer(&state, &jobs_tx, request);
    std::thread::scope(|scope| {
        let state = &state;
        scope.spawn(move || state.run_jobs(jobs_rx, stop));
        conn::accept_loop(
            scope,
            &listener.bound,
            options.max_body,
            options.request_deadline,
            stop,
            &live,
            &handle,
        );
    });
}
