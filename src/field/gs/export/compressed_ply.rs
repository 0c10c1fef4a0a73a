//! PlayCanvas's compressed PLY (SuperSplat's `.compressed.ply`): splats in Morton (Z-curve)
//! order, grouped 256 to a chunk; `element chunk` holds each chunk's min/max of position, log-scale
//! and colour (18 floats), `element vertex` four u32 per splat quantised within its chunk's
//! bounds — position and scale 11/10/11 bits, rotation "smallest three" (2-bit index, 3 × 10 bits),
//! colour RGBA 8 bits each (alpha the sigmoid, absolute) — and the optional `element sh` the SH
//! rest as u8 (f_rest order, v / 8 + 0.5 over 256 steps). This follows splat-transform's writer
//! (`write-compressed-ply.ts`, `compressed-chunk.ts`), whose reader is the one the tests use.
//!
//! The Morton order is what makes the per-chunk bounds tight: 256 neighbours share a small box,
//! so 11 bits across it are far finer than 11 bits across the scene.

use super::super::sh;
use super::super::splats::{Group, Splats, sigmoid};
use super::{SH_C0, unit_quat};

pub const CHUNK: usize = 256;

const CHUNK_PROPS: [&str; 18] = [
    "min_x",
    "min_y",
    "min_z",
    "max_x",
    "max_y",
    "max_z",
    "min_scale_x",
    "min_scale_y",
    "min_scale_z",
    "max_scale_x",
    "max_scale_y",
    "max_scale_z",
    "min_r",
    "min_g",
    "min_b",
    "max_r",
    "max_g",
    "max_b",
];
const VERTEX_PROPS: [&str; 4] = [
    "packed_position",
    "packed_rotation",
    "packed_scale",
    "packed_color",
];

/// Spreads the low 10 bits of `v` three apart (the Morton interleave).
fn part1by2(v: u32) -> u32 {
    let mut v = v & 0x3ff;
    v = (v ^ (v << 16)) & 0xff00_00ff;
    v = (v ^ (v << 8)) & 0x0300_f00f;
    v = (v ^ (v << 4)) & 0x030c_30c3;
    (v ^ (v << 2)) & 0x0924_9249
}

