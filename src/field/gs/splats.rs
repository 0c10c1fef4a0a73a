//! The splat set: every per-splat parameter kept as one flat `Vec<f32>` per parameter group
//! (means, log-scales, quaternions, opacity logits, SH DC, SH rest), so the optimiser,
//! densification and checkpoints treat all groups alike by (group, stride, index) instead of
//! knowing each field by name.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::sh;

/// The parameter groups, each with its own learning rate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Group {
    Means,
    LogScales,
    Quats,
    OpacityLogits,
    ShDc,
    ShRest,
}

impl Group {
    pub const ALL: [Group; 6] = [
        Group::Means,
        Group::LogScales,
        Group::Quats,
        Group::OpacityLogits,
        Group::ShDc,
        Group::ShRest,
    ];
    /// Floats per splat in this group.
    pub const fn stride(self) -> usize {
        match self {
            Group::Means | Group::LogScales | Group::ShDc => 3,
            Group::Quats => 4,
            Group::OpacityLogits => 1,
            // Coefficients 1..16 for each channel, stored coefficient-major: [(k − 1)·3 + channel].
            Group::ShRest => (sh::MAX_COEFFS - 1) * 3,
        }
    }
    pub const fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            Group::Means => "means",
            Group::LogScales => "scales",
            Group::Quats => "quats",
            Group::OpacityLogits => "opacities",
            Group::ShDc => "sh0",
            Group::ShRest => "shN",
        }
    }
}

/// One flat buffer per group; all hold the same number of splats.
pub type GroupData = [Vec<f32>; 6];

/// A set of 3D Gaussians. Quaternions are (w, x, y, z), not necessarily normalised.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Splats {
    pub data: GroupData,
}

/// Per-splat values of every group, for building splat sets one at a time.
#[derive(Clone, Debug, PartialEq)]
pub struct SplatInit {
    pub mean: [f32; 3],
    pub log_scale: [f32; 3],
    pub quat: [f32; 4],
    pub opacity_logit: f32,
    pub sh: [[f32; 3]; sh::MAX_COEFFS],
}

pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

pub fn logit(p: f32) -> f32 {
    let p = p.clamp(1e-6, 1.0 - 1e-6);
    (p / (1.0 - p)).ln()
}

