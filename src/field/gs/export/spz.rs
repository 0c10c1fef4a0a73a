//! Niantic's `.spz`, written as version 3: one gzip stream holding a 16-byte header (magic
//! 0x5053474e "NGSP", version, point count, SH degree, fractional bits, flags, reserved) and then
//! the attributes one after another for all splats — positions (3 × 24-bit signed fixed point),
//! alphas (u8 sigmoid), colours (3 × u8, dc · 0.15 + 0.5), scales (3 × u8, (log + 10) · 16),
//! rotations (u32: the largest quaternion component's index in 2 bits and the other three as
//! sign + 9 bits, "smallest three") and SH rest (u8, coefficient-major with the channel inner,
//! 5 bits kept for band 1 and 4 for higher bands as Niantic's packer does).
//!
//! Version 3, not 4: version 4 moves to per-attribute zstd streams, which would add a zstd
//! encoder to the build for no gain a viewer sees; every current reader (Niantic's library,
//! splat-transform, Spark) still reads 3. The reader here takes versions 2 and 3, bounds every
//! allocation by the bytes actually decompressed, and refuses a truncated stream by name.
//!
//! Positions use 12 fractional bits (¼ mm at metre scale, Niantic's choice) unless the model
//! reaches past ±2048 units, where fewer bits keep the farthest splat representable instead of
//! wrapping it around; the header records the count, so any reader decodes it.

use std::io::{Read, Write};
use std::path::Path;

use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;

use super::super::sh;
use super::super::splats::{Group, SplatInit, Splats, logit, sigmoid};
use super::{ExportError, to_u8, unit_quat};

pub const MAGIC: u32 = 0x5053_474e;
pub const VERSION: u32 = 3;
const HEADER_BYTES: usize = 16;
/// The colour scale of Niantic's format (not SH_C0): dc · 0.15 + 0.5 fills a byte with headroom.
const COLOR_SCALE: f32 = 0.15;
const SQRT1_2: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// The 24-bit fixed point's largest magnitude.
const FIXED_MAX: f32 = ((1 << 23) - 1) as f32;

/// SH rest coefficients per channel for `degree`.
fn rest_per_channel(degree: u32) -> usize {
    ((degree as usize + 1).pow(2) - 1).min(sh::MAX_COEFFS - 1)
}

/// Fractional bits for the fixed-point positions: 12, or fewer when needed to fit `max_abs`.
fn fractional_bits(max_abs: f32) -> u8 {
    let mut bits = 12u8;
    while bits > 0 && max_abs * (1u32 << bits) as f32 > FIXED_MAX {
        bits -= 1;
    }
    bits
}

/// Niantic's SH quantiser: to 8 bits around 128, then to the centre of a `bucket`-wide bucket
/// (the dropped low bits compress away under gzip).
fn quantize_sh(x: f32, bucket: i32) -> u8 {
    let q = (x * 128.0).round() as i32 + 128;
    let q = (q + bucket / 2) / bucket * bucket;
    q.clamp(0, 255) as u8
}

/// The "smallest three" packing of a (w, x, y, z) quaternion, in the format's (x, y, z, w) order.
fn pack_rotation(q_wxyz: &[f32]) -> u32 {
    let u = unit_quat(q_wxyz);
    let q = [u[1], u[2], u[3], u[0]];
    let largest = (1..4).fold(
        0,
        |best, i| if q[i].abs() > q[best].abs() { i } else { best },
    );
    // −q is the same rotation: flip so the largest is positive and its sign need not be stored.
    let negate = q[largest] < 0.0;
    let mut comp = largest as u32;
    for (i, v) in q.iter().enumerate() {
        if i != largest {
            let negbit = ((*v < 0.0) ^ negate) as u32;
            let mag = ((511.0 * (v.abs() / SQRT1_2) + 0.5) as u32).min(511);
            comp = (comp << 10) | (negbit << 9) | mag;
        }
    }
    comp
}

