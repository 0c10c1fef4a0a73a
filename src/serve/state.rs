//! What the server keeps between requests: the workspace and models it borrows, the prepared
//! image cache, the job slot and the last propagation's result; and the work behind the routes
//! that is more than plumbing (segmenting the source view, running jobs).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, OnceLock, RwLock};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::cache::{CachedSegmenter, PreparedCache};
use super::http::ApiError;
use super::jobs::{JobKind, JobProgress, Jobs};
use super::{Models, ServeOptions, Workspace};
use crate::homm::{MaskPropagation, Prompts, SourceMask, segment_source};
use crate::models::segmenter::SegmentError;

/// A job handed to the job thread, with the slot already taken for it.
pub struct JobRequest<'s> {
    pub progress: JobProgress<'s>,
    pub kind: JobKind,
    pub prompts: Prompts,
}

/// The last finished propagation, what `/api/propagation` and `/api/mask` show.
pub struct Propagated {
    pub job: u64,
    pub prompts: Prompts,
    pub result: MaskPropagation,
    pub seconds: f64,
}

/// Timings of one overlay request, milliseconds.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SegmentTiming {
    pub prepare_ms: f64,
    pub segment_ms: f64,
    pub cached: bool,
}

pub struct State<'a> {
    pub ws: &'a Workspace,
    pub models: &'a Models,
    pub cache: PreparedCache<'a>,
    pub jobs: Jobs,
    pub propagated: RwLock<Option<Arc<Propagated>>>,
    thumbs: Vec<OnceLock<Vec<u8>>>,
    /// The prompt file the page starts from: the one loaded at start, then the last saved.
    current: std::sync::Mutex<Option<Prompts>>,
    /// Host names the page may be reached by (DNS-rebinding guard).
    pub hosts: super::conn::Hosts,
    /// Overlay segmentations running at once (one per core) and waiting (four per core).
    segmenting: super::gate::Gate,
}

impl<'a> State<'a> {
    pub fn new(
        ws: &'a Workspace,
        models: &'a Models,
        options: &ServeOptions,
        addr: std::net::SocketAddr,
    ) -> Self {
        let hosts = super::conn::Hosts::for_addr(addr);
        Self {
            ws,
            models,
            cache: PreparedCache::new(models.segmenter.as_ref(), &ws.images, options.cached_views),
            jobs: Jobs::new(),
            propagated: RwLock::new(None),
            thumbs: ws.images.iter().map(|_| OnceLock::new()).collect(),
            current: std::sync::Mutex::new(ws.initial_prompts.clone()),
            hosts,
            segmenting: {
                let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
                super::gate::Gate::new(cores, 4 * cores)
            },
        }
    }

    /// The workspace index of view `name`, or a 404 naming the scene's views.
    pub fn view(&self, name: &str) -> Result<usize, ApiError> {
        self.ws.view_index(name).ok_or_else(|| {
            ApiError::not_found(format!(
                "view `{name}` is not one of the scene's {} views (first: {})",
                self.ws.names.len(),
                self.ws.names[0]
            ))
        })
    }

    /// Checks a prompt set against the scene: its view exists and every coordinate lies in
    /// that view's image. Returns the view's index.
    pub fn check_prompts(&self, prompts: &Prompts) -> Result<usize, ApiError> {
        let v = self.view(&prompts.view)?;
        prompts
            .validate("request", Some(self.ws.images[v].dimensions()))
            .map_err(|e| ApiError::bad_request(e.to_string()))?;
        Ok(v)
    }

    /// The view's JPEG thumbnail (made once).
    pub fn thumbnail(&self, v: usize) -> Result<&[u8], ApiError> {
        if let Some(t) = self.thumbs[v].get() {
            return Ok(t);
        }
        let bytes = super::encode::jpeg(&super::encode::thumbnail(&self.ws.images[v], 200), 85)
            .map_err(|e| ApiError::internal(format!("encoding a thumbnail: {e}")))?;
        Ok(self.thumbs[v].get_or_init(|| bytes))
    }

    /// Segments the prompted objects on the source view with HoMM's own first step
    /// (`homm::segment_source`), on the cached prepared image.
    pub fn segment_source(
        &self,
        v: usize,
        prompts: &Prompts,
    ) -> Result<(Vec<SourceMask>, SegmentTiming), ApiError> {
        let _pass = self
            .segmenting
            .enter(Duration::from_secs(20))
            .ok_or_else(|| {
                ApiError::new(
                    503,
                    format!(
                        "busy: {} overlays are being computed and more wait; try again",
                        self.segmenting.slots()
                    ),
                )
            })?;
        let lookup = self
            .cache
            .get(v)
            .map_err(|e| segment_error(&self.ws.names[v], e))?;
        let start = Instant::now();
        let masks = segment_source(
            lookup.prepared.as_ref(),
            &self.ws.images[v],
            prompts,
            &self.models.homm.shadow,
        )
        .map_err(|e| segment_error(&self.ws.names[v], e))?;
        Ok((
            masks,
            SegmentTiming {
                prepare_ms: lookup.prepare_ms,
                segment_ms: start.elapsed().as_secs_f64() * 1e3,
                cached: lookup.cached,
            },
        ))
    }