impl Splats {
    pub fn len(&self) -> usize {
        self.data[0].len() / 3
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn group(&self, g: Group) -> &[f32] {
        &self.data[g.index()]
    }
    pub fn group_mut(&mut self, g: Group) -> &mut Vec<f32> {
        &mut self.data[g.index()]
    }
    /// The `stride` floats of splat `i` in group `g`.
    pub fn get(&self, g: Group, i: usize) -> &[f32] {
        let s = g.stride();
        &self.data[g.index()][i * s..(i + 1) * s]
    }
    pub fn get_mut(&mut self, g: Group, i: usize) -> &mut [f32] {
        let s = g.stride();
        &mut self.data[g.index()][i * s..(i + 1) * s]
    }

    pub fn push(&mut self, s: &SplatInit) {
        self.data[0].extend_from_slice(&s.mean);
        self.data[1].extend_from_slice(&s.log_scale);
        self.data[2].extend_from_slice(&s.quat);
        self.data[3].push(s.opacity_logit);
        self.data[4].extend_from_slice(&s.sh[0]);
        for k in 1..sh::MAX_COEFFS {
            self.data[5].extend_from_slice(&s.sh[k]);
        }
    }

    pub fn mean(&self, i: usize) -> [f32; 3] {
        let m = self.get(Group::Means, i);
        [m[0], m[1], m[2]]
    }
    pub fn opacity(&self, i: usize) -> f32 {
        sigmoid(self.data[Group::OpacityLogits.index()][i])
    }
    pub fn max_scale(&self, i: usize) -> f32 {
        let s = self.get(Group::LogScales, i);
        s[0].max(s[1]).max(s[2]).exp()
    }

    /// SH coefficient `k` (0..16) of splat `i`, RGB.
    pub fn sh_coeff(&self, i: usize, k: usize) -> [f32; 3] {
        let v = if k == 0 {
            self.get(Group::ShDc, i)
        } else {
            &self.get(Group::ShRest, i)[(k - 1) * 3..k * 3]
        };
        [v[0], v[1], v[2]]
    }

    /// Keeps the splats whose flag is true, in order.
    pub fn retain(&mut self, keep: &[bool]) {
        for g in Group::ALL {
            retain_strided(&mut self.data[g.index()], g.stride(), keep);
        }
    }

    /// Appends copies of the listed splats (their values then edited by the caller).
    pub fn append_copies(&mut self, indices: &[usize]) {
        for g in Group::ALL {
            append_strided(&mut self.data[g.index()], g.stride(), indices);
        }
    }

    /// True when every parameter is finite.
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// Keeps the rows (of `stride` floats) whose flag is set.
pub fn retain_strided(v: &mut Vec<f32>, stride: usize, keep: &[bool]) {
    let mut w = 0;
    for (i, &k) in keep.iter().enumerate() {
        if k {
            if w != i {
                v.copy_within(i * stride..(i + 1) * stride, w * stride);
            }
            w += 1;
        }
    }
    v.truncate(w * stride);
}

/// Appends copies of the listed rows.
pub fn append_strided(v: &mut Vec<f32>, stride: usize, indices: &[usize]) {
    v.reserve(indices.len() * stride);
    for &i in indices {
        v.extend_from_within(i * stride..(i + 1) * stride);
    }
}

/// Log of the mean distance to the 3 nearest neighbours of each point: gsplat's initial scale.
/// Exact for up to `EXACT_LIMIT` points; above that the neighbours are searched in a random
/// subset and the distance rescaled by the density ratio (∝ n^(1/3)), which keeps the
/// initialisation O(n·EXACT_LIMIT) instead of O(n²).
pub fn initial_log_scales(points: &[[f32; 3]], rng: &mut impl Rng) -> Vec<f32> {
    use rayon::prelude::*;
    const EXACT_LIMIT: usize = 8192;
    if points.len() < 2 {
        return vec![(0.01f32).ln(); points.len()];
    }
    let (refs, factor): (Vec<[f32; 3]>, f32) = if points.len() <= EXACT_LIMIT {
        (points.to_vec(), 1.0)
    } else {
        let refs = (0..EXACT_LIMIT)
            .map(|_| points[rng.random_range(0..points.len())])
            .collect();
        (refs, (EXACT_LIMIT as f32 / points.len() as f32).cbrt())
    };
    points
        .par_iter()
        .map(|p| {
            let mut best = [f32::INFINITY; 3];
            for q in &refs {
                let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                if d2 <= 1e-20 {
                    continue; // the point itself (or an exact duplicate)
                }
                if d2 < best[2] {
                    best[2] = d2;
                    best.sort_by(|a, b| a.total_cmp(b));
                }
            }
            let found: Vec<f32> = best
                .iter()
                .filter(|d| d.is_finite())
                .map(|d| d.sqrt())
                .collect();
            let mean = if found.is_empty() {
                0.01
            } else {
                found.iter().sum::<f32>() / found.len() as f32
            };
            (mean * factor).max(1e-7).ln()
        })
        .collect()
}

/// Splats at `points` with colours `colors` (RGB in [0, 1]), scales from neighbour distances,
/// identity rotations and opacity `initial_opacity` (gsplat's defaults: 0.1).
pub fn from_points(
    points: &[[f32; 3]],
    colors: &[[f32; 3]],
    initial_opacity: f32,
    rng: &mut impl Rng,
) -> Splats {
    let log_scales = initial_log_scales(points, rng);
    let mut splats = Splats::default();
    for (i, p) in points.iter().enumerate() {
        let mut sh_coeffs = [[0.0f32; 3]; sh::MAX_COEFFS];
        let c = colors.get(i).copied().unwrap_or([0.5; 3]);
        sh_coeffs[0] = [
            sh::rgb_to_dc(c[0]),
            sh::rgb_to_dc(c[1]),
            sh::rgb_to_dc(c[2]),
        ];
        splats.push(&SplatInit {
            mean: *p,
            log_scale: [log_scales[i]; 3],
            quat: [1.0, 0.0, 0.0, 0.0],
            opacity_logit: logit(initial_opacity),
            sh: sh_coeffs,
        });
    }
    splats
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn retain_and_append_keep_groups_aligned() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let pts: Vec<[f32; 3]> = (0..5).map(|i| [i as f32, 0.0, 0.0]).collect();
        let mut s = from_points(&pts, &[], 0.1, &mut rng);
        assert_eq!(s.len(), 5);
        s.retain(&[true, false, true, false, true]);
        assert_eq!(s.len(), 3);
        assert_eq!(s.mean(1), [2.0, 0.0, 0.0]);
        s.append_copies(&[2, 0]);
        assert_eq!(s.len(), 5);
        assert_eq!(s.mean(3), [4.0, 0.0, 0.0]);
        assert_eq!(s.mean(4), [0.0, 0.0, 0.0]);
        for g in Group::ALL {
            assert_eq!(s.group(g).len(), 5 * g.stride(), "{}", g.name());
        }
    }

    #[test]
    fn neighbour_scales_match_spacing() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
        // A regular grid with spacing 0.5: the three nearest neighbours of an inner point are 0.5 away.
        let mut pts = Vec::new();
        for x in 0..6 {
            for y in 0..6 {
                for z in 0..6 {
                    pts.push([x as f32 * 0.5, y as f32 * 0.5, z as f32 * 0.5]);
                }
            }
        }
        let s = initial_log_scales(&pts, &mut rng);
        for v in s {
            assert!((v.exp() - 0.5).abs() < 1e-4, "{}", v.exp());
        }
        assert!((sigmoid(logit(0.3)) - 0.3).abs() < 1e-6);
    }
}
