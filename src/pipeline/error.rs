//! The pipeline's one error type. A run crosses every stage, so its failures come from a dozen
//! typed errors (scene, images, HoMM, inpainting, training, evaluation, files); what a user needs
//! on top of the stage's own message is *what the pipeline was doing* ("loading the scene
//! DIR", "rendering view_003.png"). [`PipelineError`] is the stage's error with that context
//! line, and [`Context`] adds it, so the moved orchestration reads as it did in the binary while
//! the library still returns a typed error (the binary wraps it in `anyhow`).

use std::fmt;

/// Any stage's error, boxed.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A stage's error, with what the pipeline was doing when it failed (if said), or a problem with
/// how the inputs fit together.
#[derive(Debug)]
pub struct PipelineError {
    /// What was being done ("loading the scene DIR"), or the whole message of an input problem.
    what: Option<String>,
    source: Option<BoxError>,
}

impl PipelineError {
    /// Inputs that do not fit together: the message names the file, view or setting.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self {
            what: Some(message.into()),
            source: None,
        }
    }

    /// `source`, with what was being done.
    pub fn context(what: impl Into<String>, source: impl Into<BoxError>) -> Self {
        Self {
            what: Some(what.into()),
            source: Some(source.into()),
        }
    }

    fn stage(source: BoxError) -> Self {
        Self {
            what: None,
            source: Some(source),
        }
    }
}

impl fmt::Display for PipelineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.what, &self.source) {
            (Some(what), _) => f.write_str(what),
            (None, Some(source)) => source.fmt(f),
            (None, None) => f.write_str("pipeline error"),
        }
    }
}

impl std::error::Error for PipelineError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        let source = self.source.as_deref()?;
        if self.what.is_some() {
            Some(source)
        } else {
            // A bare stage error displays as itself, so its causes come next.
            source.source()
        }
    }
}

/// `?` on a stage's own error keeps its message as the pipeline error's.
macro_rules! from_stage_errors {
    ($($error:ty),* $(,)?) => {
        $(impl From<$error> for PipelineError {
            fn from(e: $error) -> Self {
                Self::stage(Box::new(e))
            }
        })*
    };
}

from_stage_errors!(
    std::io::Error,
    serde_json::Error,
    crate::compute::DeviceError,
    crate::config::ConfigError,
    crate::eval::metrics::MetricError,
    crate::eval::nn::ModelError,
    crate::eval::protocol::ScoreError,
    crate::field::gs::export::ExportError,
    crate::field::gs::ply::PlyError,
    crate::field::gs::raster::RasterError,
    crate::field::nerf::NerfError,
    crate::field::nerf::model::ModelError,
    crate::fsutil::WriteError,
    crate::homm::HommError,
    crate::homm::PromptError,
    crate::image::ImageIoError,
    crate::inpaint::InpaintError,
    crate::inpaint::RemoveError,
    crate::points::ResolveError,
    crate::points::ply::PointsPlyError,
    crate::render::EvalError,
    crate::render::PathFileError,
    crate::report::html::HtmlError,
    crate::scene::SceneError,
    crate::synth::SynthError,
    crate::train::InputError,
    crate::train::gs::TrainError,
    crate::train::nerf::NerfTrainError,
    crate::video::VideoError,
);

/// Adds what the pipeline was doing to a failure (as `anyhow::Context` does in the binary).
pub trait Context<T> {
    fn context(self, what: impl Into<String>) -> Result<T, PipelineError>;
    fn with_context<S: Into<String>>(self, what: impl FnOnce() -> S) -> Result<T, PipelineError>;
}

impl<T, E: Into<BoxError>> Context<T> for Result<T, E> {
    fn context(self, what: impl Into<String>) -> Result<T, PipelineError> {
        self.map_err(|e| PipelineError::context(what, e))
    }

    fn with_context<S: Into<String>>(self, what: impl FnOnce() -> S) -> Result<T, PipelineError> {
        self.map_err(|e| PipelineError::context(what(), e))
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, what: impl Into<String>) -> Result<T, PipelineError> {
        self.ok_or_else(|| PipelineError::invalid(what))
    }

    fn with_context<S: Into<String>>(self, what: impl FnOnce() -> S) -> Result<T, PipelineError> {
        self.ok_or_else(|| PipelineError::invalid(what()))
    }
}

/// Returns a [`PipelineError::invalid`] made with `format!`.
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::pipeline::PipelineError::invalid(format!($($arg)*)))
    };
}
pub(crate) use bail;

#[cfg(test)]
mod tests {
    use super::*;

    fn chain(e: &dyn std::error::Error) -> String {
        let mut parts = vec![e.to_string()];
        let mut source = e.source();
        while let Some(s) = source {
            parts.push(s.to_string());
            source = s.source();
        }
        parts.join(": ")
    }

    #[test]
    fn context_comes_first_then_the_stage_and_its_causes() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let wrapped: Result<(), _> = Err(crate::fsutil::WriteError::Write {
            path: "out/x.json".into(),
            source: io,
        });
        let e = wrapped.context("writing the record").unwrap_err();
        let text = chain(&e);
        assert!(text.starts_with("writing the record: "), "{text}");
        assert!(text.contains("no such file"), "{text}");
    }

    #[test]
    fn a_bare_stage_error_reads_as_itself_without_repeating() {
        let e: PipelineError =
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file").into();
        assert_eq!(chain(&e), "no such file");
        let none: Option<u8> = None;
        assert_eq!(
            none.context("the scene has no views")
                .unwrap_err()
                .to_string(),
            "the scene has no views"
        );
    }
}
