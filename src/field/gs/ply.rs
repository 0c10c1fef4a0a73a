//! The standard 3DGS `.ply`: binary little-endian vertices with x y z, nx ny nz, f_dc_0..2,
//! f_rest_0..44, opacity, scale_0..2, rot_0..3 — the property names other splat viewers read.
//! Values are stored raw as in the original code: opacity as a logit, scales as logs,
//! rotations as (w, x, y, z), f_rest channel-major (all red coefficients, then green, blue).
//!
//! The reader accepts any property order, extra properties, float or double, and fewer SH
//! bands (0, 9, 24 or 45 f_rest values); a missing required property is an error naming it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::sh;
use super::splats::{Group, Splats};
use crate::fsutil::{self, WriteError};

#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a PLY file or a malformed header: {problem}")]
    Header { path: PathBuf, problem: String },
    #[error(
        "{path}: missing property `{field}` (a 3DGS .ply needs x y z f_dc_0..2 opacity scale_0..2 rot_0..3)"
    )]
    MissingField { path: PathBuf, field: String },
    #[error("{path}: {problem}")]
    Body { path: PathBuf, problem: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

const REST_PER_CHANNEL: usize = sh::MAX_COEFFS - 1;

fn property_names() -> Vec<String> {
    let mut names: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"].map(String::from).to_vec();
    names.extend((0..3).map(|i| format!("f_dc_{i}")));
    names.extend((0..3 * REST_PER_CHANNEL).map(|i| format!("f_rest_{i}")));
    names.push("opacity".into());
    names.extend((0..3).map(|i| format!("scale_{i}")));
    names.extend((0..4).map(|i| format!("rot_{i}")));
    names
}

/// Serialises splats (all 3 SH bands; unused ones are zero) as a binary PLY.
pub fn to_bytes(splats: &Splats) -> Vec<u8> {
    let names = property_names();
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by homer\nelement vertex {}\n",
        splats.len()
    );
    for n in &names {
        out.push_str(&format!("property float {n}\n"));
    }
    out.push_str("end_header\n");
    let mut bytes = out.into_bytes();
    bytes.reserve(splats.len() * names.len() * 4);
    let mut put = |v: f32| bytes.extend_from_slice(&v.to_le_bytes());
    for i in 0..splats.len() {
        splats.get(Group::Means, i).iter().for_each(|v| put(*v));
        (0..3).for_each(|_| put(0.0));
        splats.get(Group::ShDc, i).iter().for_each(|v| put(*v));
        let rest = splats.get(Group::ShRest, i);
        for ch in 0..3 {
            for k in 0..REST_PER_CHANNEL {
                put(rest[k * 3 + ch]);
            }
        }
        put(splats.group(Group::OpacityLogits)[i]);
        splats.get(Group::LogScales, i).iter().for_each(|v| put(*v));
        splats.get(Group::Quats, i).iter().for_each(|v| put(*v));
    }
    bytes
}

/// Writes `splats` to `path` atomically.
pub fn save(splats: &Splats, path: &Path) -> Result<(), PlyError> {
    Ok(fsutil::write_atomic(path, &to_bytes(splats))?)
}

/// Reads a 3DGS `.ply`; returns the splats and the SH degree its f_rest properties carry.
pub fn load(path: &Path) -> Result<(Splats, u32), PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    from_bytes(&bytes, path)
}

#[derive(Clone, Copy)]
enum Scalar {
    F32,
    F64,
    U8,
    I32,
    U32,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            "uchar" | "uint8" => Scalar::U8,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::U8 => 1,
            Scalar::F64 => 8,
            _ => 4,
        }
    }
    fn read(self, b: &[u8]) -> f32 {
        match self {
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            Scalar::F64 => {
                f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32
            }
            Scalar::U8 => b[0] as f32,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        }
    }
}

pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<(Splats, u32), PlyError> {
    let header_err = |problem: &str| PlyError::Header {
        path: path.to_path_buf(),
        problem: problem.to_string(),
    };
    let marker = b"end_header\n";
    let end = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| header_err("no end_header line"))?;
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| header_err("header is not text"))?;
    let body = &bytes[end + marker.len()..];
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(header_err("does not start with `ply`"));
    }
    let mut count = None;
    let mut in_vertex = false;
    let mut props: Vec<(String, Scalar)> = Vec::new();
    for line in lines {
        let parts: Vec<&str> = line.split_whitespace().collect();
        match parts.as_slice() {
            ["format", fmt, _] if *fmt != "binary_little_endian" => {
                return Err(header_err(&format!(
                    "format `{fmt}` is not supported (binary_little_endian only)"
                )));
            }
            ["element", name, n] => {
                if count.is_some() && in_vertex {
                    // Elements after the vertices are ignored; they follow the vertex data.
                    in_vertex = false;
                    continue;
                }
                in_vertex = *name == "vertex";
                if in_vertex {
                    count = Some(
                        n.parse::<usize>()
                            .map_err(|_| header_err("bad vertex count"))?,
                    );
                } else if count.is_none() {
                    return Err(header_err(&format!(
                        "element `{name}` before the vertices is not supported"
                    )));
                }
            }
            ["property", "list", ..] if in_vertex => {
                return Err(header_err("list properties on vertices are not supported"));
            }
            ["property", ty, name] if in_vertex => {
                let scalar = Scalar::parse(ty)
                    .ok_or_else(|| header_err(&format!("property type `{ty}` is not supported")))?;
                props.push((name.to_string(), scalar));
            }
            _ => {}
        }
    }
    let count = count.ok_or_else(|| header_err("no vertex element"))?;
    let mut offsets = HashMap::new();
    let mut row = 0;
    for (name, scalar) in &props {
        offsets.insert(name.as_str(), (row, *scalar));
        row += scalar.size();
    }
    // The count comes from the header: a product past usize is as short a body as any.
    let need = count.checked_mul(row);
    if need.is_none_or(|need| body.len() < need) {
        return Err(PlyError::Body {
            path: path.to_path_buf(),
            problem: format!(
                "{count} vertices of {row} bytes need {} bytes, the file has {} (truncated?)",
                need.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string()),
                body.len()
            ),
        });
    }
    let field = |name: &str| {
        offsets
            .get(name)
            .copied()
            .ok_or_else(|| PlyError::MissingField {
                path: path.to_path_buf(),
                field: name.to_string(),
            })
    };
    let mut fixed = Vec::new();
    for name in [
        "x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
        "rot_0", "rot_1", "rot_2", "rot_3",
    ] {
        fixed.push(field(name)?);
    }
    let rest_count = (0..)
        .take_while(|i| offsets.contains_key(format!("f_rest_{i}").as_str()))
        .count();
    let per_channel = rest_count / 3;
    let degree = match per_channel {
        0 => 0,
        3 => 1,
        8 => 2,
        15 => 3,
        _ => {
            return Err(PlyError::Body {
                path: path.to_path_buf(),
                problem: format!(
                    "{rest_count} f_rest properties do not match an SH degree (0, 9, 24 or 45)"
                ),
            });
        }
    };
    let rest: Vec<(usize, Scalar)> = (0..rest_count)
        .map(|i| offsets[format!("f_rest_{i}").as_str()])
        .collect();
    let mut splats = Splats::default();
    for g in Group::ALL {
        splats.group_mut(g).reserve(count * g.stride());
    }
    for v in 0..count {
        let r = &body[v * row..(v + 1) * row];
        let val = |(off, s): (usize, Scalar)| s.read(&r[off..]);
        let f: Vec<f32> = fixed.iter().map(|&p| val(p)).collect();
        splats.group_mut(Group::Means).extend_from_slice(&f[0..3]);
        splats.group_mut(Group::ShDc).extend_from_slice(&f[3..6]);
        splats.group_mut(Group::OpacityLogits).push(f[6]);
        splats
            .group_mut(Group::LogScales)
            .extend_from_slice(&f[7..10]);
        splats.group_mut(Group::Quats).extend_from_slice(&f[10..14]);
        let mut coeffs = [0.0f32; 3 * REST_PER_CHANNEL];
        for ch in 0..3 {
            for k in 0..per_channel {
                coeffs[k * 3 + ch] = val(rest[ch * per_channel + k]);
            }
        }
        splats.group_mut(Group::ShRest).extend_from_slice(&coeffs);
    }
    Ok((splats, degree))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn round_trip_keeps_every_value() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let mut s = Splats::default();
        for g in Group::ALL {
            *s.group_mut(g) = (0..7 * g.stride())
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
        }
        let bytes = to_bytes(&s);
        let text = String::from_utf8_lossy(&bytes[..bytes.len().min(2000)]);
        assert!(text.contains("property float f_rest_44") && text.contains("property float rot_3"));
        let (back, degree) = from_bytes(&bytes, Path::new("t.ply")).unwrap();
        assert_eq!(degree, 3);
        assert_eq!(back, s);
        // f_rest is channel-major: f_rest_1 is the red coefficient of band index 2.
        let props = property_names();
        let first = props.iter().position(|p| p == "f_rest_1").unwrap();
        let v = f32::from_le_bytes(
            bytes[bytes.len() - 7 * props.len() * 4 + first * 4..][..4]
                .try_into()
                .unwrap(),
        );
        assert_eq!(v, s.get(Group::ShRest, 0)[3]);
    }

    #[test]
    fn missing_fields_are_named() {
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\nproperty float scale_0\nend_header\n";
        let mut bytes = text.as_bytes().to_vec();
        bytes.extend_from_slice(&[0u8; 28]);
        let err = from_bytes(&bytes, Path::new("broken.ply"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("broken.ply") && err.contains("`opacity`"),
            "{err}"
        );
        let err = from_bytes(b"ply\nformat ascii 1.0\nend_header\n", Path::new("a.ply"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("ascii"), "{err}");
        assert!(from_bytes(b"not a ply", Path::new("b.ply")).is_err());
        // A count whose byte size overflows is a truncation error, not a panic.
        let huge = String::from_utf8_lossy(&to_bytes(&Splats::default()))
            .replace("element vertex 0", "element vertex 100000000000000000");
        let err = from_bytes(huge.as_bytes(), Path::new("huge.ply"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("huge.ply") && err.contains("truncated"),
            "{err}"
        );
    }

    /// Fuzz regression: a vertex count near 2^64 made `count * row` overflow (a panic).
    #[test]
    fn a_huge_vertex_count_is_an_error_not_a_panic() {
        let bytes = to_bytes(&Splats::default());
        let text = String::from_utf8_lossy(&bytes).replace(
            "element vertex 0",
            &format!("element vertex {}", usize::MAX / 3),
        );
        let err = from_bytes(text.as_bytes(), Path::new("big.ply"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("more than 2^64") && err.contains("big.ply"),
            "{err}"
        );
    }
}
