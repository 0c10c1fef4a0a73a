//! Choosing the segmenter a configuration asks for, in the library so every front end (the CLI,
//! a prompt page) builds the same one and reports the same choice.
//!
//! `homm.segmenter = "auto"` (the default) takes the learned SAM model when its files are where
//! `scripts/fetch_models.sh` puts them and ONNX Runtime can be loaded, and the built-in graph
//! cut otherwise; [`ModelChoice`] says which ran and why, for the console and the run record.
//! Naming a model explicitly (`"sam"`, `"sam2"`) whose files are missing is an error naming the
//! file and the set-up step, never a silent fall-back.
//!
//! Matchers are chosen here too: HoMM's (`homm.matcher`, named explicitly) and the one that
//! finds the correspondences homer triangulates its own points from (`points.matcher`, whose
//! `auto` takes XFeat when its weights were fetched: on real captures it gives three times the
//! built-in matcher's points).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::homm::{HommConfig, MatcherKind, SegmenterKind};
use crate::models::matcher::{Matcher, MatcherError};
use crate::models::onnx::{OnnxError, SessionOptions};
use crate::models::sam::{SamSegmenter, locate};
use crate::models::segmenter::Segmenter;
use crate::models::xfeat::{XFeatMatcher, XFeatParams};
use crate::points::{PointsConfig, PointsMatcherKind};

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
        "{setting} = \"{kind}\" needs {} but it is not there; run scripts/setup.sh ({fetch} fetches it)",
        path.display()
    )]
    FileMissing {
        setting: String,
        kind: String,
        path: PathBuf,
        /// The set-up step that fetches the file.
        fetch: &'static str,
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
    #[error("opening {kind}: {source}")]
    OpenMatcher {
        kind: String,
        #[source]
        source: MatcherError,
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
                    fetch: "scripts/fetch_models.sh",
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

/// A matcher with the record of why it was chosen.
pub struct BuiltMatcher {
    pub matcher: Box<dyn Matcher>,
    pub choice: ModelChoice,
}

fn builtin_matcher(cfg: &HommConfig) -> Box<dyn Matcher> {
    Box::new(crate::models::matcher_builtin::BuiltinMatcher::new(
        cfg.builtin_matcher.clone(),
    ))
}

fn xfeat_matcher(
    params: &XFeatParams,
    setting: &str,
    cache_images: usize,
) -> Result<(Box<dyn Matcher>, PathBuf), ModelError> {
    let path = locate(&params.weights).ok_or_else(|| ModelError::FileMissing {
        setting: setting.into(),
        kind: "xfeat".into(),
        path: params.weights.clone(),
        fetch: "scripts/fetch_xfeat.sh",
    })?;
    let params = XFeatParams {
        weights: path.clone(),
        ..params.clone()
    };
    let matcher = XFeatMatcher::new(&params)
        .map_err(|source| ModelError::OpenMatcher {
            kind: "XFeat".into(),
            source,
        })?
        .with_cache_capacity(cache_images);
    Ok((Box::new(matcher), path))
}

/// The matcher `homm.matcher` names (HoMM pairs adjacent views, so two cached images suffice).
pub fn build_matcher(
    cfg: &HommConfig,
    session: &SessionOptions,
) -> Result<Box<dyn Matcher>, ModelError> {
    Ok(match cfg.matcher {
        MatcherKind::Builtin => builtin_matcher(cfg),
        MatcherKind::Xfeat => xfeat_matcher(&cfg.xfeat, "homm.matcher", 2)?.0,
        MatcherKind::Loftr => Box::new(
            crate::models::loftr::LoftrMatcher::open(&cfg.loftr, session).map_err(|source| {
                ModelError::Open {
                    kind: "the LoFTR export (homm.loftr.model)".into(),
                    source,
                }
            })?,
        ),
    })
}

/// The matcher homer's own points are triangulated from (`points.matcher`; see the module
/// header). Each view is matched with `points.neighbours` following ones, so XFeat keeps that
/// many images' features.
pub fn build_points_matcher(
    points: &PointsConfig,
    homm: &HommConfig,
    session: &SessionOptions,
) -> Result<BuiltMatcher, ModelError> {
    let cache_images = points.neighbours.max(1) + 1;
    let choice = |requested: &str, used: &str, files: Vec<PathBuf>, reason: String| ModelChoice {
        part: "points matcher".into(),
        requested: requested.into(),
        used: used.into(),
        files,
        reason,
    };
    let xfeat_reason = match points.matcher {
        PointsMatcherKind::Xfeat => Some("asked for".to_string()),
        PointsMatcherKind::Auto if locate(&points.xfeat.weights).is_some() => {
            Some("auto: XFeat weights present".to_string())
        }
        _ => None,
    };
    let requested = match points.matcher {
        PointsMatcherKind::Auto => "auto",
        PointsMatcherKind::Xfeat => "xfeat",
        PointsMatcherKind::Builtin => "builtin",
        PointsMatcherKind::Homm => "homm",
    };
    if let Some(reason) = xfeat_reason {
        let (matcher, path) = xfeat_matcher(&points.xfeat, "points.matcher", cache_images)?;
        return Ok(BuiltMatcher {
            matcher,
            choice: choice(requested, "xfeat", vec![path], reason),
        });
    }
    Ok(match points.matcher {
        PointsMatcherKind::Homm => {
            let used = match homm.matcher {
                MatcherKind::Builtin => "builtin",
                MatcherKind::Xfeat => "xfeat",
                MatcherKind::Loftr => "loftr",
            };
            BuiltMatcher {
                matcher: build_matcher(homm, session)?,
                choice: choice(requested, used, Vec::new(), "homm.matcher".into()),
            }
        }
        PointsMatcherKind::Builtin => BuiltMatcher {
            matcher: builtin_matcher(homm),
            choice: choice(requested, "builtin", Vec::new(), "asked for".into()),
        },
        // auto without the weights (xfeat itself returned above or failed in xfeat_matcher)
        PointsMatcherKind::Auto | PointsMatcherKind::Xfeat => BuiltMatcher {
            matcher: builtin_matcher(homm),
            choice: choice(
                requested,
                "builtin",
                Vec::new(),
                format!(
                    "XFeat weights {} not found (scripts/setup.sh fetches them)",
                    points.xfeat.weights.display()
                ),
            ),
        },
    })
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

    #[test]
    fn points_matcher_auto_uses_xfeat_only_when_its_weights_are_there() {
        let homm = HommConfig::default();
        let mut points = PointsConfig::default();
        points.xfeat.weights = "/nonexistent/xfeat.pt".into();
        let built = build_points_matcher(&points, &homm, &SessionOptions::default()).unwrap();
        assert_eq!(built.choice.used, "builtin");
        assert_eq!(built.matcher.name(), "builtin-brief");
        assert!(built.choice.reason.contains("/nonexistent/xfeat.pt"));
        points.matcher = PointsMatcherKind::Xfeat;
        let err = build_points_matcher(&points, &homm, &SessionOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("/nonexistent/xfeat.pt")
                && err.contains("points.matcher")
                && err.contains("scripts/fetch_xfeat.sh"),
            "{err}"
        );
        let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(crate::models::xfeat::DEFAULT_WEIGHTS);
        if weights.is_file() {
            points.matcher = PointsMatcherKind::Auto;
            points.xfeat.weights = weights.clone();
            let built = build_points_matcher(&points, &homm, &SessionOptions::default()).unwrap();
            assert_eq!(built.choice.used, "xfeat");
            assert_eq!(built.choice.files, vec![weights]);
        }
    }
}
