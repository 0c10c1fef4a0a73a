//! antimatter15's `.splat` (the layout of his WebGL viewer, read by SuperSplat, Spark, gsplat's
//! exporter and most web viewers): 32 bytes a splat, no header, little-endian —
//! position 3 × f32, scale 3 × f32 (linear: exp of the log-scale), colour RGBA u8 (0.5 + C0 · dc,
//! sigmoid of the opacity logit), rotation 4 × u8 (the unit quaternion w, x, y, z as q · 128 + 128).
//! View-dependent colour (SH rest) has no place in it and is dropped.
//!
//! Splats are written largest-and-most-opaque first (volume · opacity, descending), as the
//! reference converter does, so a viewer that streams the file draws the splats that matter first.

use std::path::Path;

use super::super::splats::{Group, SplatInit, Splats, logit, sigmoid};
use super::{ExportError, SH_C0, to_u8, unit_quat};

pub const BYTES_PER_SPLAT: usize = 32;

/// The write order: volume · opacity descending (NaN last, ties by index).
fn order(splats: &Splats) -> Vec<usize> {
    let key = |i: usize| {
        let s = splats.get(Group::LogScales, i);
        let k = (s[0] + s[1] + s[2]).exp() * sigmoid(splats.group(Group::OpacityLogits)[i]);
        if k.is_nan() { f32::NEG_INFINITY } else { k }
    };
    let keys: Vec<f32> = (0..splats.len()).map(key).collect();
    let mut idx: Vec<usize> = (0..splats.len()).collect();
    idx.sort_by(|&a, &b| keys[b].total_cmp(&keys[a]));
    idx
}

/// Encodes every splat, sorted as above.
pub fn to_bytes(splats: &Splats) -> Vec<u8> {
    let mut out = Vec::with_capacity(splats.len() * BYTES_PER_SPLAT);
    for i in order(splats) {
        for v in splats.get(Group::Means, i) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in splats.get(Group::LogScales, i) {
            out.extend_from_slice(&v.exp().to_le_bytes());
        }
        for c in splats.get(Group::ShDc, i) {
            out.push(to_u8((0.5 + SH_C0 * c) * 255.0));
        }
        out.push(to_u8(
            sigmoid(splats.group(Group::OpacityLogits)[i]) * 255.0,
        ));
        for q in unit_quat(splats.get(Group::Quats, i)) {
            out.push(to_u8(q * 128.0 + 128.0));
        }
    }
    out
}

/// Decodes a `.splat` (the inverse of `to_bytes`, up to its quantisation); its size must be a
/// whole, non-zero number of 32-byte records, so a truncated file is refused.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Splats, ExportError> {
    let bad = |problem: String| ExportError::Malformed {
        path: path.to_path_buf(),
        format: ".splat",
        problem,
    };
    if bytes.is_empty() || !bytes.len().is_multiple_of(BYTES_PER_SPLAT) {
        return Err(bad(format!(
            "{} bytes is not a whole number of {BYTES_PER_SPLAT}-byte splats (truncated?)",
            bytes.len()
        )));
    }
    let f = |r: &[u8], o: usize| f32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]);
    let mut splats = Splats::default();
    for r in bytes.chunks_exact(BYTES_PER_SPLAT) {
        let mut sh = [[0.0f32; 3]; super::super::sh::MAX_COEFFS];
        for (c, v) in sh[0].iter_mut().enumerate() {
            *v = (r[24 + c] as f32 / 255.0 - 0.5) / SH_C0;
        }
        let q = |k: usize| (r[28 + k] as f32 - 128.0) / 128.0;
        splats.push(&SplatInit {
            mean: [f(r, 0), f(r, 4), f(r, 8)],
            log_scale: [f(r, 12).ln(), f(r, 16).ln(), f(r, 20).ln()],
            quat: [q(0), q(1), q(2), q(3)],
            opacity_logit: logit(r[27] as f32 / 255.0),
            sh,
        });
    }
    Ok(splats)
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{quat_distance, random_splats};
    use super::*;

    #[test]
    fn round_trip_within_the_byte_quantisation_and_sorted_by_size_times_opacity() {
        let s = random_splats(200, 4);
        let bytes = to_bytes(&s);
        assert_eq!(bytes.len(), 200 * BYTES_PER_SPLAT);
        let back = from_bytes(&bytes, Path::new("t.splat")).unwrap();
        let ord = order(&s);
        let mut last = f32::INFINITY;
        for (j, &i) in ord.iter().enumerate() {
            // Positions and log-scales are exact f32 (scales through exp/ln).
            assert_eq!(back.get(Group::Means, j), s.get(Group::Means, i));
            for k in 0..3 {
                let d = back.get(Group::LogScales, j)[k] - s.get(Group::LogScales, i)[k];
                assert!(d.abs() < 1e-4, "log-scale {d}");
                let c = |x: &Splats, n| (0.5 + SH_C0 * x.get(Group::ShDc, n)[k]).clamp(0.0, 1.0);
                assert!((c(&back, j) - c(&s, i)).abs() <= 0.5 / 255.0 + 1e-5);
            }
            let a = |x: &Splats, n| sigmoid(x.group(Group::OpacityLogits)[n]);
            assert!((a(&back, j) - a(&s, i)).abs() <= 0.5 / 255.0 + 1e-4);
            assert!(quat_distance(back.get(Group::Quats, j), s.get(Group::Quats, i)) < 1e-3);
            // Positions are exact, so record j holds splat i: check the order by i's own values.
            let sc = s.get(Group::LogScales, i);
            let key = (sc[0] + sc[1] + sc[2]).exp() * a(&s, i);
            assert!(key <= last, "not sorted descending");
            last = key;
        }
    }

    #[test]
    fn truncated_or_empty_files_are_refused_by_name() {
        let bytes = to_bytes(&random_splats(3, 5));
        for cut in [&bytes[..bytes.len() - 5], &[][..]] {
            let err = from_bytes(cut, Path::new("cut.splat"))
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("cut.splat") && err.contains("32-byte"),
                "{err}"
            );
        }
    }
}
