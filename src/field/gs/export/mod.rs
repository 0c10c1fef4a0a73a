//! Splat files for the web viewers: antimatter15's `.splat`, Niantic's `.spz` and PlayCanvas's
//! compressed PLY, written from the splat set (and `.splat`/`.spz` read back, for `homer export`'s
//! inputs and the round-trip tests). homer's own `model.ply` stays the lossless format
//! (`super::ply`); these are the smaller, quantised files SuperSplat, Spark and the other viewers
//! open. One module per format, each following that format's published reference code.
//!
//! Every format keeps homer's (PLY, COLMAP "right-down-forward") axes: `.spz` is written with no
//! coordinate conversion, as Niantic's `ply_to_spz` and splat-transform do by default.

pub mod compressed_ply;
pub mod splat;
pub mod spz;

use std::path::{Path, PathBuf};

use super::ply::{self, PlyError};
use super::splats::Splats;
use crate::fsutil::{self, WriteError};

/// The SH DC basis constant: colour = 0.5 + C0 · dc (as every 3DGS viewer decodes it).
pub const SH_C0: f32 = super::sh::C0;

/// Errors reading a model or writing a splat file; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid {format} file: {problem}")]
    Malformed {
        path: PathBuf,
        format: &'static str,
        problem: String,
    },
    #[error("{path}: the model has no splats; there is nothing to export")]
    Empty { path: PathBuf },
    #[error(transparent)]
    Ply(#[from] PlyError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The viewer formats `homer export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// antimatter15's `.splat`: 32 bytes a splat, no SH.
    Splat,
    /// Niantic's `.spz`, version 3 (gzip).
    Spz,
    /// PlayCanvas's chunked `.compressed.ply`.
    PlyCompressed,
}

impl Format {
    pub const ALL: [Format; 3] = [Format::Splat, Format::Spz, Format::PlyCompressed];

    /// The name `--format` takes.
    pub fn name(self) -> &'static str {
        match self {
            Format::Splat => "splat",
            Format::Spz => "spz",
            Format::PlyCompressed => "ply-compressed",
        }
    }

    /// The file name ending viewers recognise the format by.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Splat => "splat",
            Format::Spz => "spz",
            Format::PlyCompressed => "compressed.ply",
        }
    }

    /// Encodes `splats` (carrying SH up to `sh_degree`) in this format.
    pub fn encode(self, splats: &Splats, sh_degree: u32) -> Vec<u8> {
        match self {
            Format::Splat => splat::to_bytes(splats),
            Format::Spz => spz::to_bytes(splats, sh_degree),
            Format::PlyCompressed => compressed_ply::to_bytes(splats, sh_degree),
        }
    }
}

