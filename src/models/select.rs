//! Choosing the segmenter a configuration asks for, in the library so every front end (the CLI,
//! a prompt page) builds the same one and reports the same choice.
//!
//! `homm.segmenter = "auto"` (the default) takes the learned SAM model when its files are where
//! `scripts/fetch_models.sh` puts them and ONNX Runtime can be loaded, and the built-in graph
//! cut otherwise; [`ModelChoice`] says which ran and why, for the console and the run record.
//! Naming a model explicitly (`"sam"`, `"sam2"`) whose files are missing is an error naming the
//! file and the set-up step, never a silent fall-back.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::homm::{HommConfig, SegmenterKind};
use crate::models::onnx::{OnnxError, SessionOptions};
use crate::models::sam::{SamSegmenter, locate};
use crate::models::segmenter::Segmenter;

/// Which implementation of a part ran, as recorded in run.json / report.json.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ModelChoice {
    /// "segmenter" or "inpainter".
    pub part: String,
    /// What the configuration asked for ("auto", "sam", ...).
    pub requested: String,
    /// What runs ("sam", "builtin", "migan", "patchmatch", ...).
    pub used: String,
    /// Model files used, if any.
    pub files: Vec<PathBuf>,
    /// Why `auto` chose what it chose.
    pub reason: String,
}

impl ModelChoice {
    /// Logs the choice at info level (what the console shows).
    pub fn log(&self) {
        tracing::info!(
            "{}: {} (requested {}; {})",
            self.part,
            self.used,
            self.requested,
            self.reason
        );
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(
        "{setting} = \"{kind}\" needs {} but it is not there; run scripts/setup.sh (scripts/fetch_models.sh fetches it)",
        path.display()
    )]
    FileMissing {
        setting: String,
        kind: String,
        path: PathBuf,
    },
    #[error("{setting} = \"{kind}\" needs {what}; set it in the configuration")]
    NotConfigured {
        setting: String,
        kind: String,
        what: String,
    },
    #[error("opening {kind}: {source}")]
    Open {
        kind: String,
        #[source]
        source: OnnxError,
    },
    #[error("{0}")]
    Other(String),
}

/// The files of a learned model that are missing (after [`locate`]).
pub fn missing_files(paths: &[&Path]) -> Vec<PathBuf> {
    paths
        .iter()
        .filter(|p| locate(p).is_none())
        .map(|p| p.to_path_buf())
        .collect()
}

/// Whether ONNX Runtime can be loaded with these options (the reason when not).
pub fn runtime_status(session: &SessionOptions) -> Result<(), String> {
    crate::models::onnx::environment(session.library.as_deref())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// A segmenter with the record of why it was chosen.
pub struct BuiltSegmenter {
    pub segmenter: Box<dyn Segmenter>,
    pub choice: ModelChoice,
}

fn kind_name(kind: SegmenterKind) -> &'static str {
    match kind {
        SegmenterKind::Auto => "auto",
        SegmenterKind::Builtin => "builtin",
        SegmenterKind::Sam => "sam",
        SegmenterKind::Sam2 => "sam2",
    }
}

