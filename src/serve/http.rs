//! The HTTP plumbing the routes share: typed request errors that become a status and a JSON
//! message, replies, the request target (path and query, percent-decoded), JSON bodies, and the
//! one function that maps a client-given relative path into the output
//! folder (the only place a client path touches the filesystem).

use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};

/// A request the server will not or cannot answer; `status` is the HTTP status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{status}: {message}")]
pub struct ApiError {
    pub status: u16,
    pub message: String,
}

impl ApiError {
    pub fn new(status: u16, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(400, message)
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(404, message)
    }
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(500, message)
    }
}

/// An answer: status, content type, body.
pub struct Reply {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn json(value: &impl serde::Serialize) -> Self {
        Self::json_status(200, value)
    }

    pub fn json_status(status: u16, value: &impl serde::Serialize) -> Self {
        Self {
            status,
            content_type: "application/json",
            // Our own serialisable types: cannot fail (no maps with non-string keys).
            body: serde_json::to_vec(value).unwrap_or_else(|_| b"{}".to_vec()),
        }
    }

    pub fn bytes(content_type: &'static str, body: Vec<u8>) -> Self {
        Self {
            status: 200,
            content_type,
            body,
        }
    }

    pub fn error(e: &ApiError) -> Self {
        Self::json_status(e.status, &serde_json::json!({ "error": e.message }))
    }
}

/// A request target split into a decoded path and query parameters.
#[derive(Debug, PartialEq)]
pub struct Target {
    pub path: String,
    pub query: HashMap<String, String>,
}

impl Target {
    pub fn parse(url: &str) -> Result<Self, ApiError> {
        let (path, query) = url.split_once('?').unwrap_or((url, ""));
        let path = percent_decode(path, false)?;
        let mut params = HashMap::new();
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
            params.insert(percent_decode(k, true)?, percent_decode(v, true)?);
        }
        Ok(Self {
            path,
            query: params,
        })
    }

    /// A query parameter that must be there.
    pub fn param(&self, name: &str) -> Result<&str, ApiError> {
        self.query
            .get(name)
            .map(String::as_str)
            .ok_or_else(|| ApiError::bad_request(format!("missing query parameter `{name}`")))
    }
}

/// `%XX` escapes (and `+` as a space in queries) decoded; the result must be UTF-8.
pub fn percent_decode(s: &str, plus_is_space: bool) -> Result<String, ApiError> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'%' => {
                let hex = bytes
                    .get(i + 1..i + 3)
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                    .ok_or_else(|| ApiError::bad_request(format!("bad percent escape in `{s}`")))?;
                out.push(hex);
                i += 3;
            }
            b'+' if plus_is_space => {
                out.push(b' ');
                i += 1;
            }
            b => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).map_err(|_| ApiError::bad_request(format!("`{s}` is not UTF-8")))
}

/// Parses a JSON body into `T`, with serde's message (line, column, field) on failure.
pub fn json_body<T: serde::de::DeserializeOwned>(body: &[u8]) -> Result<T, ApiError> {
    serde_json::from_slice(body).map_err(|e| ApiError::bad_request(format!("malformed JSON: {e}")))
}

/// `root/rel` for a client-given relative path, refusing anything that could leave `root`:
/// `..`, absolute paths, drive or backslash tricks, and (after resolving links) any file whose
/// real location is outside `root`. The file must exist.
pub fn resolve_under(root: &Path, rel: &str) -> Result<PathBuf, ApiError> {
    if rel.is_empty() {
        return Err(ApiError::not_found("no file named"));
    }
    if rel.contains('\\') || rel.contains('\0') {
        return Err(ApiError::bad_request(format!(
            "path `{rel}`: backslashes and NUL are not allowed"
        )));
    }
    let relative = Path::new(rel);
    for c in relative.components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            Component::ParentDir => {
                return Err(ApiError::bad_request(format!(
                    "path `{rel}`: `..` is not allowed"
                )));
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err(ApiError::bad_request(format!(
                    "path `{rel}` must be relative to the output folder"
                )));
            }
        }
    }
    let missing = || ApiError::not_found(format!("no file `{rel}` in the output folder"));
    let root = std::fs::canonicalize(root).map_err(|_| missing())?;
    let full = std::fs::canonicalize(root.join(relative)).map_err(|_| missing())?;
    if !full.starts_with(&root) {
        return Err(ApiError::new(
            403,
            format!("path `{rel}` leads outside the output folder"),
        ));
    }
    if !full.is_file() {
        return Err(missing());
    }
    Ok(full)
}

/// Content type by file extension, for files served from a folder (module scripts need a
/// JavaScript type: the server says `nosniff`).
pub fn content_type(path: &Path) -> &'static str {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => "image/png",
        Some("jpg" | "jpeg") => "image/jpeg",
        Some("json" | "map") => "application/json",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("html") => "text/html; charset=utf-8",
        Some("wasm") => "application/wasm",
        Some("mp4") => "video/mp4",
        Some("txt" | "log") => "text/plain; charset=utf-8",
        Some("ply") => "application/octet-stream",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_decode_paths_and_queries() {
        let t = Target::parse("/api/thumb?view=IMG%200001.png&x=a+b&flag").unwrap();
        assert_eq!(t.path, "/api/thumb");
        assert_eq!(t.param("view").unwrap(), "IMG 0001.png");
        assert_eq!(t.query["x"], "a b");
        assert_eq!(t.query["flag"], "");
        assert_eq!(t.param("nope").unwrap_err().status, 400);
        assert_eq!(Target::parse("/a%zz").unwrap_err().status, 400);
        assert_eq!(Target::parse("/a%ff").unwrap_err().status, 400);
        assert_eq!(Target::parse("/out/%2e%2e/x").unwrap().path, "/out/../x");
    }

    #[test]
    fn paths_stay_inside_the_root() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("out");
        std::fs::create_dir_all(root.join("sub")).unwrap();
        std::fs::write(root.join("sub/a.json"), "{}").unwrap();
        std::fs::write(dir.path().join("secret.txt"), "no").unwrap();
        assert!(
            resolve_under(&root, "sub/a.json")
                .unwrap()
                .ends_with("sub/a.json")
        );
        assert!(resolve_under(&root, "./sub/a.json").is_ok());
        for (bad, status) in [
            ("../secret.txt", 400),
            ("sub/../../secret.txt", 400),
            ("/etc/passwd", 400),
            ("sub\\..\\..\\secret.txt", 400),
            ("missing.png", 404),
            ("sub", 404),
            ("", 404),
        ] {
            assert_eq!(
                resolve_under(&root, bad).unwrap_err().status,
                status,
                "{bad}"
            );
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(dir.path().join("secret.txt"), root.join("link.txt"))
                .unwrap();
            assert_eq!(resolve_under(&root, "link.txt").unwrap_err().status, 403);
        }
    }
}