/// The inverse of `pack_rotation`, as (w, x, y, z).
fn unpack_rotation(mut comp: u32) -> [f32; 4] {
    let largest = (comp >> 30) as usize;
    let mut q = [0.0f32; 4];
    let mut sum = 0.0;
    for i in (0..4).rev() {
        if i != largest {
            let mag = (comp & 511) as f32 / 511.0 * SQRT1_2;
            let neg = (comp >> 9) & 1 == 1;
            comp >>= 10;
            q[i] = if neg { -mag } else { mag };
            sum += mag * mag;
        }
    }
    q[largest] = (1.0 - sum).max(0.0).sqrt();
    [q[3], q[0], q[1], q[2]]
}

/// Encodes the splats, carrying SH up to `sh_degree` (at most 3, homer's most).
pub fn to_bytes(splats: &Splats, sh_degree: u32) -> Vec<u8> {
    let n = splats.len();
    let degree = sh_degree.min(sh::MAX_DEGREE);
    let per_channel = rest_per_channel(degree);
    let max_abs = splats
        .group(Group::Means)
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f32, |m, v| m.max(v.abs()));
    let bits = fractional_bits(max_abs);
    let unit = (1u32 << bits) as f32;

    let mut raw = Vec::with_capacity(HEADER_BYTES + n * (9 + 1 + 3 + 3 + 4 + per_channel * 3));
    raw.extend_from_slice(&MAGIC.to_le_bytes());
    raw.extend_from_slice(&VERSION.to_le_bytes());
    raw.extend_from_slice(&(n as u32).to_le_bytes());
    raw.extend_from_slice(&[degree as u8, bits, 0, 0]);
    for v in splats.group(Group::Means) {
        let fixed = (v * unit).round().clamp(-FIXED_MAX, FIXED_MAX) as i32;
        raw.extend_from_slice(&fixed.to_le_bytes()[..3]);
    }
    for a in splats.group(Group::OpacityLogits) {
        raw.push(to_u8(sigmoid(*a) * 255.0));
    }
    for c in splats.group(Group::ShDc) {
        raw.push(to_u8(c * (COLOR_SCALE * 255.0) + 0.5 * 255.0));
    }
    for s in splats.group(Group::LogScales) {
        raw.push(to_u8((s + 10.0) * 16.0));
    }
    for i in 0..n {
        raw.extend_from_slice(&pack_rotation(splats.get(Group::Quats, i)).to_le_bytes());
    }
    for i in 0..n {
        let rest = splats.get(Group::ShRest, i);
        // homer's ShRest is coefficient-major with the channel inner, the format's own order.
        for (j, v) in rest[..per_channel * 3].iter().enumerate() {
            let bucket = if j < 9 { 1 << (8 - 5) } else { 1 << (8 - 4) };
            raw.push(quantize_sh(*v, bucket));
        }
    }
    let mut gz = GzEncoder::new(Vec::with_capacity(raw.len() / 2), Compression::default());
    // Writing to a Vec cannot fail.
    gz.write_all(&raw).expect("gzip into memory");
    gz.finish().expect("gzip into memory")
}