/// Builds the segmenter `cfg.segmenter` names; see the module header for `auto`.
pub fn build_segmenter(
    cfg: &HommConfig,
    session: &SessionOptions,
) -> Result<BuiltSegmenter, ModelError> {
    let requested = kind_name(cfg.segmenter).to_string();
    let builtin = |reason: String| BuiltSegmenter {
        segmenter: Box::new(crate::models::segment_builtin::BuiltinSegmenter::new(
            cfg.builtin.clone(),
        )),
        choice: ModelChoice {
            part: "segmenter".into(),
            requested: requested.clone(),
            used: "builtin".into(),
            files: Vec::new(),
            reason,
        },
    };
    let sam_files = [cfg.sam.encoder.as_path(), cfg.sam.decoder.as_path()];
    let open_sam = |reason: String| -> Result<BuiltSegmenter, ModelError> {
        let segmenter =
            SamSegmenter::open(&cfg.sam, session).map_err(|source| ModelError::Open {
                kind: "the SAM segmenter (homm.sam.encoder / homm.sam.decoder)".into(),
                source,
            })?;
        Ok(BuiltSegmenter {
            segmenter: Box::new(segmenter),
            choice: ModelChoice {
                part: "segmenter".into(),
                requested: requested.clone(),
                used: "sam".into(),
                files: sam_files.iter().filter_map(|p| locate(p)).collect(),
                reason,
            },
        })
    };
    match cfg.segmenter {
        SegmenterKind::Builtin => Ok(builtin("asked for".into())),
        SegmenterKind::Sam => {
            if let Some(path) = missing_files(&sam_files).into_iter().next() {
                return Err(ModelError::FileMissing {
                    setting: "homm.segmenter".into(),
                    kind: "sam".into(),
                    path,
                });
            }
            open_sam("asked for".into())
        }
        SegmenterKind::Auto => {
            let missing = missing_files(&sam_files);
            if let Some(path) = missing.first() {
                return Ok(builtin(format!(
                    "SAM model {} not found (scripts/setup.sh fetches it)",
                    path.display()
                )));
            }
            if let Err(why) = runtime_status(session) {
                tracing::warn!("SAM model present but ONNX Runtime is not: {why}");
                return Ok(builtin(format!("ONNX Runtime unavailable: {why}")));
            }
            open_sam("auto: SAM model files present".into())
        }
        SegmenterKind::Sam2 => {
            for (what, p) in [
                ("homm.sam2.encoder", &cfg.sam2.encoder),
                ("homm.sam2.decoder", &cfg.sam2.decoder),
            ] {
                if p.as_os_str().is_empty() {
                    return Err(ModelError::NotConfigured {
                        setting: "homm.segmenter".into(),
                        kind: "sam2".into(),
                        what: format!(
                            "{what} = \"path/to/export.onnx\" (no SAM2 weights ship with homer)"
                        ),
                    });
                }
                if locate(p).is_none() {
                    return Err(ModelError::Other(format!(
                        "homm.segmenter = \"sam2\": {what} = {} not found",
                        p.display()
                    )));
                }
            }
            let segmenter =
                crate::models::sam2::Sam2Segmenter::open(&cfg.sam2, session).map_err(|source| {
                    ModelError::Open {
                        kind: "the SAM2 export (homm.sam2.encoder / homm.sam2.decoder)".into(),
                        source,
                    }
                })?;
            Ok(BuiltSegmenter {
                segmenter: Box::new(segmenter),
                choice: ModelChoice {
                    part: "segmenter".into(),
                    requested,
                    used: "sam2".into(),
                    files: vec![cfg.sam2.encoder.clone(), cfg.sam2.decoder.clone()],
                    reason: "asked for".into(),
                },
            })
        }
    }
}

/// For tests: the fetched model files at `paths`, or `None` (with a message) when they or the
/// runtime are missing. With `HOMER_REQUIRE_ORT` set (scripts/test.sh, hence CI, which runs
/// scripts/setup.sh first) a missing file is a failure, so these tests never skip silently.
#[doc(hidden)]
pub fn fetched_models_for_test(paths: &[&str]) -> Option<Vec<PathBuf>> {
    let found: Vec<Option<PathBuf>> = paths.iter().map(|p| locate(Path::new(p))).collect();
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
    if !crate::models::onnx::runtime_available() {
        eprintln!("skipped: no ONNX Runtime library (scripts/fetch_onnxruntime.sh)");
        return None;
    }
    Some(found.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_falls_back_to_builtin_when_the_files_are_missing_and_sam_is_an_error() {
        let mut cfg = HommConfig::default();
        cfg.sam.encoder = "/nonexistent/encoder.onnx".into();
        cfg.sam.decoder = "/nonexistent/sam.onnx".into();
        let built = build_segmenter(&cfg, &SessionOptions::default()).unwrap();
        assert_eq!(built.choice.used, "builtin");
        assert_eq!(built.choice.requested, "auto");
        assert!(built.choice.reason.contains("/nonexistent/encoder.onnx"));
        cfg.segmenter = SegmenterKind::Sam;
        let err = build_segmenter(&cfg, &SessionOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("/nonexistent/encoder.onnx") && err.contains("scripts/setup.sh"),
            "{err}"
        );
        cfg.segmenter = SegmenterKind::Sam2;
        let err = build_segmenter(&cfg, &SessionOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("homm.sam2.encoder"), "{err}");
    }
}
