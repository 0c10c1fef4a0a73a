//! Coloured point clouds as standard PLY (binary little-endian; x, y, z as float, red, green,
//! blue as uchar), the form every viewer (MeshLab, CloudCompare, Blender) opens. homer writes
//! its triangulated points this way for inspection and reads back its own files as the cache.
//! The reader accepts exactly the layout the writer produces and says what differs otherwise.

use std::path::{Path, PathBuf};

use super::ColouredPoint;
use crate::fsutil::{self, WriteError};

const HEADER_FIELDS: &str = "property float x\nproperty float y\nproperty float z\n\
property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";

#[derive(Debug, thiserror::Error)]
pub enum PointsPlyError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {problem}")]
    Format { path: PathBuf, problem: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

fn to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Writes `points` (position, RGB in [0, 1]) to `path` atomically.
pub fn save(points: &[ColouredPoint], path: &Path) -> Result<(), PointsPlyError> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment homer points\nelement vertex {}\n{HEADER_FIELDS}",
        points.len()
    )
    .into_bytes();
    for (p, c) in points {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend(c.map(to_u8));
    }
    Ok(fsutil::write_atomic(path, &out)?)
}

/// Reads a file written by [`save`]; colours come back in [0, 1] (8-bit precision).
pub fn load(path: &Path) -> Result<Vec<ColouredPoint>, PointsPlyError> {
    let bytes = std::fs::read(path).map_err(|source| PointsPlyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    from_bytes(&bytes, path)
}

/// [`load`] on the file's bytes (`path` names it in errors).
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Vec<ColouredPoint>, PointsPlyError> {
    let bad = |problem: String| PointsPlyError::Format {
        path: path.to_path_buf(),
        problem,
    };
    let end = b"end_header\n";
    let header_len = bytes
        .windows(end.len())
        .position(|w| w == end)
        .map(|p| p + end.len())
        .ok_or_else(|| bad("no end_header line: not a PLY file".into()))?;
    let header =
        std::str::from_utf8(&bytes[..header_len]).map_err(|_| bad("header is not text".into()))?;
    let mut lines = header.lines();
    if lines.next() != Some("ply") || lines.next() != Some("format binary_little_endian 1.0") {
        return Err(bad("not a binary little-endian PLY file".into()));
    }
    let count: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .ok_or_else(|| bad("no `element vertex N` line".into()))?;
    if !header.ends_with(HEADER_FIELDS) {
        return Err(bad(
            "vertex properties are not x, y, z (float), red, green, blue (uchar)".into(),
        ));
    }
    let body = &bytes[header_len..];
    let stride = 15;
    if body.len() != count.saturating_mul(stride) {
        return Err(bad(format!(
            "{count} vertices need {} bytes after the header, found {} (truncated?)",
            count.saturating_mul(stride),
            body.len()
        )));
    }
    Ok(body
        .chunks_exact(stride)
        .map(|r| {
            let f = |k: usize| f32::from_le_bytes([r[k], r[k + 1], r[k + 2], r[k + 3]]);
            (
                [f(0), f(4), f(8)],
                [r[12], r[13], r[14]].map(|c| c as f32 / 255.0),
            )
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_files() {
        let pts = vec![
            ([1.0, -2.5, 3.25], [0.0, 0.5, 1.0]),
            ([1e6, 0.0, -1e-3], [1.0, 0.2, 0.8]),
        ];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.ply");
        save(&pts, &path).unwrap();
        let back = load(&path).unwrap();
        assert_eq!(back.len(), 2);
        for ((p, c), (q, d)) in pts.iter().zip(&back) {
            assert_eq!(p, q);
            for k in 0..3 {
                assert!((c[k] - d[k]).abs() <= 0.5 / 255.0 + 1e-6);
            }
        }
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let err = load(&path).unwrap_err().to_string();
        assert!(err.contains("truncated") && err.contains("p.ply"), "{err}");
        std::fs::write(&path, b"hello").unwrap();
        assert!(load(&path).unwrap_err().to_string().contains("not a PLY"));
        let ascii = "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n";
        std::fs::write(&path, ascii).unwrap();
        assert!(
            load(&path)
                .unwrap_err()
                .to_string()
                .contains("little-endian")
        );
    }
}