/// Splat indices in Morton order of their positions over the model's bounding box (10 bits an
/// axis; non-finite positions sort first, to code 0).
fn morton_order(splats: &Splats) -> Vec<usize> {
    let n = splats.len();
    let means = splats.group(Group::Means);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in means.chunks_exact(3) {
        for k in 0..3 {
            if p[k].is_finite() {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    let cell = |k: usize, v: f32| -> u32 {
        let len = hi[k] - lo[k];
        // A flat or empty (NaN/inf) extent puts every splat in cell 0 on that axis.
        if len.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || !v.is_finite() {
            return 0;
        }
        ((v - lo[k]) * 1024.0 / len).clamp(0.0, 1023.0) as u32
    };
    let codes: Vec<u32> = means
        .chunks_exact(3)
        .map(|p| {
            (part1by2(cell(2, p[2])) << 2)
                | (part1by2(cell(1, p[1])) << 1)
                | part1by2(cell(0, p[0]))
        })
        .collect();
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by_key(|&i| codes[i]);
    idx
}

/// `v` rounded onto `bits` bits of [0, 1].
fn unorm(v: f32, bits: u32) -> u32 {
    let t = ((1u32 << bits) - 1) as f32;
    (v * t + 0.5).floor().clamp(0.0, t) as u32
}

/// `x` as a fraction of [min, max] (0 for a flat range), as the reference `normalize`.
fn normalize(x: f32, min: f32, max: f32) -> f32 {
    if x <= min {
        0.0
    } else if x >= max {
        1.0
    } else if max - min < 1e-5 {
        0.0
    } else {
        (x - min) / (max - min)
    }
}

fn pack_11_10_11(v: [f32; 3]) -> u32 {
    (unorm(v[0], 11) << 21) | (unorm(v[1], 10) << 11) | unorm(v[2], 11)
}

/// Smallest three over (w, x, y, z) — the file's rot_0..3 order — with 10 bits each.
fn pack_rotation(q: &[f32]) -> u32 {
    let mut a = unit_quat(q);
    let largest = (1..4).fold(
        0,
        |best, i| if a[i].abs() > a[best].abs() { i } else { best },
    );
    if a[largest] < 0.0 {
        a.iter_mut().for_each(|v| *v = -*v);
    }
    let mut packed = largest as u32;
    for (i, v) in a.iter().enumerate() {
        if i != largest {
            packed = (packed << 10) | unorm(v * std::f32::consts::FRAC_1_SQRT_2 + 0.5, 10);
        }
    }
    packed
}

/// Per-axis (min, max) of `values(i)` over the splats `members`, clamped to `limit`.
fn bounds(
    members: &[usize],
    limit: f32,
    values: impl Fn(usize) -> [f32; 3],
) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for &i in members {
        let v = values(i);
        for k in 0..3 {
            // NaN never wins a min/max here, so one broken splat cannot poison its chunk.
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    for k in 0..3 {
        lo[k] = lo[k].clamp(-limit, limit);
        hi[k] = hi[k].clamp(-limit, limit);
    }
    (lo, hi)
}

/// Encodes the splats, carrying SH up to `sh_degree`.
pub fn to_bytes(splats: &Splats, sh_degree: u32) -> Vec<u8> {
    let n = splats.len();
    let degree = sh_degree.min(sh::MAX_DEGREE);
    let per_channel = (degree as usize + 1).pow(2) - 1;
    let chunks = n.div_ceil(CHUNK);
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by homer\nelement chunk {chunks}\n"
    );
    for p in CHUNK_PROPS {
        header.push_str(&format!("property float {p}\n"));
    }
    header.push_str(&format!("element vertex {n}\n"));
    for p in VERTEX_PROPS {
        header.push_str(&format!("property uint {p}\n"));
    }
    if per_channel > 0 {
        header.push_str(&format!("element sh {n}\n"));
        for k in 0..per_channel * 3 {
            header.push_str(&format!("property uchar f_rest_{k}\n"));
        }
    }
    header.push_str("end_header\n");

    let order = morton_order(splats);
    let colour = |i: usize| {
        let c = splats.get(Group::ShDc, i);
        [0.5 + SH_C0 * c[0], 0.5 + SH_C0 * c[1], 0.5 + SH_C0 * c[2]]
    };
    let mean = |i: usize| {
        let m = splats.get(Group::Means, i);
        [m[0], m[1], m[2]]
    };
    let scale = |i: usize| {
        let s = splats.get(Group::LogScales, i);
        [s[0], s[1], s[2]]
    };
    let mut chunk_data = Vec::with_capacity(chunks * 18 * 4);
    let mut vertex_data = Vec::with_capacity(n * 16);
    let mut sh_data = Vec::with_capacity(n * per_channel * 3);
    for members in order.chunks(CHUNK) {
        let (plo, phi) = bounds(members, f32::MAX, mean);
        // Scales are clamped as the reference does: a log-scale at ±inf would flatten the chunk.
        let (slo, shi) = bounds(members, 20.0, scale);
        let (clo, chi) = bounds(members, f32::MAX, colour);
        for v in plo
            .iter()
            .chain(&phi)
            .chain(&slo)
            .chain(&shi)
            .chain(&clo)
            .chain(&chi)
        {
            chunk_data.extend_from_slice(&v.to_le_bytes());
        }
        for &i in members {
            let norm3 = |v: [f32; 3], lo: [f32; 3], hi: [f32; 3]| {
                [0, 1, 2].map(|k| normalize(v[k], lo[k], hi[k]))
            };
            let c = norm3(colour(i), clo, chi);
            let alpha = sigmoid(splats.group(Group::OpacityLogits)[i]);
            let packed_color = (unorm(c[0], 8) << 24)
                | (unorm(c[1], 8) << 16)
                | (unorm(c[2], 8) << 8)
                | unorm(alpha, 8);
            for word in [
                pack_11_10_11(norm3(mean(i), plo, phi)),
                pack_rotation(splats.get(Group::Quats, i)),
                pack_11_10_11(norm3(scale(i), slo, shi)),
                packed_color,
            ] {
                vertex_data.extend_from_slice(&word.to_le_bytes());
            }
            let rest = splats.get(Group::ShRest, i);
            // f_rest_k is channel-major: all of red's coefficients, then green's, then blue's.
            for ch in 0..3 {
                for k in 0..per_channel {
                    let v = (rest[k * 3 + ch] / 8.0 + 0.5) * 256.0;
                    sh_data.push(v.trunc().clamp(0.0, 255.0) as u8);
                }
            }
        }
    }
    let mut out = header.into_bytes();
    out.extend_from_slice(&chunk_data);
    out.extend_from_slice(&vertex_data);
    out.extend_from_slice(&sh_data);
    out
}

#[cfg(test)]
pub(crate) mod decode {
    //! A decoder after splat-transform's `decompress-ply.ts`, for the round-trip tests only.
    use super::*;

    pub struct Decoded {
        pub means: Vec<[f32; 3]>,
        pub log_scales: Vec<[f32; 3]>,
        pub colours: Vec<[f32; 3]>,
        pub alphas: Vec<f32>,
        pub quats: Vec<[f32; 4]>,
        pub sh: Vec<Vec<f32>>,
    }

    pub fn decode(bytes: &[u8]) -> Decoded {
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let text = std::str::from_utf8(&bytes[..end]).unwrap();
        let count = |name: &str| -> usize {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("element {name} ")))
                .map_or(0, |v| v.parse().unwrap())
        };
        let (chunks, n) = (count("chunk"), count("vertex"));
        let sh_n = text.matches("property uchar f_rest_").count();
        let f = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let u = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let un = |v: u32, bits: u32| (v & ((1 << bits) - 1)) as f32 / ((1 << bits) - 1) as f32;
        let lerp = |a: f32, b: f32, t: f32| a * (1.0 - t) + b * t;
        let vstart = end + chunks * 72;
        let shstart = vstart + n * 16;
        let mut d = Decoded {
            means: vec![],
            log_scales: vec![],
            colours: vec![],
            alphas: vec![],
            quats: vec![],
            sh: vec![],
        };
        for i in 0..n {
            let c = end + (i / CHUNK) * 72;
            let ch = |k: usize| f(c + k * 4);
            let w = |k: usize| u(vstart + i * 16 + k * 4);
            let three = |v: u32, base: usize| {
                let t = [un(v >> 21, 11), un(v >> 11, 10), un(v, 11)];
                [0, 1, 2].map(|k| lerp(ch(base + k), ch(base + 3 + k), t[k]))
            };
            d.means.push(three(w(0), 0));
            d.log_scales.push(three(w(2), 6));
            let col = w(3);
            let t = [un(col >> 24, 8), un(col >> 16, 8), un(col >> 8, 8)];
            d.colours
                .push([0, 1, 2].map(|k| lerp(ch(12 + k), ch(15 + k), t[k])));
            d.alphas.push(un(col, 8));
            let r = w(1);
            let norm = 1.0 / std::f32::consts::FRAC_1_SQRT_2;
            let abc = [un(r >> 20, 10), un(r >> 10, 10), un(r, 10)].map(|v| (v - 0.5) * norm);
            let m = (1.0 - abc.iter().map(|v| v * v).sum::<f32>())
                .max(0.0)
                .sqrt();
            let mut q = [0.0; 4];
            let largest = (r >> 30) as usize;
            let mut it = abc.iter();
            for (k, v) in q.iter_mut().enumerate() {
                *v = if k == largest { m } else { *it.next().unwrap() };
            }
            d.quats.push(q);
            d.sh.push(
                (0..sh_n)
                    .map(|k| {
                        let b = bytes[shstart + i * sh_n + k];
                        let n = match b {
                            0 => 0.0,
                            255 => 1.0,
                            _ => (b as f32 + 0.5) / 256.0,
                        };
                        (n - 0.5) * 8.0
                    })
                    .collect(),
            );
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{quat_distance, random_splats};
    use super::*;

    #[test]
    fn header_declares_the_three_elements_splat_transform_detects() {
        let bytes = to_bytes(&random_splats(600, 11), 1);
        let text = String::from_utf8_lossy(&bytes[..2000]).to_string();
        assert!(
            text.contains("element chunk 3\n"),
            "600 splats are 3 chunks"
        );
        assert!(text.contains("element vertex 600\nproperty uint packed_position\n"));
        assert!(text.contains("element sh 600\n") && text.contains("property uchar f_rest_8\n"));
        assert!(!text.contains("f_rest_9"));
        let few = to_bytes(&random_splats(3, 1), 0);
        let none = String::from_utf8_lossy(&few[..few.len() - 3 * 16 - 72]).to_string();
        assert!(
            none.ends_with("end_header\n"),
            "header, 1 chunk, 3 vertices, no sh: {none}"
        );
        assert!(!none.contains("element sh"));
    }

    #[test]
    fn round_trip_within_the_chunk_quantisation() {
        let s = random_splats(700, 12);
        let bytes = to_bytes(&s, 3);
        let d = decode::decode(&bytes);
        let order = morton_order(&s);
        assert_eq!(d.means.len(), 700);
        let mut seen = vec![false; 700];
        for (j, &i) in order.iter().enumerate() {
            seen[i] = true;
            // Each chunk's box is at most the scene's (6 × 4 × 7): 11 bits over 6 is < 3e-3.
            for k in 0..3 {
                let step = [6.0 / 2047.0, 4.0 / 1023.0, 7.0 / 2047.0][k];
                assert!(
                    (d.means[j][k] - s.get(Group::Means, i)[k]).abs() <= step,
                    "pos"
                );
                assert!((d.log_scales[j][k] - s.get(Group::LogScales, i)[k]).abs() <= 5.0 / 1023.0);
                let c = 0.5 + SH_C0 * s.get(Group::ShDc, i)[k];
                assert!((d.colours[j][k] - c).abs() <= 1.0 / 255.0, "colour");
            }
            let a = sigmoid(s.group(Group::OpacityLogits)[i]);
            assert!((d.alphas[j] - a).abs() <= 0.5 / 255.0 + 1e-4);
            assert!(quat_distance(&d.quats[j], s.get(Group::Quats, i)) < 1e-3);
            let rest = s.get(Group::ShRest, i);
            for ch in 0..3 {
                for k in 0..15 {
                    let got = d.sh[j][ch * 15 + k];
                    assert!((got - rest[k * 3 + ch]).abs() <= 8.0 / 256.0 + 1e-5, "sh");
                }
            }
        }
        assert!(seen.iter().all(|v| *v), "every splat written once");
    }

    #[test]
    fn morton_order_keeps_chunks_small() {
        let s = random_splats(256 * 8, 13);
        let order = morton_order(&s);
        // Sorted chunks have boxes far below the scene's volume (an ideal split into 8 would be
        // 1/8 of it); unsorted random ones each span nearly all of it.
        let vol = |m: &[usize]| {
            let (lo, hi) = bounds(m, f32::MAX, |i| {
                let p = s.get(Group::Means, i);
                [p[0], p[1], p[2]]
            });
            (0..3).map(|k| hi[k] - lo[k]).product::<f32>()
        };
        let sorted: f32 = order.chunks(CHUNK).map(vol).sum();
        let plain: f32 = (0..s.len())
            .collect::<Vec<_>>()
            .chunks(CHUNK)
            .map(vol)
            .sum();
        assert!(sorted < plain / 3.0, "{sorted} vs {plain}");
    }
}
