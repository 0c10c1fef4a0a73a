//! A minimal `.npy` reader and writer for the one array homer needs: a C-ordered 2-D array of
//! little-endian float64 (LLFF's `poses_bounds.npy`). Writing a full NumPy parser would buy
//! nothing; anything outside that case is rejected with a message saying what was found.
//!
//! Format (NumPy's `format.py`): magic `\x93NUMPY`, version byte pair, a header length (u16 in
//! version 1, u32 in versions 2 and 3), then a Python dict literal
//! `{'descr': '<f8', 'fortran_order': False, 'shape': (N, 17), }` padded with spaces to a
//! multiple of 64 bytes and ending in `\n`, then the raw data.

use std::path::Path;

use crate::fsutil;
use crate::scene::SceneError;

const MAGIC: &[u8] = b"\x93NUMPY";

/// A 2-D float64 array, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Array2 {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Array2 {
    pub fn row(&self, r: usize) -> &[f64] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }
}

fn corrupt(path: &Path, offset: usize, message: impl Into<String>) -> SceneError {
    SceneError::Corrupt {
        path: path.to_path_buf(),
        offset: offset as u64,
        message: message.into(),
    }
}

pub fn read_f64_2d(path: &Path) -> Result<Array2, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| SceneError::read(path, e))?;
    parse_f64_2d(path, &bytes)
}

/// Parses `.npy` content; `path` only names the file in errors.
pub fn parse_f64_2d(path: &Path, bytes: &[u8]) -> Result<Array2, SceneError> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(corrupt(path, 0, "not a .npy file (bad magic)"));
    }
    let major = bytes[6];
    let (header_len, header_start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            let len_bytes = bytes
                .get(8..12)
                .ok_or_else(|| corrupt(path, 8, "file ends inside the header length"))?;
            let mut b = [0u8; 4];
            b.copy_from_slice(len_bytes);
            (u32::from_le_bytes(b) as usize, 12)
        }
        v => return Err(corrupt(path, 6, format!("unsupported .npy version {v}"))),
    };
    let header_end = header_start
        .checked_add(header_len)
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| corrupt(path, header_start, "file ends inside the header"))?;
    let header = std::str::from_utf8(&bytes[header_start..header_end])
        .map_err(|_| corrupt(path, header_start, "header is not text"))?;
    let header = parse_header(header).map_err(|m| corrupt(path, header_start, m))?;
    if header.descr != "<f8" {
        return Err(corrupt(
            path,
            header_start,
            format!(
                "dtype is `{}`, expected little-endian float64 `<f8`",
                header.descr
            ),
        ));
    }
    if header.fortran_order {
        return Err(corrupt(
            path,
            header_start,
            "array is in Fortran order; only C order is supported",
        ));
    }
    let [rows, cols] = header.shape[..] else {
        return Err(corrupt(
            path,
            header_start,
            format!("shape {:?} is not 2-D", header.shape),
        ));
    };
    let data_bytes = &bytes[header_end..];
    let expected = rows
        .checked_mul(cols)
        .and_then(|n| n.checked_mul(8))
        .ok_or_else(|| corrupt(path, header_start, "shape too large"))?;
    if data_bytes.len() != expected {
        return Err(corrupt(
            path,
            header_end,
            format!(
                "shape ({rows}, {cols}) needs {expected} data bytes, file has {} (truncated or padded)",
                data_bytes.len()
            ),
        ));
    }
    let data = data_bytes
        .chunks_exact(8)
        .map(|c| {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            f64::from_le_bytes(b)
        })
        .collect();
    Ok(Array2 { rows, cols, data })
}

struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

/// Parses the Python dict literal of a `.npy` header (the three keys NumPy always writes).
fn parse_header(text: &str) -> Result<Header, String> {
    let text = text.trim();
    let inner = text
        .strip_prefix('{')
        .and_then(|t| t.strip_suffix('}'))
        .ok_or("header is not a dict literal")?;
    let value_of = |key: &str| -> Result<&str, String> {
        let pattern = format!("'{key}':");
        let start = inner
            .find(&pattern)
            .ok_or(format!("header has no `{key}`"))?;
        Ok(inner[start + pattern.len()..].trim_start())
    };
    let descr_raw = value_of("descr")?;
    let descr = descr_raw
        .strip_prefix('\'')
        .and_then(|t| t.split('\'').next())
        .ok_or("`descr` is not a string")?
        .to_string();
    let fortran_raw = value_of("fortran_order")?;
    let fortran_order = if fortran_raw.starts_with("False") {
        false
    } else if fortran_raw.starts_with("True") {
        true
    } else {
        return Err("`fortran_order` is neither True nor False".into());
    };
    let shape_raw = value_of("shape")?;
    let shape_body = shape_raw
        .strip_prefix('(')
        .and_then(|t| t.split(')').next())
        .ok_or("`shape` is not a tuple")?;
    let shape = shape_body
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| format!("shape entry `{s}` is not a size"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Header {
        descr,
        fortran_order,
        shape,
    })
}