/// Writes `splats` to `path` in `format`, atomically (a temporary name, then a rename), so a
/// failed write leaves nothing under `path`.
pub fn save(
    format: Format,
    splats: &Splats,
    sh_degree: u32,
    path: &Path,
) -> Result<(), ExportError> {
    if splats.is_empty() {
        return Err(ExportError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(fsutil::write_atomic(
        path,
        &format.encode(splats, sh_degree),
    )?)
}

/// Reads a model homer can export from: a 3DGS `.ply`, a `.splat` or a `.spz`, chosen by the
/// file's first bytes (not its name), so a misnamed file is still read or refused for what it is.
/// Returns the splats and the SH degree they carry.
pub fn load_model(path: &Path) -> Result<(Splats, u32), ExportError> {
    let bytes = std::fs::read(path).map_err(|source| ExportError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_model(&bytes, path)
}

/// [`load_model`] on a file's bytes already read (`path` names it in errors and, for `.splat`,
/// says what it is): for callers that keep the bytes, such as `homer view`, which serves them.
pub fn parse_model(bytes: &[u8], path: &Path) -> Result<(Splats, u32), ExportError> {
    let (splats, degree) = match model_format(bytes, path) {
        Some("ply") => ply::from_bytes(bytes, path)?,
        Some("spz") => spz::from_bytes(bytes, path)?,
        Some(_) => (splat::from_bytes(bytes, path)?, 0),
        None => {
            return Err(ExportError::Malformed {
                path: path.to_path_buf(),
                format: "model",
                problem: "not a PLY (no `ply` line), a .spz (no gzip or NGSP header) or a .splat \
                          (name does not end in .splat)"
                    .into(),
            });
        }
    };
    if splats.is_empty() {
        return Err(ExportError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok((splats, degree))
}

/// What a model file is, `ply`, `spz` or `splat`, by its first bytes; a `.splat`, which has no
/// magic number, by its name (its size is checked when it is read). `None`: none of them.
pub fn model_format(bytes: &[u8], path: &Path) -> Option<&'static str> {
    if bytes.starts_with(b"ply") {
        Some("ply")
    } else if bytes.starts_with(&[0x1f, 0x8b]) || bytes.starts_with(b"NGSP") {
        Some("spz")
    } else if path.extension().is_some_and(|e| e == "splat") {
        Some("splat")
    } else {
        None
    }
}

/// A normalised (w, x, y, z) quaternion; the identity for a zero or non-finite one, so a broken
/// rotation cannot turn into NaN bytes.
pub(crate) fn unit_quat(q: &[f32]) -> [f32; 4] {
    let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
    if n > 0.0 && n.is_finite() {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

/// `x` rounded into a byte (NaN → 0).
pub(crate) fn to_u8(x: f32) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

#[cfg(test)]
pub(crate) mod test_util {
    use rand::{Rng, SeedableRng};

    use super::super::sh;
    use super::super::splats::{Group, SplatInit, Splats};

    /// `n` random splats of a plausible trained model (colours in range, SH within ±0.5).
    pub fn random_splats(n: usize, seed: u64) -> Splats {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut s = Splats::default();
        for _ in 0..n {
            let mut shc = [[0.0f32; 3]; sh::MAX_COEFFS];
            for (k, c) in shc.iter_mut().enumerate() {
                for v in c.iter_mut() {
                    *v = if k == 0 {
                        rng.random_range(-1.5..1.5)
                    } else {
                        rng.random_range(-0.5..0.5)
                    };
                }
            }
            s.push(&SplatInit {
                mean: [
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(1.0..8.0),
                ],
                log_scale: [
                    rng.random_range(-6.0..-1.0),
                    rng.random_range(-6.0..-1.0),
                    rng.random_range(-6.0..-1.0),
                ],
                quat: [
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ],
                opacity_logit: rng.random_range(-4.0..4.0),
                sh: shc,
            });
        }
        assert_eq!(s.group(Group::ShRest).len(), n * Group::ShRest.stride());
        s
    }

    /// The angle-free distance between two rotations: 1 − |⟨a, b⟩| of the unit quaternions.
    pub fn quat_distance(a: &[f32], b: &[f32]) -> f32 {
        let a = super::unit_quat(a);
        let b = super::unit_quat(b);
        1.0 - (0..4).map(|i| a[i] * b[i]).sum::<f32>().abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_formats_by_magic_and_splat_by_name() {
        let p = Path::new("m.bin");
        assert_eq!(model_format(b"ply\nformat", p), Some("ply"));
        assert_eq!(model_format(&[0x1f, 0x8b, 8], p), Some("spz"));
        assert_eq!(model_format(b"NGSP....", p), Some("spz"));
        assert_eq!(model_format(&[0u8; 32], p), None);
        assert_eq!(
            model_format(&[0u8; 32], Path::new("m.splat")),
            Some("splat")
        );
        // The magic wins over the name.
        assert_eq!(model_format(b"ply\n", Path::new("m.splat")), Some("ply"));
    }

    #[test]
    fn models_are_told_apart_by_content_and_bad_ones_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let s = test_util::random_splats(5, 1);
        let spz_path = dir.path().join("named.splat");
        // A .spz under a .splat name is still read as .spz (its gzip header decides).
        std::fs::write(&spz_path, spz::to_bytes(&s, 1)).unwrap();
        let (back, degree) = load_model(&spz_path).unwrap();
        assert_eq!((back.len(), degree), (5, 1));
        let junk = dir.path().join("junk.bin");
        std::fs::write(&junk, b"hello world").unwrap();
        let err = load_model(&junk).unwrap_err().to_string();
        assert!(
            err.contains("junk.bin") && err.contains("not a PLY"),
            "{err}"
        );
        let err = load_model(&dir.path().join("absent.ply"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("absent.ply"), "{err}");
    }

    #[test]
    fn unwritable_output_is_an_error_naming_it_and_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let blocker = dir.path().join("file");
        std::fs::write(&blocker, b"x").unwrap();
        let out = blocker.join("model.spz");
        let err = save(Format::Spz, &test_util::random_splats(3, 2), 0, &out)
            .unwrap_err()
            .to_string();
        // The directory that cannot be made is the one named.
        assert!(err.contains(blocker.to_str().unwrap()), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let err = save(
            Format::Splat,
            &Splats::default(),
            0,
            &dir.path().join("e.splat"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("e.splat") && err.contains("no splats"),
            "{err}"
        );
    }
}
