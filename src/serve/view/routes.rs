//! The viewer's endpoints (all GET):
//!
//! | path | what |
//! | --- | --- |
//! | `/`, `/view.js`, `/view.css` | the page |
//! | `/api/view` | the model, the scene's poses (three.js matrices), where to start |
//! | `/model.ply`, `/model.spz`, `/model.splat` | the splat file, as it is on disk |
//! | `/photo?view=K` | camera K's photograph (JPEG) |
//! | `/video` | a NeRF model's `renders/path.mp4` |
//! | `/vendor/spark/PATH`, `/vendor/three/PATH` | the fetched renderer's files |
//!
//! Files are served only from the two package folders (by relative path, checked by
//! `resolve_under`) and the model and video named at start, never by a path the client gives.

use super::super::conn::{Hosts, Request};
use super::super::http::{ApiError, Reply, Target, content_type, resolve_under};
use super::{ModelKind, ViewSite, assets};

pub fn route(site: &ViewSite, hosts: &Hosts, request: &Request) -> Result<Reply, ApiError> {
    hosts.check(request)?;
    let target = Target::parse(&request.target)?;
    let path = target.path.as_str();
    if request.method != "GET" {
        return Err(ApiError::new(405, format!("{path} answers GET only")));
    }
    let text = |kind: &'static str, body: &str| Ok(Reply::bytes(kind, body.as_bytes().to_vec()));
    if let Some(rel) = path.strip_prefix("/vendor/spark/") {
        return vendor(&site.assets.spark, rel);
    }
    if let Some(rel) = path.strip_prefix("/vendor/three/") {
        return vendor(&site.assets.three, rel);
    }
    match path {
        "/" | "/index.html" => text("text/html; charset=utf-8", assets::VIEW_HTML),
        "/view.js" => text("text/javascript; charset=utf-8", assets::VIEW_JS),
        "/view.css" => text("text/css; charset=utf-8", assets::VIEW_CSS),
        "/api/view" => Ok(Reply::json(&site.page_json())),
        "/photo" => {
            let k: usize = target
                .param("view")?
                .parse()
                .map_err(|_| ApiError::bad_request("view must be a camera number"))?;
            match site.photo(k) {
                None => Err(ApiError::not_found(format!("no photograph for camera {k}"))),
                Some(Err(e)) => Err(ApiError::internal(format!("camera {k}'s photograph: {e}"))),
                Some(Ok(bytes)) => Ok(Reply::bytes("image/jpeg", bytes.to_vec())),
            }
        }
        "/video" => match &site.kind {
            ModelKind::Nerf { video: Some(p) } => {
                let bytes = std::fs::read(p)
                    .map_err(|e| ApiError::internal(format!("reading {}: {e}", p.display())))?;
                Ok(Reply::bytes("video/mp4", bytes))
            }
            _ => Err(ApiError::not_found("this model has no path video")),
        },
        _ => match (&site.kind, path.strip_prefix("/model.")) {
            (ModelKind::Splats { bytes, ext, .. }, Some(e)) if e == *ext => {
                Ok(Reply::bytes("application/octet-stream", bytes.clone()))
            }
            _ => Err(ApiError::not_found(format!("no such page or file: {path}"))),
        },
    }
}

fn vendor(root: &std::path::Path, rel: &str) -> Result<Reply, ApiError> {
    let path = resolve_under(root, rel)?;
    let bytes = std::fs::read(&path)
        .map_err(|e| ApiError::internal(format!("reading {}: {e}", path.display())))?;
    Ok(Reply::bytes(content_type(&path), bytes))
}
