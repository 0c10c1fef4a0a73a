//! Multiresolution hash encoding (instant-ngp), the CPU kernels.
//!
//! Each level l is a grid of resolution `scale_l + 1` over the unit cube, with
//! `scale_l = N_min · b^l − 1` and `b = exp((ln N_max − ln N_min) / (L − 1))`, as tiny-cuda-nn's
//! `grid.h` computes it. A point `x ∈ [0, 1]³` maps to `p = scale_l · x + 0.5`; its feature at
//! that level is the trilinear interpolation of the `F` features stored at the 8 surrounding
//! grid vertices. A level whose `res³` fits in the table (`T = 2^log2_table` entries) is
//! stored densely (`x + y·res + z·res²`); the others use instant-ngp's spatial hash
//! `(x·1) ⊕ (y·2654435761) ⊕ (z·805459861) mod T`. Levels are concatenated in one flat
//! table, entry-major (`entry · F + feature`).
//!
//! The backward is a scatter-add of the output gradient into the table (the encoding is linear
//! in the table, so this is its exact gradient). Positions get no gradient: the sampler's
//! positions are constants of each step. Both kernels run in parallel with rayon: the forward
//! over points, the backward over levels, because each level owns a disjoint slice of the table
//! and so needs no atomics or per-thread copies of a table of tens of megabytes.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub const PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

/// The hyper-parameters of one hash grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    pub levels: usize,
    pub features: usize,
    pub log2_table: u32,
    pub base_res: u32,
    pub max_res: u32,
}

/// One level's place in the flat table.
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    pub scale: f32,
    /// Vertices per axis.
    pub res: u32,
    /// Entries (each `features` wide).
    pub size: usize,
    /// First entry of this level in the flat table.
    pub offset: usize,
    pub dense: bool,
}

/// A hash grid's level layout, computed once from its spec.
#[derive(Clone, Debug, PartialEq)]
pub struct GridLayout {
    pub spec: GridSpec,
    pub levels: Vec<Level>,
    /// Entries over all levels.
    pub entries: usize,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error("hash grid: {0}")]
    Invalid(String),
}

/// The largest grids [`GridLayout::new`] accepts (see there).
pub const MAX_LEVELS: usize = 64;
pub const MAX_FEATURES: usize = 64;
pub const MAX_RES: u32 = 1 << 20;

impl GridLayout {
    pub fn new(spec: &GridSpec) -> Result<Self, GridError> {
        let bad = |m: &str| Err(GridError::Invalid(m.to_string()));
        if spec.levels == 0 || spec.features == 0 {
            return bad("levels and features per level must be positive");
        }
        // Upper bounds far past any real grid (Instant-NGP uses 16 levels, 2 features, a few
        // thousand cells a side): a configuration read from a corrupt file must not allocate a
        // level table of billions of entries or overflow res³ below.
        if spec.levels > MAX_LEVELS || spec.features > MAX_FEATURES {
            return bad(&format!(
                "at most {MAX_LEVELS} levels and {MAX_FEATURES} features per level"
            ));
        }
        if spec.max_res > MAX_RES {
            return bad(&format!("resolutions above {MAX_RES} are not supported"));
        }
        if !(4..=24).contains(&spec.log2_table) {
            return bad("log2 table size must be between 4 and 24");
        }
        if spec.base_res < 2 || spec.max_res < spec.base_res {
            return bad("resolutions need 2 ≤ base ≤ max");
        }
        let t = 1usize << spec.log2_table;
        let growth = if spec.levels > 1 {
            ((spec.max_res as f64).ln() - (spec.base_res as f64).ln()) / (spec.levels - 1) as f64
        } else {
            0.0
        }
        .exp();
        let mut levels = Vec::with_capacity(spec.levels);
        let mut offset = 0usize;
        for l in 0..spec.levels {
            let scale = spec.base_res as f64 * growth.powi(l as i32) - 1.0;
            let res = scale.ceil() as u64 + 1;
            let dense = res.pow(3) <= t as u64;
            let size = if dense { res.pow(3) as usize } else { t };
            levels.push(Level {
                scale: scale as f32,
                res: res as u32,
                size,
                offset,
                dense,
            });
            offset += size;
        }
        Ok(Self {
            spec: spec.clone(),
            levels,
            entries: offset,
        })
    }