/// Decodes a version 2 or 3 `.spz`; returns the splats and their SH degree.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<(Splats, u32), ExportError> {
    let bad = |problem: String| ExportError::Malformed {
        path: path.to_path_buf(),
        format: ".spz",
        problem,
    };
    if bytes.starts_with(b"NGSP") {
        return Err(bad(
            "version 4 (zstd streams) is not read by homer; versions 2 and 3 (gzip) are".into(),
        ));
    }
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Err(bad("no gzip header".into()));
    }
    let mut gz = GzDecoder::new(bytes);
    let mut header = [0u8; HEADER_BYTES];
    gz.read_exact(&mut header)
        .map_err(|e| bad(format!("cannot read the 16-byte header: {e}")))?;
    let word =
        |o: usize| u32::from_le_bytes([header[o], header[o + 1], header[o + 2], header[o + 3]]);
    if word(0) != MAGIC {
        return Err(bad(format!("magic {:#010x}, not NGSP", word(0))));
    }
    let version = word(4);
    if !(2..=3).contains(&version) {
        return Err(bad(format!("version {version} is not supported (2 or 3)")));
    }
    let n = word(8) as usize;
    let degree = header[12] as u32;
    if degree > sh::MAX_DEGREE {
        return Err(bad(format!(
            "SH degree {degree} is above homer's {}",
            sh::MAX_DEGREE
        )));
    }
    let bits = header[13];
    if bits > 23 {
        return Err(bad(format!(
            "{bits} fractional bits do not fit 24-bit positions"
        )));
    }
    let per_channel = rest_per_channel(degree);
    let rot_bytes = if version == 2 { 3 } else { 4 };
    let per_splat = 9 + 1 + 3 + 3 + rot_bytes + per_channel * 3;
    let need = n
        .checked_mul(per_splat)
        .ok_or_else(|| bad(format!("{n} splats overflow the address space")))?;
    // Read at most what the header claims, growing with the data actually there: a header
    // claiming 10^9 splats over a short stream allocates only the short stream.
    let mut body = Vec::new();
    gz.take(need as u64)
        .read_to_end(&mut body)
        .map_err(|e| bad(format!("corrupt gzip stream: {e}")))?;
    if body.len() < need {
        return Err(bad(format!(
            "{n} splats need {need} bytes after the header, the stream has {} (truncated?)",
            body.len()
        )));
    }
    let (pos, rest) = body.split_at(n * 9);
    let (alpha, rest) = rest.split_at(n);
    let (color, rest) = rest.split_at(n * 3);
    let (scale, rest) = rest.split_at(n * 3);
    let (rot, shs) = rest.split_at(n * rot_bytes);
    let unit = 1.0 / (1u32 << bits) as f32;
    let mut splats = Splats::default();
    for i in 0..n {
        let p = |k: usize| {
            let b = &pos[(i * 3 + k) * 3..];
            // Sign-extend the 24-bit value through the top byte of an i32.
            (i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8) as f32 * unit
        };
        let quat = if version == 2 {
            let c = |k: usize| rot[i * 3 + k] as f32 / 127.5 - 1.0;
            let (x, y, z) = (c(0), c(1), c(2));
            [(1.0 - x * x - y * y - z * z).max(0.0).sqrt(), x, y, z]
        } else {
            let b = &rot[i * 4..];
            unpack_rotation(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        let mut shc = [[0.0f32; 3]; sh::MAX_COEFFS];
        for ch in 0..3 {
            shc[0][ch] = (color[i * 3 + ch] as f32 / 255.0 - 0.5) / COLOR_SCALE;
        }
        for k in 0..per_channel {
            for ch in 0..3 {
                shc[k + 1][ch] = (shs[(i * per_channel + k) * 3 + ch] as f32 - 128.0) / 128.0;
            }
        }
        let s = |k: usize| scale[i * 3 + k] as f32 / 16.0 - 10.0;
        splats.push(&SplatInit {
            mean: [p(0), p(1), p(2)],
            log_scale: [s(0), s(1), s(2)],
            quat,
            opacity_logit: logit(alpha[i] as f32 / 255.0),
            sh: shc,
        });
    }
    Ok((splats, degree))
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{quat_distance, random_splats};
    use super::*;

    fn header_of(bytes: &[u8]) -> Vec<u8> {
        let mut raw = Vec::new();
        GzDecoder::new(bytes).read_to_end(&mut raw).unwrap();
        raw
    }

    #[test]
    fn header_is_niantics_version_3_layout() {
        let s = random_splats(10, 7);
        let bytes = to_bytes(&s, 3);
        assert_eq!(&bytes[..2], &[0x1f, 0x8b], "a gzip stream");
        let raw = header_of(&bytes);
        assert_eq!(&raw[..4], b"NGSP");
        assert_eq!(u32::from_le_bytes(raw[4..8].try_into().unwrap()), 3);
        assert_eq!(u32::from_le_bytes(raw[8..12].try_into().unwrap()), 10);
        assert_eq!((raw[12], raw[13]), (3, 12));
        assert_eq!(raw.len(), 16 + 10 * (9 + 1 + 3 + 3 + 4 + 45));
    }

    #[test]
    fn round_trip_within_each_fields_quantisation() {
        let s = random_splats(300, 8);
        for degree in [0, 1, 3] {
            let (back, d) = from_bytes(&to_bytes(&s, degree), Path::new("t.spz")).unwrap();
            assert_eq!((back.len(), d), (300, degree));
            for i in 0..300 {
                for k in 0..3 {
                    let dp = back.get(Group::Means, i)[k] - s.get(Group::Means, i)[k];
                    assert!(dp.abs() <= 0.5 / 4096.0 + 1e-6, "position {dp}");
                    let ds = back.get(Group::LogScales, i)[k] - s.get(Group::LogScales, i)[k];
                    assert!(ds.abs() <= 0.5 / 16.0 + 1e-5, "log-scale {ds}");
                    let c = |x: &Splats| 0.15 * x.get(Group::ShDc, i)[k] + 0.5;
                    assert!((c(&back) - c(&s)).abs() <= 0.5 / 255.0 + 1e-5);
                }
                let a = |x: &Splats| sigmoid(x.group(Group::OpacityLogits)[i]);
                assert!((a(&back) - a(&s)).abs() <= 0.5 / 255.0 + 1e-4);
                // Nine bits a component: within about 1/700 in the dot product.
                assert!(quat_distance(back.get(Group::Quats, i), s.get(Group::Quats, i)) < 2e-4);
                let rest = back.get(Group::ShRest, i);
                let orig = s.get(Group::ShRest, i);
                let used = rest_per_channel(degree) * 3;
                for j in 0..Group::ShRest.stride() {
                    let tol = if j < 9 { 4.5 / 128.0 } else { 8.5 / 128.0 };
                    if j < used {
                        assert!((rest[j] - orig[j]).abs() <= tol, "sh {j}");
                    } else {
                        assert_eq!(rest[j], 0.0, "bands above the degree are dropped");
                    }
                }
            }
        }
    }

    #[test]
    fn far_splats_lower_the_fractional_bits_instead_of_wrapping() {
        let mut s = random_splats(4, 9);
        s.get_mut(Group::Means, 2)[0] = -5000.0;
        let raw = header_of(&to_bytes(&s, 0));
        assert_eq!(
            raw[13], 10,
            "5000 · 2^10 fits 24 bits, 5000 · 2^11 does not"
        );
        let (back, _) = from_bytes(&to_bytes(&s, 0), Path::new("far.spz")).unwrap();
        assert!((back.get(Group::Means, 2)[0] + 5000.0).abs() < 1e-3);
    }

    #[test]
    fn rotation_packing_matches_the_reference_bit_layout() {
        // The identity (w = 1) is index 3 in (x, y, z, w) with the other three zero.
        assert_eq!(pack_rotation(&[1.0, 0.0, 0.0, 0.0]), 3 << 30);
        // A negative largest component is flipped (its sign is not stored): −identity keeps
        // index 3 and decodes to the identity.
        let neg = pack_rotation(&[-1.0, 0.0, 0.0, 0.0]);
        assert_eq!((neg >> 30, neg & 511), (3, 0));
        assert!(quat_distance(&unpack_rotation(neg), &[1.0, 0.0, 0.0, 0.0]) < 1e-6);
        let q = unpack_rotation(pack_rotation(&[0.5, -0.5, 0.5, 0.5]));
        assert!(quat_distance(&q, &[0.5, -0.5, 0.5, 0.5]) < 1e-5, "{q:?}");
    }

    #[test]
    fn bad_files_are_refused_by_name_without_trusting_the_count() {
        let p = Path::new("bad.spz");
        let good = to_bytes(&random_splats(50, 10), 1);
        let msg = |b: &[u8]| from_bytes(b, p).unwrap_err().to_string();
        let m = msg(&good[..good.len() / 2]);
        assert!(m.contains("bad.spz"), "{m}");
        let m = msg(b"NOPE at all");
        assert!(m.contains("bad.spz") && m.contains("gzip"), "{m}");
        // A wrong magic inside a valid gzip stream.
        let mut raw = header_of(&good);
        raw[0] = b'X';
        let mut gz = GzEncoder::new(Vec::new(), Compression::fast());
        gz.write_all(&raw).unwrap();
        let m = msg(&gz.finish().unwrap());
        assert!(m.contains("magic") && m.contains("bad.spz"), "{m}");
        // A header claiming 10^9 splats over a short stream: refused, no 40 GB allocation.
        let mut raw = header_of(&good);
        raw[8..12].copy_from_slice(&1_000_000_000u32.to_le_bytes());
        let mut gz = GzEncoder::new(Vec::new(), Compression::fast());
        gz.write_all(&raw).unwrap();
        let m = msg(&gz.finish().unwrap());
        assert!(m.contains("truncated") && m.contains("1000000000"), "{m}");
    }
}
