//! The endpoints: one function maps (method, path) to a handler; every handler returns a
//! [`Reply`] or an [`ApiError`], which becomes a status and `{"error": message}`. A handler that
//! panics is answered 500 and the server goes on.
//!
//! | method | path | what |
//! | --- | --- | --- |
//! | GET | `/`, `/app.js`, `/app.css` | the page |
//! | GET | `/api/scene` | views (names, sizes), models, job and propagation state |
//! | GET | `/api/thumb?view=V`, `/api/image?view=V` | a view as a JPEG thumbnail / full size |
//! | POST | `/api/prepare` `{"view": V}` | prepare (and cache) a view for the segmenter |
//! | POST | `/api/segment` prompt file JSON | the source view's object masks, run-length coded |
//! | POST | `/api/propagate`, `/api/remove` prompt file JSON | start the job (202), or 409 busy |
//! | GET | `/api/job` | the job slot: state, phase, steps, result or error |
//! | GET | `/api/propagation` | the last propagation: per-view pixels and flags |
//! | GET | `/api/mask?view=V[&kind=thumb\|png][&object=K]` | a propagated mask |
//! | GET/POST | `/api/prompts` | the current prompt file / save it to `OUT/prompts.json` |
//! | POST | `/api/prompts/check` prompt file text | validate a file the page loaded |
//! | GET | `/out/PATH` | a file under the output folder (report, inpainted views) |
//!
//! POSTs must say `Content-Type: application/json` (a page on another site cannot send that
//! without a CORS preflight, which this server never grants), and the `Host` header must name
//! the address the server is bound to (a DNS-rebinding guard) unless it listens on all
//! interfaces.

use std::sync::mpsc::Sender;

use super::conn::Request;
use super::http::{ApiError, Reply, Target, json_body, resolve_under};
use super::jobs::JobKind;
use super::state::{JobRequest, State};
use super::{PROMPT_FILE, assets, encode};
use crate::homm::Prompts;

/// Answers one request; never panics (a handler's panic becomes a 500).
pub fn answer<'s>(state: &'s State<'_>, jobs: &Sender<JobRequest<'s>>, request: Request) -> Reply {
    super::conn::answer(&request, |r| route(state, jobs, r))
}