    /// Number of `f32` parameters of the table.
    pub fn params(&self) -> usize {
        self.entries * self.spec.features
    }

    /// Width of the encoding: levels × features.
    pub fn out_dim(&self) -> usize {
        self.spec.levels * self.spec.features
    }
}

impl Level {
    /// Entry index (within the level) of grid vertex `c`.
    #[inline]
    pub fn index(&self, c: [u32; 3]) -> usize {
        if self.dense {
            let r = self.res as usize;
            let [x, y, z] = c.map(|v| (v as usize).min(r - 1));
            x + y * r + z * r * r
        } else {
            let h = c[0].wrapping_mul(PRIMES[0])
                ^ c[1].wrapping_mul(PRIMES[1])
                ^ c[2].wrapping_mul(PRIMES[2]);
            // The table size is a power of two, so the modulo is a mask.
            (h as usize) & (self.size - 1)
        }
    }

    /// The 8 (entry, weight) pairs of the trilinear interpolation at unit-cube point `x`.
    #[inline]
    pub fn corners(&self, x: [f32; 3]) -> [(usize, f32); 8] {
        let mut base = [0u32; 3];
        let mut frac = [0f32; 3];
        for k in 0..3 {
            let p = x[k].clamp(0.0, 1.0) * self.scale + 0.5;
            let g = p.floor();
            base[k] = g as u32;
            frac[k] = p - g;
        }
        std::array::from_fn(|corner| {
            let mut c = base;
            let mut w = 1.0;
            for k in 0..3 {
                if corner >> k & 1 == 1 {
                    c[k] += 1;
                    w *= frac[k];
                } else {
                    w *= 1.0 - frac[k];
                }
            }
            (self.offset + self.index(c), w)
        })
    }
}

/// Points per rayon task: small enough to balance two or sixteen cores, large enough that task
/// overhead stays negligible next to 8 × levels table reads per point.
const CHUNK: usize = 512;

/// Encodes `positions` (`[N, 3]`, unit cube, clamped) into `[N, levels · features]`.
pub fn forward(layout: &GridLayout, table: &[f32], positions: &[f32]) -> Vec<f32> {
    let f = layout.spec.features;
    let dim = layout.out_dim();
    let n = positions.len() / 3;
    let mut out = vec![0.0f32; n * dim];
    out.par_chunks_mut(dim * CHUNK)
        .zip(positions.par_chunks(3 * CHUNK))
        .for_each(|(out, pos)| {
            for (o, x) in out.chunks_exact_mut(dim).zip(pos.chunks_exact(3)) {
                let x = [x[0], x[1], x[2]];
                for (l, level) in layout.levels.iter().enumerate() {
                    let o = &mut o[l * f..(l + 1) * f];
                    for (entry, w) in level.corners(x) {
                        let row = &table[entry * f..(entry + 1) * f];
                        for (a, b) in o.iter_mut().zip(row) {
                            *a += w * b;
                        }
                    }
                }
            }
        });
    out
}

