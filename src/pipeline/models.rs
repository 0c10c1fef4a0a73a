//! The model factories: choosing the segmenter, matchers and inpainter a configuration asks for,
//! in the pipeline so every front end (the CLI, the prompt page, the demo) builds the same ones
//! and reports the same choice, and so the models themselves never read the stages' configs.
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
use crate::inpaint::{
    Candidate, CandidateKind, CheckedInpainter, ChosenInpainter, InpaintConfig, InpaintError,
    Inpainter, InpainterKind, LamaInpainter, LineGuidedInpainter, MiganInpainter, Mirror,
    OffsetInpainter, PatchMatchInpainter, RetexturedInpainter,
};
use crate::models::matcher::{Matcher, MatcherError};
use crate::models::onnx::{OnnxError, SessionOptions, locate, runtime_status};
use crate::models::sam::SamSegmenter;
use crate::models::segmenter::Segmenter;
use crate::models::xfeat::{XFeatMatcher, XFeatParams};
use crate::points::{PointsConfig, PointsMatcherKind};

use super::error::{Context, PipelineError};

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

/// An inpainter with the record of why it was chosen.
pub struct BuiltInpainter {
    pub inpainter: Box<dyn Inpainter>,
    pub choice: ModelChoice,
    /// The fill check around a learned inpainter (the same object `inpainter` runs).
    pub fill_check: Option<std::sync::Arc<CheckedInpainter>>,
    /// With `inpaint.candidates`: the rule that picks among them (the object `inpainter` runs).
    pub chosen: Option<std::sync::Arc<ChosenInpainter>>,
}

impl BuiltInpainter {
    pub(crate) fn plain(inpainter: Box<dyn Inpainter>, choice: ModelChoice) -> Self {
        Self {
            inpainter,
            choice,
            fill_check: None,
            chosen: None,
        }
    }

    /// A learned inpainter, checked unless `max_foreign` ≥ 1.
    pub(crate) fn learned(
        inpainter: Box<dyn Inpainter>,
        choice: ModelChoice,
        config: &InpaintConfig,
    ) -> Self {
        if config.learned_max_foreign >= 1.0 {
            return Self::plain(inpainter, choice);
        }
        let checked = std::sync::Arc::new(CheckedInpainter::new(
            inpainter,
            PatchMatchInpainter::new(config.patchmatch.clone()),
            config.learned_max_foreign,
        ));
        Self {
            inpainter: Box::new(checked.clone()),
            choice,
            fill_check: Some(checked),
            chosen: None,
        }
    }

    /// The same inpainter as one of several candidates per hole (`inpaint.candidates`), the
    /// ring-validation rule picking among them; unchanged when the list is empty.
    fn with_candidates(mut self, config: &InpaintConfig) -> Result<Self, InpaintError> {
        if config.candidates.is_empty() {
            return Ok(self);
        }
        let method: std::sync::Arc<dyn Inpainter> = std::sync::Arc::from(self.inpainter);
        let candidates = config
            .candidates
            .iter()
            .map(|kind| match kind {
                CandidateKind::Method => Candidate {
                    label: self.choice.used.clone(),
                    inpainter: method.clone(),
                    mirror: Mirror::None,
                },
                CandidateKind::MethodFlipped => Candidate {
                    label: format!("{} mirrored", self.choice.used),
                    inpainter: method.clone(),
                    mirror: Mirror::Horizontal,
                },
                CandidateKind::MethodFlippedVertically => Candidate {
                    label: format!("{} upside down", self.choice.used),
                    inpainter: method.clone(),
                    mirror: Mirror::Vertical,
                },
                CandidateKind::MethodTextured => Candidate {
                    label: format!("{} textured", self.choice.used),
                    inpainter: std::sync::Arc::new(RetexturedInpainter::new(
                        method.clone(),
                        PatchMatchInpainter::new(config.patchmatch.clone()),
                    )),
                    mirror: Mirror::None,
                },
                CandidateKind::Patchmatch => Candidate {
                    label: "patchmatch".into(),
                    inpainter: std::sync::Arc::new(PatchMatchInpainter::new(
                        config.patchmatch.clone(),
                    )),
                    mirror: Mirror::None,
                },
                CandidateKind::PatchmatchLines => Candidate {
                    label: "patchmatch_lines".into(),
                    inpainter: std::sync::Arc::new(LineGuidedInpainter::new(
                        PatchMatchInpainter::new(config.patchmatch.clone()),
                        config.lines.clone(),
                    )),
                    mirror: Mirror::None,
                },
                CandidateKind::Offsets => Candidate {
                    label: "offsets".into(),
                    inpainter: std::sync::Arc::new(OffsetInpainter::new(config.offsets.clone())),
                    mirror: Mirror::None,
                },
                CandidateKind::MethodOffsets => Candidate {
                    label: format!("offsets after {}", self.choice.used),
                    inpainter: std::sync::Arc::new(OffsetInpainter::guided_by(
                        config.offsets.clone(),
                        method.clone(),
                    )),
                    mirror: Mirror::None,
                },
            })
            .collect();
        let chosen = std::sync::Arc::new(ChosenInpainter::new(candidates)?);
        self.inpainter = Box::new(chosen.clone());
        self.chosen = Some(chosen);
        Ok(self)
    }
}

