//! `homer export`: a trained splat model (homer's `model.ply`, or a `.splat`/`.spz`) rewritten
//! as one of the viewers' files (`field::gs::export`). The input is only read, and the output
//! is written under a temporary name and renamed, so a failure leaves neither changed.

use std::path::Path;
use std::time::Instant;

use super::error::{PipelineError, bail};
use crate::field::gs::export::{self, Format};

/// What an export wrote.
#[derive(Clone, Debug)]
pub struct Exported {
    pub splats: usize,
    pub sh_degree: u32,
    pub bytes: u64,
    /// Encoding and writing, without reading the model.
    pub seconds: f64,
}

/// Reads `model` and writes it to `out` in `format`.
pub fn export_model(model: &Path, format: Format, out: &Path) -> Result<Exported, PipelineError> {
    // Writing over the input would replace the only copy of the model with a lossy one.
    if let (Ok(a), Ok(b)) = (model.canonicalize(), out.canonicalize())
        && a == b
    {
        bail!(
            "the output {} is the model itself; choose another --out",
            out.display()
        );
    }
    let (splats, sh_degree) = export::load_model(model)?;
    let start = Instant::now();
    export::save(format, &splats, sh_degree, out)?;
    let seconds = start.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    Ok(Exported {
        splats: splats.len(),
        sh_degree,
        bytes,
        seconds,
    })
}
