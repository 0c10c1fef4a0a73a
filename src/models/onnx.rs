//! ONNX Runtime plumbing shared by every ONNX-backed model (SAM2, LoFTR, LaMa).
//!
//! `ort` is built with `load-dynamic`: the runtime library is opened at run time, so the build
//! needs no download and a user without ONNX models never needs the library at all. The library
//! is found, in order, at the path given in the config, `ORT_DYLIB_PATH`, or
//! `<crate>/.cache/onnxruntime/libonnxruntime.so*` (what `scripts/fetch_onnxruntime.sh` writes).
//! The file is checked before `ort` sees it, because a missing library otherwise panics inside
//! dlopen instead of returning an error. ONNX Runtime allows one environment per process, so it
//! is created once and shared.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::session::Session;

#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(
        "ONNX Runtime library not found (looked at: {looked}); run scripts/fetch_onnxruntime.sh or set ORT_DYLIB_PATH"
    )]
    LibraryMissing { looked: String },
    #[error("cannot load ONNX Runtime from {path}: {message}")]
    LibraryLoad { path: PathBuf, message: String },
    #[error("ONNX model {path} not found")]
    ModelMissing { path: PathBuf },
    #[error("ONNX model {path}: {message}")]
    Session { path: PathBuf, message: String },
    #[error("ONNX model {model}: expected input `{name}`, the model has {found:?}")]
    MissingInput {
        model: String,
        name: String,
        found: Vec<String>,
    },
    #[error("ONNX model {model}: expected output `{name}`, the model has {found:?}")]
    MissingOutput {
        model: String,
        name: String,
        found: Vec<String>,
    },
    #[error("ONNX model {model}: running failed: {message}")]
    Run { model: String, message: String },
    #[error("ONNX model {model}: output `{name}` {problem}")]
    BadOutput {
        model: String,
        name: String,
        problem: String,
    },
}

static ENVIRONMENT: OnceLock<Result<(PathBuf, ort::environment::Environment), String>> =
    OnceLock::new();
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Where the runtime library would be looked for, in order, with `configured` first.
pub fn library_candidates(configured: Option<&Path>) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Some(p) = configured {
        out.push(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        out.push(PathBuf::from(p));
    }
    let cache = Path::new(env!("CARGO_MANIFEST_DIR")).join(".cache/onnxruntime");
    let mut cached: Vec<PathBuf> = std::fs::read_dir(&cache)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so"))
        })
        .collect();
    cached.sort();
    if cached.is_empty() {
        cached.push(cache.join("libonnxruntime.so"));
    }
    out.extend(cached);
    out
}