/// The inpainter the configuration asks for. `auto` takes MI-GAN when its file is present and
/// ONNX Runtime loads, else PatchMatch. Naming a model whose file is missing (`migan`, `lama`
/// without `lama_model`) is an error naming the problem, never a silent fall-back.
pub fn build_inpainter(
    config: &InpaintConfig,
    onnx: &SessionOptions,
) -> Result<BuiltInpainter, InpaintError> {
    build_method(config, onnx)?.with_candidates(config)
}

/// [`build_inpainter`]'s `inpaint.method`, before the candidates.
fn build_method(
    config: &InpaintConfig,
    onnx: &SessionOptions,
) -> Result<BuiltInpainter, InpaintError> {
    let requested = match config.method {
        InpainterKind::Auto => "auto",
        InpainterKind::Patchmatch => "patchmatch",
        InpainterKind::Migan => "migan",
        InpainterKind::Lama => "lama",
    };
    let choice = |used: &str, files: Vec<std::path::PathBuf>, reason: String| ModelChoice {
        part: "inpainter".into(),
        requested: requested.into(),
        used: used.into(),
        files,
        reason,
    };
    let patchmatch = |reason: String| {
        BuiltInpainter::plain(
            Box::new(PatchMatchInpainter::new(config.patchmatch.clone())),
            choice("patchmatch", Vec::new(), reason),
        )
    };
    let migan = |reason: String| -> Result<BuiltInpainter, InpaintError> {
        let m = MiganInpainter::load(&config.migan, onnx)?;
        let file = m.path().to_path_buf();
        Ok(BuiltInpainter::learned(
            Box::new(m),
            choice("migan", vec![file], reason),
            config,
        ))
    };
    let migan_file = locate(&config.migan.model);
    match config.method {
        InpainterKind::Patchmatch => Ok(patchmatch("asked for".into())),
        InpainterKind::Migan => match migan_file {
            None => Err(InpaintError::Model(format!(
                "inpaint.method = \"migan\" needs {} but it is not there; run scripts/setup.sh (scripts/fetch_models.sh fetches it)",
                config.migan.model.display()
            ))),
            Some(_) => migan("asked for".into()),
        },
        InpainterKind::Auto => {
            if migan_file.is_none() {
                return Ok(patchmatch(format!(
                    "MI-GAN model {} not found (scripts/setup.sh fetches it)",
                    config.migan.model.display()
                )));
            }
            if let Err(why) = runtime_status(onnx) {
                tracing::warn!("MI-GAN model present but ONNX Runtime is not: {why}");
                return Ok(patchmatch(format!("ONNX Runtime unavailable: {why}")));
            }
            migan("auto: MI-GAN model file present".into())
        }
        InpainterKind::Lama => {
            let path = config.lama_model.as_ref().ok_or_else(|| {
                InpaintError::Model(
                    "inpaint.method = \"lama\" needs inpaint.lama_model = \"path/to/lama.onnx\" (no LaMa weights ship with homer)"
                        .to_string(),
                )
            })?;
            Ok(BuiltInpainter::learned(
                Box::new(LamaInpainter::load(
                    path,
                    onnx,
                    config.lama_size,
                    config.ring_px,
                )?),
                choice("lama", vec![path.clone()], "asked for".into()),
                config,
            ))
        }
    }
}

/// The ONNX Runtime options every model of a run shares.
pub fn session_options(homm: &HommConfig) -> SessionOptions {
    SessionOptions {
        library: homm.onnx_library.clone(),
        threads: 0,
    }
}

/// HoMM's matcher (`homm.matcher`), with what failed said.
pub fn homm_matcher(
    cfg: &HommConfig,
    session: &SessionOptions,
) -> Result<Box<dyn Matcher>, PipelineError> {
    build_matcher(cfg, session).context("setting up the matcher (homm.matcher)")
}