/// Encodes a row-major float64 array as `.npy` version 1.0.
pub fn encode_f64_2d(rows: usize, cols: usize, data: &[f64]) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Pad so that magic + version + length + header (with its '\n') is a multiple of 64.
    let unpadded = MAGIC.len() + 2 + 2 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 8);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

pub fn write_f64_2d(path: &Path, rows: usize, cols: usize, data: &[f64]) -> Result<(), SceneError> {
    if rows * cols != data.len() {
        return Err(SceneError::invalid(
            path,
            format!("{} values do not fill a ({rows}, {cols}) array", data.len()),
        ));
    }
    Ok(fsutil::write_atomic(
        path,
        &encode_f64_2d(rows, cols, data),
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_header(header: &str, data: &[u8]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(data);
        out
    }

    #[test]
    fn round_trip_and_header_alignment() {
        let data: Vec<f64> = (0..34).map(|i| i as f64 * 0.5 - 3.0).collect();
        let bytes = encode_f64_2d(2, 17, &data);
        let data_start = bytes.len() - 34 * 8;
        assert_eq!(data_start % 64, 0);
        let a = parse_f64_2d(Path::new("x.npy"), &bytes).unwrap();
        assert_eq!((a.rows, a.cols), (2, 17));
        assert_eq!(a.data, data);
        assert_eq!(a.row(1)[0], data[17]);
    }

    #[test]
    fn reads_numpy_version_2_headers() {
        let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2), }\n";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[2, 0]);
        bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(&1.5f64.to_le_bytes());
        bytes.extend_from_slice(&(-2.0f64).to_le_bytes());
        let a = parse_f64_2d(Path::new("v2.npy"), &bytes).unwrap();
        assert_eq!(a.data, vec![1.5, -2.0]);
    }

    #[test]
    fn rejects_wrong_dtype_order_shape_and_truncation() {
        let p = Path::new("poses_bounds.npy");
        let eight = [0u8; 8];
        let cases = [
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2), }",
                &eight[..],
                "<f4",
            ),
            (
                "{'descr': '>f8', 'fortran_order': False, 'shape': (1, 1), }",
                &eight[..],
                ">f8",
            ),
            (
                "{'descr': '<f8', 'fortran_order': True, 'shape': (1, 1), }",
                &eight[..],
                "Fortran",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (8,), }",
                &[0u8; 64][..],
                "not 2-D",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2), }",
                &eight[..],
                "truncated",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999, 99999999999), }",
                &eight[..],
                "too large",
            ),
        ];
        for (header, data, needle) in cases {
            let err = parse_f64_2d(p, &with_header(header, data))
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("poses_bounds.npy") && err.contains(needle),
                "{err}"
            );
        }
        let err = parse_f64_2d(p, b"PK\x03\x04 not numpy")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bad magic"), "{err}");
    }

    #[test]
    fn fuzzed_npy_never_panics() {
        use proptest::prelude::*;
        let valid = encode_f64_2d(3, 17, &[0.5; 51]);
        let mut tried = 0usize;
        for len in 0..valid.len() {
            assert!(parse_f64_2d(Path::new("t.npy"), &valid[..len]).is_err());
            tried += 1;
        }
        let count = std::cell::Cell::new(0usize);
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 3000,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        let strategy = (
            proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
            proptest::collection::vec(any::<u8>(), 0..200),
            any::<bool>(),
        );
        runner
            .run(&strategy, |(edits, random, use_random)| {
                let mut bytes = if use_random {
                    let mut b = MAGIC.to_vec();
                    b.extend_from_slice(&random);
                    b
                } else {
                    valid.clone()
                };
                for (at, value) in edits {
                    let i = at.index(bytes.len());
                    bytes[i] = value;
                }
                let _ = parse_f64_2d(Path::new("t.npy"), &bytes);
                count.set(count.get() + 1);
                Ok(())
            })
            .unwrap();
        println!(
            "fuzz: {} npy inputs tried ({tried} truncations)",
            tried + count.get()
        );
    }
}