/// The process-wide ONNX Runtime environment, created on first use from the first existing
/// candidate library. Later calls return the same environment whatever `configured` says.
pub fn environment(configured: Option<&Path>) -> Result<ort::environment::Environment, OnnxError> {
    let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    if ENVIRONMENT.get().is_none() {
        let candidates = library_candidates(configured);
        let Some(path) = candidates.iter().find(|p| p.is_file()).cloned() else {
            // Not cached: a library installed later in the same process can still be found.
            return Err(OnnxError::LibraryMissing {
                looked: candidates
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        let made = ort::init_from(&path)
            .map_err(|e| e.to_string())
            .and_then(|b| b.with_name("homer").build().map_err(|e| e.to_string()));
        let _ = ENVIRONMENT.set(made.map(|env| (path, env)));
    }
    match ENVIRONMENT.get() {
        Some(Ok((_, env))) => Ok(env.clone()),
        Some(Err(message)) => Err(OnnxError::LibraryLoad {
            path: library_candidates(configured)
                .into_iter()
                .find(|p| p.is_file())
                .unwrap_or_default(),
            message: message.clone(),
        }),
        None => unreachable!("set above"),
    }
}

/// Options for opening a model.
#[derive(Clone, Debug, Default)]
pub struct SessionOptions {
    /// Runtime library to use (else `ORT_DYLIB_PATH`, else the cache).
    pub library: Option<PathBuf>,
    /// Intra-op threads; 0 = ONNX Runtime's default.
    pub threads: usize,
}

/// An open model with its path, for error messages, and the checks every model wrapper needs.
pub struct OnnxModel {
    pub path: PathBuf,
    /// `Session::run` needs `&mut`; models are shared across threads behind `&self`.
    pub session: Mutex<Session>,
}

impl OnnxModel {
    pub fn open(path: &Path, options: &SessionOptions) -> Result<Self, OnnxError> {
        if !path.is_file() {
            return Err(OnnxError::ModelMissing {
                path: path.to_path_buf(),
            });
        }
        let env = environment(options.library.as_deref())?;
        let session_err = |e: ort::Error| OnnxError::Session {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut builder = Session::builder(&env).map_err(session_err)?;
        if options.threads > 0 {
            builder = builder
                .with_intra_threads(options.threads)
                .map_err(|e| session_err(e.into()))?;
        }
        let session = builder.commit_from_file(path).map_err(session_err)?;
        Ok(Self {
            path: path.to_path_buf(),
            session: Mutex::new(session),
        })
    }

    /// Fails with the names the model does have unless every one of `inputs` and `outputs` exists,
    /// so a wrong export is reported when it is opened, not as a failed run later.
    pub fn expect_signature(&self, inputs: &[&str], outputs: &[&str]) -> Result<(), OnnxError> {
        let session = self.session.lock().unwrap_or_else(|e| e.into_inner());
        let have_in: Vec<String> = session
            .inputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect();
        let have_out: Vec<String> = session
            .outputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect();
        for name in inputs {
            if !have_in.iter().any(|h| h == name) {
                return Err(OnnxError::MissingInput {
                    model: self.path.display().to_string(),
                    name: name.to_string(),
                    found: have_in,
                });
            }
        }
        for name in outputs {
            if !have_out.iter().any(|h| h == name) {
                return Err(OnnxError::MissingOutput {
                    model: self.path.display().to_string(),
                    name: name.to_string(),
                    found: have_out,
                });
            }
        }
        Ok(())
    }

    pub fn run_error(&self, e: impl std::fmt::Display) -> OnnxError {
        OnnxError::Run {
            model: self.path.display().to_string(),
            message: e.to_string(),
        }
    }

    pub fn bad_output(&self, name: &str, problem: impl Into<String>) -> OnnxError {
        OnnxError::BadOutput {
            model: self.path.display().to_string(),
            name: name.to_string(),
            problem: problem.into(),
        }
    }
}

/// Whether a runtime library can be found at all: tests that need one skip (with a message)
/// when it cannot, so a machine without `scripts/fetch_onnxruntime.sh` still runs the rest.
/// With `HOMER_REQUIRE_ORT` set (scripts/test.sh, hence CI) a missing library is a test failure
/// instead, so the ONNX tests can never be skipped silently where they are meant to run.
pub fn runtime_available() -> bool {
    match environment(None) {
        Ok(_) => true,
        Err(err) => {
            assert!(
                std::env::var_os("HOMER_REQUIRE_ORT").is_none(),
                "HOMER_REQUIRE_ORT is set but ONNX Runtime is unavailable: {err}"
            );
            false
        }
    }
}

/// A model file as configured, looked up relative to the working directory first and then to
/// the project root (where `scripts/fetch_models.sh` writes), so the defaults work from anywhere
/// inside a checkout. `None` when neither exists.
pub fn locate(path: &Path) -> Option<PathBuf> {
    if path.as_os_str().is_empty() {
        return None;
    }
    if path.is_file() {
        return Some(path.to_path_buf());
    }
    let rooted = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    (path.is_relative() && rooted.is_file()).then_some(rooted)
}

/// Whether ONNX Runtime can be loaded with these options (the reason when not).
pub fn runtime_status(session: &SessionOptions) -> Result<(), String> {
    environment(session.library.as_deref())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// For tests: the fetched model files at `paths`, or `None` (with a message) when they or the
/// runtime are missing. With `HOMER_REQUIRE_ORT` set (scripts/test.sh, hence CI, which runs
/// scripts/setup.sh first) a missing file is a failure, so these tests never skip silently.
#[cfg(test)]
pub(crate) fn fetched_models_for_test(paths: &[&str]) -> Option<Vec<std::path::PathBuf>> {
    let found: Vec<Option<std::path::PathBuf>> =
        paths.iter().map(|p| locate(Path::new(p))).collect();
    if let Some(i) = found.iter().position(Option::is_none) {
        assert!(
            std::env::var_os("HOMER_REQUIRE_ORT").is_none(),
            "HOMER_REQUIRE_ORT is set but model {} is missing (scripts/setup.sh fetches it)",
            paths[i]
        );
        eprintln!(
            "skipped: model {} missing (scripts/fetch_models.sh)",
            paths[i]
        );
        return None;
    }
    if !runtime_available() {
        eprintln!("skipped: no ONNX Runtime library (scripts/fetch_onnxruntime.sh)");
        return None;
    }
    Some(found.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_library_is_a_clear_error_not_a_panic() {
        let bogus = Path::new("/nonexistent/libonnxruntime.so");
        let c = library_candidates(Some(bogus));
        assert_eq!(c[0], bogus);
        // Only meaningful when nothing else can be found; otherwise the environment may already
        // exist from another candidate.
        if !c.iter().any(|p| p.is_file()) {
            let err = environment(Some(bogus)).unwrap_err().to_string();
            assert!(
                err.contains("/nonexistent/libonnxruntime.so") && err.contains("fetch_onnxruntime"),
                "{err}"
            );
        }
    }

    #[test]
    fn missing_model_names_the_file() {
        let err = OnnxModel::open(
            Path::new("/nonexistent/model.onnx"),
            &SessionOptions::default(),
        )
        .err()
        .unwrap()
        .to_string();
        assert!(err.contains("/nonexistent/model.onnx"), "{err}");
    }
}