    /// The job thread: runs the jobs the routes queue, one after the other, until `stop` is
    /// set and no route can queue more.
    pub fn run_jobs(&self, jobs: Receiver<JobRequest<'_>>, stop: &AtomicBool) {
        loop {
            match jobs.recv_timeout(Duration::from_millis(100)) {
                Ok(job) => self.run_job(job),
                Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Relaxed) => return,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
        }
    }

    fn run_job(&self, job: JobRequest<'_>) {
        let JobRequest {
            progress,
            kind,
            prompts,
        } = job;
        // A panic inside a model must not take the server down: it becomes the job's error.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match kind {
            JobKind::Propagate => self.propagate(&progress, prompts),
            JobKind::Remove => self.remove(&progress, prompts),
        }));
        match outcome {
            Ok(Ok(result)) => progress.succeed(result),
            Ok(Err(message)) => progress.fail(message),
            Err(panic) => {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                progress.fail(format!("internal error: {what}"));
            }
        }
    }

    fn propagate(
        &self,
        progress: &JobProgress<'_>,
        prompts: Prompts,
    ) -> Result<serde_json::Value, String> {
        progress.phase(&format!(
            "propagating over {} views (matching, homographies, anchor circles)",
            self.ws.names.len()
        ));
        let start = Instant::now();
        let segmenter = CachedSegmenter { cache: &self.cache };
        let mut result = crate::homm::propagate_masks(
            &self.ws.images,
            &self.ws.names,
            &prompts,
            self.models.matcher.as_ref(),
            &segmenter,
            &self.models.homm,
        )
        .map_err(|e| e.to_string())?;
        // As `homer masks` does: views that lost the object get it back from its plane (nothing
        // happens with `homm.posed` off).
        let source_bounds = self.ws.near_far.get(result.source_index).copied().flatten();
        result.posed = crate::homm::check_where_posed(
            &self.ws.images,
            &self.ws.geometry.cameras,
            &self.ws.geometry.points,
            source_bounds,
            &mut result,
            &segmenter,
            &self.models.homm,
        )
        .map_err(|e| e.to_string())?;
        let seconds = start.elapsed().as_secs_f64();
        let summary = propagation_summary(progress.id(), &result, seconds);
        let mut slot = self.propagated.write().unwrap_or_else(|p| p.into_inner());
        *slot = Some(Arc::new(Propagated {
            job: progress.id(),
            prompts,
            result,
            seconds,
        }));
        Ok(summary)
    }

    fn remove(
        &self,
        progress: &JobProgress<'_>,
        prompts: Prompts,
    ) -> Result<serde_json::Value, String> {
        progress.phase("removing (masks, then inpainting every view)");
        let outcome = self
            .models
            .remover
            .remove(
                &self.ws.images,
                &self.ws.names,
                Some(&self.ws.geometry),
                &prompts,
                &self.ws.out_dir,
                progress,
            )
            .map_err(|e| error_chain(e.as_ref()))?;
        // What to run next to see the empty scene in 3D: the trained model in `homer view`, or
        // the training that makes one (from the prompt file Save writes).
        let (out, scene) = (&self.ws.out_dir, &self.ws.scene_dir);
        let view_command = outcome
            .model
            .as_ref()
            .map(|m| super::view::view_command(&out.join(m), scene));
        let train_command = outcome.model.is_none().then(|| {
            super::view::train_then_view_commands(scene, &out.join(super::PROMPT_FILE), out)
        });
        Ok(serde_json::json!({
            "inpainted": outcome.inpainted.iter().map(|(v, p)| {
                serde_json::json!({"view": v, "path": p.to_string_lossy()})
            }).collect::<Vec<_>>(),
            "report": outcome.report.map(|p| p.to_string_lossy().into_owned()),
            "message": outcome.message,
            "model": outcome.model.map(|p| p.to_string_lossy().into_owned()),
            "view_command": view_command,
            "train_command": train_command,
        }))
    }

    pub fn current_prompts(&self) -> Option<Prompts> {
        self.current
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    pub fn set_current_prompts(&self, prompts: Prompts) {
        *self.current.lock().unwrap_or_else(|p| p.into_inner()) = Some(prompts);
    }

    pub fn last_propagation(&self) -> Option<Arc<Propagated>> {
        self.propagated
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// Per-view status of a propagation, for the page: flagged views and why.
pub fn propagation_summary(job: u64, r: &MaskPropagation, seconds: f64) -> serde_json::Value {
    let views: Vec<_> = r
        .view_status
        .iter()
        .zip(&r.union_masks)
        .map(|(s, m)| {
            serde_json::json!({
                "view": s.view,
                "flagged": !s.is_ok(),
                "pixels": m.count(),
                "status": s,
            })
        })
        .collect();
    serde_json::json!({
        "job": job,
        "source": r.view_names[r.source_index],
        "seconds": seconds,
        "flagged": r.view_status.iter().filter(|s| !s.is_ok()).count(),
        "views": views,
        // Each object's plane from the check by the cameras, as `homer masks`' summary.json has it.
        "posed": r.posed,
    })
}

fn segment_error(view: &str, e: SegmentError) -> ApiError {
    ApiError::internal(format!("segmenting view {view}: {e}"))
}

/// An error and its causes on one line (`a: b: c`), as the CLI prints them.
fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let part = s.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = s.source();
    }
    text
}