/// The table gradient for output gradient `d_out` (`[N, levels · features]`).
pub fn backward(layout: &GridLayout, positions: &[f32], d_out: &[f32]) -> Vec<f32> {
    let f = layout.spec.features;
    let dim = layout.out_dim();
    let mut grad = vec![0.0f32; layout.params()];
    // Disjoint per-level slices of the gradient, so levels accumulate in parallel.
    let mut slices = Vec::with_capacity(layout.levels.len());
    let mut rest: &mut [f32] = &mut grad;
    for level in &layout.levels {
        let (head, tail) = rest.split_at_mut(level.size * f);
        slices.push(head);
        rest = tail;
    }
    slices
        .into_par_iter()
        .zip(layout.levels.par_iter().enumerate())
        .for_each(|(g, (l, level))| {
            for (x, d) in positions.chunks_exact(3).zip(d_out.chunks_exact(dim)) {
                let d = &d[l * f..(l + 1) * f];
                if d.iter().all(|&v| v == 0.0) {
                    continue;
                }
                for (entry, w) in level.corners([x[0], x[1], x[2]]) {
                    let row = &mut g[(entry - level.offset) * f..(entry - level.offset + 1) * f];
                    for (a, b) in row.iter_mut().zip(d) {
                        *a += w * b;
                    }
                }
            }
        });
    grad
}