/// The segmenter the configuration names, its choice logged.
pub fn segmenter(
    cfg: &HommConfig,
    session: &SessionOptions,
) -> Result<BuiltSegmenter, PipelineError> {
    let built = build_segmenter(cfg, session).context("setting up the segmenter")?;
    built.choice.log();
    Ok(built)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PatchMatch as the method with `candidates` (a TOML list) from the config's own text, and a
    /// graded test image with a square hole of `side` pixels.
    fn candidates_from_config(
        candidates: &str,
        side: u32,
    ) -> (
        crate::config::Config,
        BuiltInpainter,
        crate::image::RgbImage,
        crate::image::Mask,
    ) {
        let config: crate::config::Config = crate::config::load(
            None,
            &[
                "inpaint.method=\"patchmatch\"".into(),
                format!("inpaint.candidates={candidates}"),
            ],
        )
        .unwrap();
        let built = build_inpainter(&config.inpaint, &SessionOptions::default()).unwrap();
        let (w, h) = (4 * side, 3 * side + side / 3);
        let image = crate::image::RgbImage::from_fn(w, h, |x, y| {
            ::image::Rgb([
                x as f32 / w as f32,
                y as f32 / h as f32,
                ((x + y) % 7) as f32 / 7.0,
            ])
        });
        let (x0, y0) = (4 * side / 3, side);
        let mask = crate::image::Mask::from_fn(w, h, |x, y| {
            (x0..x0 + side).contains(&x) && (y0..y0 + side).contains(&y)
        });
        (config, built, image, mask)
    }

    /// Fills `mask` with `built` and returns the labels of the candidates the rule weighed for
    /// the first hole, in order.
    fn first_choice_labels(
        built: BuiltInpainter,
        image: &crate::image::RgbImage,
        mask: &crate::image::Mask,
    ) -> Vec<String> {
        built.inpainter.inpaint(image, mask).unwrap();
        let choices = built.chosen.expect("the rule is recorded").choices();
        (choices[0].ring_errors.iter())
            .map(|(l, _)| l.clone())
            .collect()
    }

    /// `"patchmatch_lines"` in the config builds the line-guided candidate beside the others.
    #[test]
    fn the_line_guided_candidate_is_built_from_its_config_name() {
        let (_, built, image, mask) =
            candidates_from_config("[\"patchmatch\", \"patchmatch_lines\"]", 12);
        assert_eq!(
            first_choice_labels(built, &image, &mask),
            ["patchmatch", "patchmatch_lines"]
        );
    }

    /// `"offsets"` and `"method_offsets"` build the offset fills, harmonic-guided and guided by
    /// the method (PatchMatch here), recorded under their labels; the method-guided one is the
    /// same fill as an `OffsetInpainter` guided by the method directly.
    #[test]
    fn the_offset_candidates_are_built_from_their_config_names() {
        let (config, built, image, mask) =
            candidates_from_config("[\"offsets\", \"method_offsets\"]", 16);
        assert_eq!(
            first_choice_labels(built, &image, &mask),
            ["offsets", "offsets after patchmatch"]
        );
        let (_, alone, _, _) = candidates_from_config("[\"method_offsets\"]", 16);
        let direct = OffsetInpainter::guided_by(
            config.inpaint.offsets.clone(),
            std::sync::Arc::new(PatchMatchInpainter::new(config.inpaint.patchmatch.clone())),
        );
        assert_eq!(
            alone.inpainter.inpaint(&image, &mask).unwrap(),
            direct.inpaint(&image, &mask).unwrap()
        );
    }

    /// `"method_textured"` alone: every fill is the method's, re-textured by PatchMatch, and
    /// recorded under that label.
    #[test]
    fn the_retextured_candidate_is_built_from_its_config_name() {
        let (config, built, image, mask) = candidates_from_config("[\"method_textured\"]", 16);
        let filled = built.inpainter.inpaint(&image, &mask).unwrap();
        let choices = built.chosen.expect("the rule is recorded").choices();
        assert_eq!(choices[0].ring_errors.len(), 1);
        assert_eq!(choices[0].ring_errors[0].0, "patchmatch textured");
        let direct = RetexturedInpainter::new(
            std::sync::Arc::new(PatchMatchInpainter::new(config.inpaint.patchmatch.clone())),
            PatchMatchInpainter::new(config.inpaint.patchmatch.clone()),
        )
        .inpaint(&image, &mask)
        .unwrap();
        assert_eq!(filled, direct);
    }

    /// `inpaint.candidates` reaches the inpainter the pipeline runs: every fill goes through the
    /// rule, which records one choice per hole among exactly the configured candidates.
    #[test]
    fn configured_candidates_wrap_the_method_and_record_each_choice() {
        let config = InpaintConfig {
            method: InpainterKind::Patchmatch,
            candidates: vec![CandidateKind::Method, CandidateKind::MethodFlipped],
            ..Default::default()
        };
        let built = build_inpainter(&config, &SessionOptions::default()).unwrap();
        assert_eq!(
            built.inpainter.name(),
            "best of patchmatch, patchmatch mirrored"
        );
        let image = crate::image::RgbImage::from_fn(48, 40, |x, y| {
            ::image::Rgb([x as f32 / 48.0, y as f32 / 40.0, ((x + y) % 7) as f32 / 7.0])
        });
        let mask = crate::image::Mask::from_fn(48, 40, |x, y| {
            (16..28).contains(&x) && (12..24).contains(&y)
        });
        let filled = built.inpainter.inpaint(&image, &mask).unwrap();
        for (x, y, p) in filled.enumerate_pixels() {
            if !mask.get(x as i64, y as i64) {
                assert_eq!(
                    p,
                    image.get_pixel(x, y),
                    "changed outside the hole at {x},{y}"
                );
            }
        }
        let choices = built.chosen.expect("the rule is recorded").choices();
        assert_eq!(choices.len(), 1);
        let labels: Vec<&str> = choices[0]
            .ring_errors
            .iter()
            .map(|(l, _)| l.as_str())
            .collect();
        assert_eq!(labels, ["patchmatch", "patchmatch mirrored"]);
        assert!(labels.contains(&choices[0].chosen.as_str()));
        // Without candidates nothing wraps the method.
        let plain = build_inpainter(
            &InpaintConfig {
                method: InpainterKind::Patchmatch,
                candidates: Vec::new(),
                ..Default::default()
            },
            &SessionOptions::default(),
        )
        .unwrap();
        assert!(plain.chosen.is_none());
        assert_eq!(plain.inpainter.name(), "patchmatch");
    }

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

    /// `homer remove` runs MI-GAN behind the fill check unless the configuration turns it off.
    #[test]
    fn migan_runs_behind_the_fill_check_unless_it_is_turned_off() {
        if crate::models::onnx::fetched_models_for_test(&[crate::inpaint::migan::DEFAULT_MODEL])
            .is_none()
        {
            return;
        }
        let config = crate::inpaint::InpaintConfig {
            method: crate::inpaint::InpainterKind::Migan,
            ..Default::default()
        };
        let built = build_inpainter(&config, &SessionOptions::default()).unwrap();
        // The default candidates: MI-GAN and MI-GAN on the mirrored view, both checked.
        assert_eq!(built.inpainter.name(), "best of migan, migan mirrored");
        let check = built.fill_check.expect("checked by default");
        assert_eq!(check.summary().max_foreign, 0.05);
        let off = crate::inpaint::InpaintConfig {
            learned_max_foreign: 1.0,
            ..config
        };
        let built = build_inpainter(&off, &SessionOptions::default()).unwrap();
        assert!(built.fill_check.is_none());
    }

    #[test]
    fn asking_for_migan_without_its_file_names_it_and_auto_falls_back() {
        let config = crate::inpaint::InpaintConfig {
            method: crate::inpaint::InpainterKind::Migan,
            migan: crate::inpaint::MiganConfig {
                model: "/nonexistent/migan.onnx".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        let err = build_inpainter(&config, &SessionOptions::default())
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("/nonexistent/migan.onnx") && err.contains("scripts/setup.sh"),
            "{err}"
        );
        let auto = crate::inpaint::InpaintConfig {
            method: crate::inpaint::InpainterKind::Auto,
            ..config
        };
        let built = build_inpainter(&auto, &SessionOptions::default()).unwrap();
        assert_eq!(built.choice.used, "patchmatch");
        assert_eq!(
            built.inpainter.name(),
            "best of patchmatch, patchmatch mirrored"
        );
    }

    #[test]
    fn lama_without_a_model_path_is_a_clear_error() {
        let config = crate::inpaint::InpaintConfig {
            method: crate::inpaint::InpainterKind::Lama,
            ..Default::default()
        };
        let err = build_inpainter(&config, &SessionOptions::default())
            .map(|_| ())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("lama_model"), "{err}");
        let config = crate::inpaint::InpaintConfig {
            lama_model: Some("/nonexistent/lama.onnx".into()),
            ..config
        };
        let err = build_inpainter(&config, &SessionOptions::default())
            .map(|_| ())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("/nonexistent/lama.onnx"), "{err}");
    }
}