fn route<'s>(
    state: &'s State<'_>,
    jobs: &Sender<JobRequest<'s>>,
    request: &Request,
) -> Result<Reply, ApiError> {
    state.hosts.check(request)?;
    let target = Target::parse(&request.target)?;
    let get = request.method == "GET";
    let post = request.method == "POST";
    let path = target.path.as_str();
    if let Some(rel) = path.strip_prefix("/out/") {
        return if get {
            serve_out(state, rel)
        } else {
            Err(method_not_allowed(path, "GET"))
        };
    }
    let allowed = match path {
        "/" | "/index.html" | "/app.js" | "/app.css" | "/api/scene" | "/api/thumb"
        | "/api/image" | "/api/job" | "/api/propagation" | "/api/mask" => "GET",
        "/api/prepare" | "/api/segment" | "/api/propagate" | "/api/remove"
        | "/api/prompts/check" => "POST",
        "/api/prompts" => "GET, POST",
        _ => {
            return Err(ApiError::not_found(format!(
                "no such page or endpoint: {path}"
            )));
        }
    };
    let ok = (get && allowed.contains("GET")) || (post && allowed.contains("POST"));
    if !ok {
        return Err(method_not_allowed(path, allowed));
    }
    if get {
        return match path {
            "/" | "/index.html" => Ok(Reply::bytes(
                "text/html; charset=utf-8",
                assets::INDEX_HTML.as_bytes().to_vec(),
            )),
            "/app.js" => Ok(Reply::bytes(
                "text/javascript; charset=utf-8",
                assets::APP_JS.as_bytes().to_vec(),
            )),
            "/app.css" => Ok(Reply::bytes(
                "text/css; charset=utf-8",
                assets::APP_CSS.as_bytes().to_vec(),
            )),
            "/api/scene" => Ok(scene(state)),
            "/api/thumb" => {
                let v = state.view(target.param("view")?)?;
                Ok(Reply::bytes("image/jpeg", state.thumbnail(v)?.to_vec()))
            }
            "/api/image" => image(state, &target),
            "/api/job" => Ok(Reply::json(&state.jobs.status())),
            "/api/propagation" => {
                let p = state.last_propagation().ok_or_else(|| {
                    ApiError::not_found("nothing propagated yet: press Propagate")
                })?;
                let mut summary = super::state::propagation_summary(p.job, &p.result, p.seconds);
                summary["prompts"] = serde_json::to_value(&p.prompts).unwrap_or_default();
                Ok(Reply::json(&summary))
            }
            "/api/mask" => mask(state, &target),
            "/api/prompts" => {
                let current = state.current_prompts();
                let p = current.ok_or_else(|| {
                    ApiError::not_found(format!(
                        "no prompt file yet ({} in the output folder is written by Save)",
                        PROMPT_FILE
                    ))
                })?;
                Ok(Reply::json(&p))
            }
            _ => Err(ApiError::not_found(path.to_string())),
        };
    }
    // POST: JSON bodies only.
    let json = request
        .header("Content-Type")
        .is_some_and(|v| v.trim_start().starts_with("application/json"));
    if !json {
        return Err(ApiError::new(
            415,
            "POST bodies must be JSON with Content-Type: application/json",
        ));
    }
    let body = &request.body;
    match path {
        "/api/prepare" => {
            #[derive(serde::Deserialize)]
            #[serde(deny_unknown_fields)]
            struct Prepare {
                view: String,
            }
            let req: Prepare = json_body(body)?;
            let v = state.view(&req.view)?;
            let lookup = state
                .cache
                .get(v)
                .map_err(|e| ApiError::internal(format!("preparing view {}: {e}", req.view)))?;
            Ok(Reply::json(&serde_json::json!({
                "view": req.view,
                "cached": lookup.cached,
                "prepare_ms": lookup.prepare_ms,
            })))
        }
        "/api/segment" => {
            let prompts: Prompts = json_body(body)?;
            let v = state.check_prompts(&prompts)?;
            let (masks, timing) = state.segment_source(v, &prompts)?;
            let (w, h) = state.ws.images[v].dimensions();
            Ok(Reply::json(&serde_json::json!({
                "view": prompts.view,
                "width": w,
                "height": h,
                "timing": timing,
                "objects": masks.iter().map(|m| serde_json::json!({
                    "pixels": m.mask.count(),
                    "fallback": m.fallback,
                    "rle": encode::rle_encode(&m.mask),
                })).collect::<Vec<_>>(),
            })))
        }
        "/api/propagate" | "/api/remove" => {
            let prompts: Prompts = json_body(body)?;
            state.check_prompts(&prompts)?;
            let kind = if path == "/api/remove" {
                JobKind::Remove
            } else {
                JobKind::Propagate
            };
            let progress = state.jobs.try_start(kind).map_err(|busy| {
                ApiError::new(
                    409,
                    format!(
                        "busy: a {} job has been running for {:.0} s; one job at a time, try again when it ends",
                        serde_json::to_value(busy.kind)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_default(),
                        busy.elapsed_s
                    ),
                )
            })?;
            let id = progress.id();
            jobs.send(JobRequest {
                progress,
                kind,
                prompts,
            })
            .map_err(|_| ApiError::new(503, "the server is shutting down"))?;
            Ok(Reply::json_status(
                202,
                &serde_json::json!({ "job": id, "kind": kind }),
            ))
        }
        "/api/prompts" => {
            let prompts: Prompts = json_body(body)?;
            state.check_prompts(&prompts)?;
            let path = state.ws.out_dir.join(PROMPT_FILE);
            prompts
                .save(&path)
                .map_err(|e| ApiError::internal(e.to_string()))?;
            tracing::info!("saved {}", path.display());
            state.set_current_prompts(prompts);
            Ok(Reply::json(&serde_json::json!({
                "saved": PROMPT_FILE,
                "path": path.to_string_lossy(),
            })))
        }
        "/api/prompts/check" => {
            let text = std::str::from_utf8(body)
                .map_err(|_| ApiError::bad_request("the prompt file is not UTF-8"))?;
            let prompts = Prompts::from_json(text, "loaded file")
                .map_err(|e| ApiError::bad_request(e.to_string()))?;
            state.check_prompts(&prompts)?;
            Ok(Reply::json(&prompts))
        }
        _ => Err(ApiError::not_found(path.to_string())),
    }
}