/// The initial table: U(−1e−4, 1e−4), as instant-ngp.
pub fn init_table(layout: &GridLayout, rng: &mut impl rand::Rng) -> Vec<f32> {
    (0..layout.params())
        .map(|_| rng.random_range(-1e-4..1e-4))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn small_dense() -> GridLayout {
        // 3 levels at resolutions 4, 6, 9 (scale 3, 5, 8): 64 + 216 + 729 entries ≤ 1024.
        GridLayout::new(&GridSpec {
            levels: 3,
            features: 2,
            log2_table: 10,
            base_res: 4,
            max_res: 9,
        })
        .unwrap()
    }

    /// Trilinear interpolation on an explicit `[z][y][x][f]` array, written independently of
    /// the flat-table kernel (vertex lookup by nested indexing, clamp at the border).
    #[allow(clippy::needless_range_loop)] // the indices mirror the formula
    fn dense_reference(layout: &GridLayout, table: &[f32], x: [f32; 3]) -> Vec<f32> {
        let f = layout.spec.features;
        let mut out = Vec::new();
        for level in &layout.levels {
            let r = level.res as usize;
            let grid: Vec<Vec<Vec<&[f32]>>> = (0..r)
                .map(|z| {
                    (0..r)
                        .map(|y| {
                            (0..r)
                                .map(|xx| {
                                    let e = level.offset + xx + r * (y + r * z);
                                    &table[e * f..(e + 1) * f]
                                })
                                .collect()
                        })
                        .collect()
                })
                .collect();
            let p: Vec<f32> = x.iter().map(|&v| v * level.scale + 0.5).collect();
            let i0: Vec<usize> = p.iter().map(|v| v.floor() as usize).collect();
            let t: Vec<f32> = p.iter().zip(&i0).map(|(v, &i)| v - i as f32).collect();
            let at = |k: usize, d: usize| (i0[k] + d).min(r - 1);
            for feat in 0..f {
                let mut acc = 0.0;
                for dz in 0..2 {
                    for dy in 0..2 {
                        for dx in 0..2 {
                            let w = (if dx == 1 { t[0] } else { 1.0 - t[0] })
                                * (if dy == 1 { t[1] } else { 1.0 - t[1] })
                                * (if dz == 1 { t[2] } else { 1.0 - t[2] });
                            acc += w * grid[at(2, dz)][at(1, dy)][at(0, dx)][feat];
                        }
                    }
                }
                out.push(acc);
            }
        }
        out
    }

    #[test]
    fn layout_follows_instant_ngp() {
        // nerfacto's grid: 16 levels, 16 → 2048, T = 2^19.
        let l = GridLayout::new(&GridSpec {
            levels: 16,
            features: 2,
            log2_table: 19,
            base_res: 16,
            max_res: 2048,
        })
        .unwrap();
        assert_eq!(l.levels[0].res, 16);
        assert!(l.levels[0].dense && !l.levels[15].dense);
        assert!((l.levels[15].scale - 2047.0).abs() < 0.1);
        let dense = l.levels.iter().filter(|v| v.dense).count();
        // res 16, 22, 30, 42, 58 have res³ ≤ 2^19; the next, 81³, does not.
        assert_eq!(dense, 5);
        assert_eq!(l.levels[5].res, 81);
        assert_eq!(l.out_dim(), 32);
        assert!(
            GridLayout::new(&GridSpec {
                levels: 0,
                ..l.spec.clone()
            })
            .is_err()
        );
        // The hash itself: (1, 1, 1) → 1 ⊕ 2654435761 ⊕ 805459861, masked.
        let h = (1u32 ^ 2_654_435_761 ^ 805_459_861) as usize & ((1 << 19) - 1);
        assert_eq!(l.levels[15].index([1, 1, 1]), h);
    }

    #[test]
    fn forward_matches_a_dense_grid_reference() {
        let layout = small_dense();
        assert!(layout.levels.iter().all(|l| l.dense));
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let table: Vec<f32> = (0..layout.params())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut pts: Vec<[f32; 3]> = (0..200)
            .map(|_| std::array::from_fn(|_| rng.random_range(0.0..1.0)))
            .collect();
        pts.push([0.0, 0.0, 0.0]);
        pts.push([1.0, 1.0, 1.0]);
        let flat: Vec<f32> = pts.iter().flatten().copied().collect();
        let out = forward(&layout, &table, &flat);
        for (i, p) in pts.iter().enumerate() {
            let want = dense_reference(&layout, &table, *p);
            let got = &out[i * 6..(i + 1) * 6];
            for (a, b) in got.iter().zip(&want) {
                assert!((a - b).abs() < 1e-5, "point {p:?}: {got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn backward_matches_central_finite_differences() {
        // A hashed level too (T = 2^6 entries, res 9 → 729 > 64), so collisions are exercised.
        for spec in [
            small_dense().spec,
            GridSpec {
                levels: 2,
                features: 2,
                log2_table: 6,
                base_res: 3,
                max_res: 9,
            },
        ] {
            let layout = GridLayout::new(&spec).unwrap();
            let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
            let table: Vec<f32> = (0..layout.params())
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let pos: Vec<f32> = (0..40 * 3).map(|_| rng.random_range(0.0..1.0)).collect();
            let w: Vec<f32> = (0..40 * layout.out_dim())
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let loss = |t: &[f32]| -> f64 {
                forward(&layout, t, &pos)
                    .iter()
                    .zip(&w)
                    .map(|(a, b)| (a * b) as f64)
                    .sum()
            };
            let grad = backward(&layout, &pos, &w);
            let mut checked = 0;
            for i in (0..layout.params()).step_by(7) {
                let h = 1e-2;
                let mut tp = table.clone();
                tp[i] += h;
                let mut tm = table.clone();
                tm[i] -= h;
                let fd = (loss(&tp) - loss(&tm)) / (2.0 * h as f64);
                assert!(
                    (fd - grad[i] as f64).abs() < 1e-3 * (1.0 + fd.abs()),
                    "entry {i}: fd {fd} vs {}",
                    grad[i]
                );
                checked += (grad[i] != 0.0) as usize;
            }
            assert!(checked > 5, "some entries carry gradient");
        }
    }

    /// Fuzz regression (`scripts/fuzz.sh`, nerf-model): a NeRF file whose header claimed
    /// 2^32 levels made this allocate a 137 GB level table and abort.
    #[test]
    fn absurd_grids_are_refused_before_allocating() {
        let ok = GridSpec {
            levels: 2,
            features: 2,
            log2_table: 8,
            base_res: 4,
            max_res: 32,
        };
        assert!(GridLayout::new(&ok).is_ok());
        for spec in [
            GridSpec {
                levels: 1 << 32,
                ..ok.clone()
            },
            GridSpec {
                features: 1 << 40,
                ..ok.clone()
            },
            GridSpec {
                max_res: u32::MAX,
                ..ok.clone()
            },
        ] {
            let Err(err) = GridLayout::new(&spec) else {
                panic!("{spec:?} was accepted");
            };
            let err = err.to_string();
            assert!(err.contains("at most") || err.contains("above"), "{err}");
        }
    }
}