fn method_not_allowed(path: &str, allowed: &str) -> ApiError {
    ApiError::new(405, format!("{path} answers {allowed} only"))
}

fn scene(state: &State<'_>) -> Reply {
    let views: Vec<_> = state
        .ws
        .names
        .iter()
        .zip(&state.ws.images)
        .map(|(n, i)| serde_json::json!({"name": n, "width": i.width(), "height": i.height()}))
        .collect();
    Reply::json(&serde_json::json!({
        "scene": state.ws.scene_dir.to_string_lossy(),
        "out": state.ws.out_dir.to_string_lossy(),
        "segmenter": state.models.segmenter.name(),
        "matcher": state.models.matcher.name(),
        "views": views,
        "prompts": state.current_prompts(),
        "job": state.jobs.status(),
        "propagation": state.last_propagation().map(|p| p.job),
        "cached_views": state.cache.len(),
    }))
}

fn image(state: &State<'_>, target: &Target) -> Result<Reply, ApiError> {
    let v = state.view(target.param("view")?)?;
    let rgb8 = crate::image::io::to_rgb8(&state.ws.images[v]);
    let bytes = encode::jpeg(&rgb8, 92)
        .map_err(|e| ApiError::internal(format!("encoding view {}: {e}", state.ws.names[v])))?;
    Ok(Reply::bytes("image/jpeg", bytes))
}

fn mask(state: &State<'_>, target: &Target) -> Result<Reply, ApiError> {
    let v = state.view(target.param("view")?)?;
    let p = state
        .last_propagation()
        .ok_or_else(|| ApiError::not_found("nothing propagated yet: press Propagate"))?;
    let mask = match target.query.get("object") {
        None => &p.result.union_masks[v],
        Some(k) => {
            let k: usize = k
                .parse()
                .map_err(|_| ApiError::bad_request(format!("object `{k}` is not a number")))?;
            p.result.object_masks[v].get(k).ok_or_else(|| {
                ApiError::not_found(format!(
                    "object {k}: the propagation has {} objects",
                    p.result.object_masks[v].len()
                ))
            })?
        }
    };
    let failed = |e: ::image::ImageError| ApiError::internal(format!("encoding a mask: {e}"));
    match target
        .query
        .get("kind")
        .map(String::as_str)
        .unwrap_or("thumb")
    {
        "thumb" => Ok(Reply::bytes(
            "image/jpeg",
            encode::jpeg(&encode::mask_thumbnail(&state.ws.images[v], mask, 200), 85)
                .map_err(failed)?,
        )),
        "png" => Ok(Reply::bytes(
            "image/png",
            encode::mask_png(mask).map_err(failed)?,
        )),
        other => Err(ApiError::bad_request(format!(
            "kind `{other}`: use thumb or png"
        ))),
    }
}

fn serve_out(state: &State<'_>, rel: &str) -> Result<Reply, ApiError> {
    let path = resolve_under(&state.ws.out_dir, rel)?;
    let bytes = std::fs::read(&path)
        .map_err(|e| ApiError::internal(format!("reading {}: {e}", path.display())))?;
    Ok(Reply::bytes(super::http::content_type(&path), bytes))
}
