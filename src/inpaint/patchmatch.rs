//! The built-in inpainter: multi-scale exemplar completion (Wexler et al. 2007) with PatchMatch
//! nearest-neighbour fields (Barnes et al. 2009). Needs no weights.
//!
//! Why this method: diffusion only smears the border colours into a large hole, while copying
//! whole patches from the known part of the image reproduces texture. Each level of an image
//! pyramid alternates two steps — find, for every patch overlapping the hole, the most similar
//! fully known patch (PatchMatch: random init, propagation from scan neighbours, shrinking random
//! search), then set every hole pixel to the weighted vote of the patches covering it — and the
//! field found at one level seeds the next finer one, so large structures settle at coarse scale
//! and detail is added at fine scale. The work is confined to a crop around the hole (the hole's
//! bounding box widened by `context`), which keeps the cost proportional to the hole, not the
//! image, and prefers nearby texture.
//!
//! Guided by another fill ([`PatchMatchInpainter::inpaint_guided`], the `method_textured`
//! candidate), the completion starts from that fill at a finer level instead of a diffusion fill
//! at the coarsest, so the structure is the guide's and the texture the image's. Measured on the
//! box benchmark's dtu_scan24 fills it loses to MI-GAN alone (docs/BENCHMARKS.md): off.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg32;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::harmonic::{Cell, harmonic_fill};
use super::{InpaintError, Inpainter, check_sizes};
use crate::image::{Mask, RgbImage};

/// Parameters of the built-in inpainter (config `[inpaint.patchmatch]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PatchMatchConfig {
    /// Patch half-size: patches are (2r+1)² pixels.
    pub patch_radius: u32,
    /// Match/vote rounds at the coarsest level (interpolated linearly to `fine_em_iterations`).
    pub coarse_em_iterations: u32,
    /// Match/vote rounds at full resolution.
    pub fine_em_iterations: u32,
    /// PatchMatch passes (propagation + random search) per round.
    pub search_iterations: u32,
    /// The source region around the hole, as a multiple of the hole's bounding-box size.
    pub context: f64,
    /// Minimum source margin around the hole, in pixels.
    pub min_context_px: u32,
    pub seed: u64,
    /// With a guide fill (the `method_textured` candidate): the pyramid level the guide's
    /// colours start the completion at (0 = full resolution, each level halves it; coarser
    /// levels are skipped), so the guide sets the structure down to that scale and the copied
    /// patches the texture below it.
    pub guide_level: u32,
}

impl Default for PatchMatchConfig {
    fn default() -> Self {
        Self {
            patch_radius: 3,
            coarse_em_iterations: 6,
            fine_em_iterations: 2,
            search_iterations: 2,
            context: 1.0,
            min_context_px: 32,
            seed: 0,
            guide_level: 2,
        }
    }
}

/// Multi-scale PatchMatch completion; see the module header.
#[derive(Clone, Debug, Default)]
pub struct PatchMatchInpainter {
    pub config: PatchMatchConfig,
}

impl PatchMatchInpainter {
    pub fn new(config: PatchMatchConfig) -> Self {
        Self { config }
    }
}

impl Inpainter for PatchMatchInpainter {
    fn name(&self) -> &str {
        "patchmatch"
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        self.inpaint_from(image, mask, None)
    }
}

impl PatchMatchInpainter {
    /// [`Inpainter::inpaint`] copying only from `sources` where given: a patch that covers a pixel
    /// outside it is never copied (structure guidance keeps each side of an edge to its own side).
    pub fn inpaint_from(
        &self,
        image: &RgbImage,
        mask: &Mask,
        sources: Option<&Mask>,
    ) -> Result<RgbImage, InpaintError> {
        self.complete_crop(image, mask, sources, None)
    }

    /// Re-textures `guide`'s fill of `mask` with patches of `image`: the completion starts at
    /// level `guide_level` from the guide's colours (downsampled) instead of a diffusion fill,
    /// so the patches found match the guide's structure, and the finer levels copy real texture
    /// where a learned fill's is smooth or smeared.
    pub fn inpaint_guided(
        &self,
        image: &RgbImage,
        mask: &Mask,
        guide: &RgbImage,
    ) -> Result<RgbImage, InpaintError> {
        check_sizes(guide, mask)?;
        self.complete_crop(image, mask, None, Some(guide))
    }

    fn complete_crop(
        &self,
        image: &RgbImage,
        mask: &Mask,
        sources: Option<&Mask>,
        guide: Option<&RgbImage>,
    ) -> Result<RgbImage, InpaintError> {
        check_sizes(image, mask)?;
        if let Some(sources) = sources {
            check_sizes(image, sources)?;
        }
        let Some(bbox) = mask.bounding_box() else {
            return Ok(image.clone());
        };
        let (iw, ih) = (image.width() as usize, image.height() as usize);
        let side = bbox.width().max(bbox.height()) as f64;
        let margin = (self.config.context * side).max(self.config.min_context_px as f64) as usize;
        let x0 = (bbox.x0 as usize).saturating_sub(margin);
        let y0 = (bbox.y0 as usize).saturating_sub(margin);
        let x1 = (bbox.x1 as usize + margin).min(iw - 1);
        let y1 = (bbox.y1 as usize + margin).min(ih - 1);
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let crop_rgb = |img: &RgbImage| {
            let raw = img.as_raw();
            let mut rgb = Vec::with_capacity(3 * w * h);
            for y in y0..=y1 {
                rgb.extend_from_slice(&raw[3 * (y * iw + x0)..3 * (y * iw + x1 + 1)]);
            }
            rgb
        };

        let mut level = Level {
            w,
            h,
            rgb: crop_rgb(image),
            hole: Vec::with_capacity(w * h),
            blocked: Vec::with_capacity(w * h),
        };
        for y in y0..=y1 {
            for x in x0..=x1 {
                level.hole.push(mask.get(x as i64, y as i64));
                level
                    .blocked
                    .push(sources.is_some_and(|s| !s.get(x as i64, y as i64)));
            }
        }
        // The guide is known everywhere, so its pyramid is a plain average.
        let guide = guide.map(|g| Level {
            w,
            h,
            rgb: crop_rgb(g),
            hole: vec![false; w * h],
            blocked: vec![false; w * h],
        });
        let filled = complete(level, guide, &self.config);

        let mut out = image.clone();
        let out_raw: &mut [f32] = &mut out;
        for y in 0..h {
            for x in 0..w {
                if filled.hole[y * w + x] {
                    let (src, dst) = (3 * (y * w + x), 3 * ((y + y0) * iw + x + x0));
                    out_raw[dst..dst + 3].copy_from_slice(&filled.rgb[src..src + 3]);
                }
            }
        }
        Ok(out)
    }
}

/// Another inpainter's fill re-textured by PatchMatch ([`PatchMatchInpainter::inpaint_guided`]):
/// the `method_textured` candidate, for learned fills whose structure is plausible but whose
/// texture is smeared (windows, leaves), which a splat field then learns as a blur.
pub struct RetexturedInpainter {
    guide: std::sync::Arc<dyn Inpainter>,
    patchmatch: PatchMatchInpainter,
    name: String,
}

impl RetexturedInpainter {
    pub fn new(guide: std::sync::Arc<dyn Inpainter>, patchmatch: PatchMatchInpainter) -> Self {
        let name = format!("{} textured", guide.name());
        Self {
            guide,
            patchmatch,
            name,
        }
    }
}

impl Inpainter for RetexturedInpainter {
    fn name(&self) -> &str {
        &self.name
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        let guide = self.guide.inpaint(image, mask)?;
        self.patchmatch.inpaint_guided(image, mask, &guide)
    }
}

/// One pyramid level of the crop: RGB interleaved, which pixels are to be filled, and which
/// known pixels no copied patch may cover.
#[derive(Clone)]
struct Level {
    w: usize,
    h: usize,
    rgb: Vec<f32>,
    hole: Vec<bool>,
    blocked: Vec<bool>,
}

impl Level {
    /// Halves the resolution. A coarse pixel is a hole if any child is, so a coarse source patch
    /// never contains unknown colour; its colour averages the known children.
    fn downsample(&self) -> Level {
        let (w, h) = (self.w.div_ceil(2), self.h.div_ceil(2));
        let mut rgb = vec![0.0; 3 * w * h];
        let mut hole = vec![false; w * h];
        let mut blocked = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let (mut sum, mut n, mut any_hole) = ([0.0f32; 3], 0, false);
                for (cx, cy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (fx, fy) = (2 * x + cx, 2 * y + cy);
                    if fx >= self.w || fy >= self.h {
                        continue;
                    }
                    let i = fy * self.w + fx;
                    blocked[y * w + x] |= self.blocked[i];
                    if self.hole[i] {
                        any_hole = true;
                    } else {
                        n += 1;
                        for (c, s) in sum.iter_mut().enumerate() {
                            *s += self.rgb[3 * i + c];
                        }
                    }
                }
                let i = y * w + x;
                hole[i] = any_hole;
                if n > 0 {
                    for c in 0..3 {
                        rgb[3 * i + c] = sum[c] / n as f32;
                    }
                }
            }
        }
        Level {
            w,
            h,
            rgb,
            hole,
            blocked,
        }
    }

    fn hole_extent(&self) -> usize {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (i, _) in self.hole.iter().enumerate().filter(|(_, h)| **h) {
            let (x, y) = (i % self.w, i / self.w);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        if x0 == usize::MAX {
            0
        } else {
            (x1 - x0 + 1).max(y1 - y0 + 1)
        }
    }

    /// The hole's colours from `guide` (a level of the same size): the starting guess of a
    /// guided completion.
    fn take_hole_colours(&mut self, guide: &Level) {
        for (i, &h) in self.hole.iter().enumerate() {
            if h {
                self.rgb[3 * i..3 * i + 3].copy_from_slice(&guide.rgb[3 * i..3 * i + 3]);
            }
        }
    }

    /// Diffusion fill of the hole: the starting guess at the coarsest level.
    fn fill_harmonic(&mut self) {
        let mut values: Vec<[f32; 3]> = self
            .rgb
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let cells: Vec<Cell> = self
            .hole
            .iter()
            .map(|&h| if h { Cell::Solve } else { Cell::Known })
            .collect();
        harmonic_fill(&mut values, &cells, self.w, self.h);
        for (i, v) in values.iter().enumerate() {
            if self.hole[i] {
                self.rgb[3 * i..3 * i + 3].copy_from_slice(v);
            }
        }
    }
}

/// Which patch centres may be copied from (fully known, fully inside) and which must be matched
/// (inside, overlapping the hole).
struct Roles {
    valid_source: Vec<bool>,
    sources: Vec<u32>,
    targets: Vec<u32>,
    target_slot: Vec<u32>,
}

const NO_SLOT: u32 = u32::MAX;

impl Roles {
    fn of(level: &Level, r: usize) -> Roles {
        let (w, h) = (level.w, level.h);
        // Summed-area tables of hole and of unusable pixels: either count of any patch in O(1).
        let table = |of: &dyn Fn(usize) -> bool| {
            let mut sat = vec![0u32; (w + 1) * (h + 1)];
            for y in 0..h {
                let mut row = 0u32;
                for x in 0..w {
                    row += of(y * w + x) as u32;
                    sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
                }
            }
            sat
        };
        let sat = table(&|i| level.hole[i]);
        let unusable = table(&|i| level.hole[i] || level.blocked[i]);
        let mut roles = Roles {
            valid_source: vec![false; w * h],
            sources: Vec::new(),
            targets: Vec::new(),
            target_slot: vec![NO_SLOT; w * h],
        };
        if w < 2 * r + 1 || h < 2 * r + 1 {
            return roles;
        }
        for y in r..h - r {
            for x in r..w - r {
                let (xa, ya, xb, yb) = (x - r, y - r, x + r + 1, y + r + 1);
                let count = |sat: &[u32]| {
                    sat[yb * (w + 1) + xb] + sat[ya * (w + 1) + xa]
                        - sat[ya * (w + 1) + xb]
                        - sat[yb * (w + 1) + xa]
                };
                let i = y * w + x;
                if count(&sat) > 0 {
                    roles.target_slot[i] = roles.targets.len() as u32;
                    roles.targets.push(i as u32);
                } else if count(&unusable) == 0 {
                    roles.valid_source[i] = true;
                    roles.sources.push(i as u32);
                }
            }
        }
        roles
    }
}

/// The nearest-neighbour field: for each target, its source centre and patch distance.
struct Field {
    source: Vec<u32>,
    dist: Vec<f32>,
}

/// Completes `level0`'s hole; with `guide`, from its colours at level `cfg.guide_level` (the
/// coarser levels skipped) rather than from a diffusion fill at the coarsest.
fn complete(level0: Level, guide: Option<Level>, cfg: &PatchMatchConfig) -> Level {
    let r = cfg.patch_radius.max(1) as usize;
    let patch = 2 * r + 1;
    let mut pyramid = vec![level0];
    loop {
        let last = pyramid.last().expect("pyramid starts non-empty");
        if last.hole_extent() <= 2 * patch || last.w.min(last.h) / 2 < 3 * patch {
            break;
        }
        let next = last.downsample();
        if Roles::of(&next, r).sources.len() < 16 {
            break;
        }
        pyramid.push(next);
    }
    let mut rng = Pcg32::seed_from_u64(cfg.seed);
    let levels = pyramid.len();
    let start = match &guide {
        Some(_) => (cfg.guide_level as usize).min(levels - 1),
        None => levels - 1,
    };
    let mut guide = guide;
    for _ in 0..start {
        guide = guide.map(|g| g.downsample());
    }
    let mut coarser: Option<(Level, Roles, Field)> = None;
    for index in (0..=start).rev() {
        let mut level = pyramid[index].clone();
        let roles = Roles::of(&level, r);
        if roles.sources.is_empty() {
            // Nothing to copy from (the hole leaves no whole known patch): diffusion is the
            // documented fallback.
            tracing::warn!(
                "inpaint: no fully known {patch}×{patch} patch around the hole; using diffusion fill"
            );
            level.fill_harmonic();
            return level;
        }
        let mut field = match &coarser {
            None => {
                match &guide {
                    Some(g) => level.take_hole_colours(g),
                    None => level.fill_harmonic(),
                }
                random_field(&roles, &mut rng)
            }
            Some((c_level, c_roles, c_field)) => {
                upsample_colours(&mut level, c_level);
                upsample_field(&level, &roles, c_level, c_roles, c_field, r, &mut rng)
            }
        };
        let t = if levels > 1 {
            index as f64 / (levels - 1) as f64
        } else {
            0.0
        };
        let rounds = (cfg.fine_em_iterations as f64
            + t * (cfg.coarse_em_iterations as f64 - cfg.fine_em_iterations as f64))
            .round()
            .max(1.0) as usize;
        if coarser.is_some() {
            refresh_distances(&level, &roles, &mut field, r);
            vote(&mut level, &roles, &field, r);
        }
        for _ in 0..rounds {
            refresh_distances(&level, &roles, &mut field, r);
            search(
                &level,
                &roles,
                &mut field,
                r,
                cfg.search_iterations as usize,
                &mut rng,
            );
            vote(&mut level, &roles, &field, r);
        }
        coarser = Some((level, roles, field));
    }
    coarser.expect("at least one level").0
}

fn random_field(roles: &Roles, rng: &mut Pcg32) -> Field {
    let n = roles.targets.len();
    Field {
        source: (0..n)
            .map(|_| roles.sources[rng.random_range(0..roles.sources.len())])
            .collect(),
        dist: vec![f32::INFINITY; n],
    }
}

fn upsample_colours(fine: &mut Level, coarse: &Level) {
    for y in 0..fine.h {
        for x in 0..fine.w {
            let i = y * fine.w + x;
            if fine.hole[i] {
                let ci = (y / 2).min(coarse.h - 1) * coarse.w + (x / 2).min(coarse.w - 1);
                let (a, b) = (3 * i, 3 * ci);
                fine.rgb[a..a + 3].copy_from_slice(&coarse.rgb[b..b + 3]);
            }
        }
    }
}

/// Seeds the fine field from the coarse one: the coarse match of the parent pixel, doubled, plus
/// the child's offset; a random source where that lands outside the valid sources.
fn upsample_field(
    fine: &Level,
    roles: &Roles,
    coarse: &Level,
    c_roles: &Roles,
    c_field: &Field,
    r: usize,
    rng: &mut Pcg32,
) -> Field {
    let n = roles.targets.len();
    let mut source = Vec::with_capacity(n);
    for &t in &roles.targets {
        let (x, y) = (t as usize % fine.w, t as usize / fine.w);
        let (cx, cy) = ((x / 2).min(coarse.w - 1), (y / 2).min(coarse.h - 1));
        let slot = c_roles.target_slot[cy * coarse.w + cx];
        let mut chosen = None;
        if slot != NO_SLOT {
            let cs = c_field.source[slot as usize] as usize;
            let (sx, sy) = (2 * (cs % coarse.w) + x % 2, 2 * (cs / coarse.w) + y % 2);
            let sx = sx.clamp(r, fine.w - 1 - r);
            let sy = sy.clamp(r, fine.h - 1 - r);
            let s = sy * fine.w + sx;
            if roles.valid_source[s] {
                chosen = Some(s as u32);
            }
        }
        source.push(
            chosen.unwrap_or_else(|| roles.sources[rng.random_range(0..roles.sources.len())]),
        );
    }
    Field {
        source,
        dist: vec![f32::INFINITY; n],
    }
}

/// Sum of squared RGB differences between the patches centred at `t` and `s`, stopping early
/// once it reaches `limit` (the caller only needs to know it is no better).
#[inline]
fn patch_distance(rgb: &[f32], w: usize, r: usize, t: usize, s: usize, limit: f32) -> f32 {
    let len = 3 * (2 * r + 1);
    let mut d = 0.0f32;
    for dy in 0..2 * r + 1 {
        let at = 3 * (t + dy * w - r * w - r);
        let as_ = 3 * (s + dy * w - r * w - r);
        let (a, b) = (&rgb[at..at + len], &rgb[as_..as_ + len]);
        d += a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f32>();
        if d >= limit {
            return d;
        }
    }
    d
}

fn refresh_distances(level: &Level, roles: &Roles, field: &mut Field, r: usize) {
    field
        .dist
        .par_iter_mut()
        .zip(field.source.par_iter())
        .zip(roles.targets.par_iter())
        .for_each(|((d, &s), &t)| {
            *d = patch_distance(
                &level.rgb,
                level.w,
                r,
                t as usize,
                s as usize,
                f32::INFINITY,
            );
        });
}

/// Targets per parallel band of the search. Within a band the scan is sequential, so matches
/// propagate as in the original algorithm; across bands a pass reads the previous pass's values.
const BAND: usize = 1024;

fn search(
    level: &Level,
    roles: &Roles,
    field: &mut Field,
    r: usize,
    passes: usize,
    rng: &mut Pcg32,
) {
    let (w, h) = (level.w as isize, level.h as isize);
    let (lo, hi_x, hi_y) = (r as isize, w - 1 - r as isize, h - 1 - r as isize);
    for pass in 0..passes {
        let step: isize = if pass % 2 == 0 { 1 } else { -1 };
        let snapshot = field.source.clone();
        // One seed per band, drawn in order, keeps the result independent of thread timing.
        let seeds: Vec<u64> = (0..snapshot.len().div_ceil(BAND))
            .map(|_| rng.random())
            .collect();
        field
            .source
            .par_chunks_mut(BAND)
            .zip(field.dist.par_chunks_mut(BAND))
            .zip(roles.targets.par_chunks(BAND))
            .zip(seeds.par_iter())
            .enumerate()
            .for_each(|(band, (((sources, dists), targets), &seed))| {
                let mut rng = Pcg32::seed_from_u64(seed);
                let base = band * BAND;
                let len = sources.len();
                for j in 0..len {
                    let local = if step > 0 { j } else { len - 1 - j };
                    let t = targets[local] as usize;
                    let (x, y) = ((t % level.w) as isize, (t / level.w) as isize);
                    let mut best = sources[local] as usize;
                    let mut best_d = dists[local];
                    let try_source = |sx: isize, sy: isize, best: &mut usize, best_d: &mut f32| {
                        if sx < lo || sy < lo || sx > hi_x || sy > hi_y {
                            return;
                        }
                        let s = (sy * w + sx) as usize;
                        if s == *best || !roles.valid_source[s] {
                            return;
                        }
                        let d = patch_distance(&level.rgb, level.w, r, t, s, *best_d);
                        if d < *best_d {
                            *best_d = d;
                            *best = s;
                        }
                    };
                    // Propagation: a neighbour's match, shifted by one, is a good guess for
                    // coherent regions.
                    for (nx, ny) in [(x - step, y), (x, y - step)] {
                        if nx < 0 || ny < 0 || nx >= w || ny >= h {
                            continue;
                        }
                        let slot = roles.target_slot[(ny * w + nx) as usize];
                        if slot == NO_SLOT {
                            continue;
                        }
                        let slot = slot as usize;
                        let ns = if (base..base + len).contains(&slot) {
                            sources[slot - base]
                        } else {
                            snapshot[slot]
                        } as isize;
                        let (sx, sy) = (ns % w + (x - nx), ns / w + (y - ny));
                        try_source(sx, sy, &mut best, &mut best_d);
                    }
                    // Random search in windows halving around the current best.
                    let mut radius = w.max(h) as i64;
                    while radius >= 1 {
                        let (bx, by) = ((best as isize) % w, (best as isize) / w);
                        let sx = (bx + rng.random_range(-radius..=radius) as isize).clamp(lo, hi_x);
                        let sy = (by + rng.random_range(-radius..=radius) as isize).clamp(lo, hi_y);
                        try_source(sx, sy, &mut best, &mut best_d);
                        radius /= 2;
                    }
                    sources[local] = best as u32;
                    dists[local] = best_d;
                }
            });
    }
}

/// Sets each hole pixel to the weighted mean of what the patches covering it propose. Weights
/// fall with the match distance, scaled by the 75th percentile so that the poor matches of a
/// round count less without the good ones depending on the image's contrast. Gathered per pixel
/// (rows in parallel) rather than scattered per patch, so no two threads write one pixel.
fn vote(level: &mut Level, roles: &Roles, field: &Field, r: usize) {
    let (w, h) = (level.w, level.h);
    let mut sorted: Vec<f32> = field
        .dist
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .collect();
    let scale = if sorted.is_empty() {
        1.0
    } else {
        let q = (sorted.len() * 3 / 4).min(sorted.len() - 1);
        let (_, v, _) = sorted.select_nth_unstable_by(q, f32::total_cmp);
        v.max(1e-6)
    };
    let weights: Vec<f32> = field
        .dist
        .iter()
        .map(|d| (-d / (2.0 * scale)).exp().max(1e-8))
        .collect();
    let src = &level.rgb;
    let mut out = src.clone();
    out.par_chunks_mut(3 * w).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            let p = y * w + x;
            if !level.hole[p] {
                continue;
            }
            let (mut acc, mut total) = ([0.0f32; 3], 0.0f32);
            // Patch centres t = p − offset; only interior centres are targets.
            for ty in y.saturating_sub(r)..(y + r + 1).min(h) {
                for tx in x.saturating_sub(r)..(x + r + 1).min(w) {
                    let slot = roles.target_slot[ty * w + tx];
                    if slot == NO_SLOT {
                        continue;
                    }
                    let s = field.source[slot as usize] as usize;
                    let q = s + y * w + x - (ty * w + tx);
                    let wt = weights[slot as usize];
                    for c in 0..3 {
                        acc[c] += wt * src[3 * q + c];
                    }
                    total += wt;
                }
            }
            if total > 0.0 {
                for c in 0..3 {
                    row[3 * x + c] = acc[c] / total;
                }
            }
        }
    });
    level.rgb = out;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::test_images::mean_abs_error_inside;

    fn stripes(w: u32, h: u32, period: u32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, _| {
            let v = if (x / (period / 2)).is_multiple_of(2) {
                0.9
            } else {
                0.1
            };
            ::image::Rgb([v, 0.5, 1.0 - v])
        })
    }

    fn square_mask(w: u32, h: u32, x0: u32, y0: u32, side: u32) -> Mask {
        Mask::from_fn(w, h, |x, y| {
            x >= x0 && x < x0 + side && y >= y0 && y < y0 + side
        })
    }

    #[test]
    fn pixels_outside_the_mask_are_untouched() {
        let img = stripes(64, 48, 8);
        let mask = square_mask(64, 48, 20, 10, 16);
        let out = PatchMatchInpainter::default().inpaint(&img, &mask).unwrap();
        for (x, y, p) in out.enumerate_pixels() {
            if !mask.get(x as i64, y as i64) {
                assert_eq!(p, img.get_pixel(x, y));
            }
        }
    }

    /// Vertical stripes are a texture diffusion cannot continue (it averages to grey); patch
    /// copying must restore them almost exactly.
    #[test]
    fn continues_stripes_through_a_large_hole() {
        let img = stripes(160, 120, 12);
        let mask = square_mask(160, 120, 50, 30, 48);
        let out = PatchMatchInpainter::default().inpaint(&img, &mask).unwrap();
        let err = mean_abs_error_inside(&out, &img, &mask);
        assert!(err < 0.05, "mean abs error inside the hole {err}");

        let mut diffused = img.clone();
        {
            let mut level = Level {
                w: 160,
                h: 120,
                rgb: diffused.as_raw().clone(),
                hole: mask.as_slice().to_vec(),
                blocked: vec![false; 160 * 120],
            };
            level.fill_harmonic();
            diffused = RgbImage::from_raw(160, 120, level.rgb).unwrap();
        }
        let diffusion_err = mean_abs_error_inside(&diffused, &img, &mask);
        assert!(
            diffusion_err > 4.0 * err,
            "patch copying {err} should beat diffusion {diffusion_err} by far"
        );
    }

    /// Copying only from the allowed sources: a hole across a red/blue boundary, sources limited
    /// to the red half, is filled with red alone; unrestricted, it takes blue too.
    #[test]
    fn copies_only_from_the_allowed_sources() {
        let img = RgbImage::from_fn(96, 64, |x, y| {
            let grain = ((x * 7 + y * 3) % 5) as f32 * 0.04;
            if x < 48 {
                ::image::Rgb([0.8 + grain, 0.1, 0.1])
            } else {
                ::image::Rgb([0.1, 0.1, 0.8 + grain])
            }
        });
        let mask = square_mask(96, 64, 36, 20, 24);
        let red_side = Mask::from_fn(96, 64, |x, _| x < 48);
        let blue_fill = |out: &RgbImage| {
            out.enumerate_pixels()
                .filter(|(x, y, p)| mask.get(*x as i64, *y as i64) && p[2] > p[0])
                .count()
        };
        let inpainter = PatchMatchInpainter::default();
        let restricted = inpainter
            .inpaint_from(&img, &mask, Some(&red_side))
            .unwrap();
        assert_eq!(blue_fill(&restricted), 0);
        assert!(blue_fill(&inpainter.inpaint(&img, &mask).unwrap()) > 100);
        for (x, y, p) in restricted.enumerate_pixels() {
            if !mask.get(x as i64, y as i64) {
                assert_eq!(p, img.get_pixel(x, y));
            }
        }
    }

    /// The guide sets the structure, the image the texture: a hole across a red/blue boundary,
    /// guided by a flat red fill, comes out red but at its edge beside the blue side (unguided, half
    /// of it is blue) and with the red
    /// side's grain (the guide has none), copied from the image.
    #[test]
    fn a_guided_fill_keeps_the_guides_structure_with_the_images_texture() {
        let grain = |x: u32, y: u32| ((x * 7 + y * 3) % 5) as f32 * 0.04;
        let img = RgbImage::from_fn(128, 96, |x, y| {
            if x < 64 {
                ::image::Rgb([0.7 + grain(x, y), 0.1, 0.1])
            } else {
                ::image::Rgb([0.1, 0.1, 0.7 + grain(x, y)])
            }
        });
        let mask = square_mask(128, 96, 44, 28, 40);
        let flat_red = RgbImage::from_fn(128, 96, |_, _| ::image::Rgb([0.78, 0.1, 0.1]));
        let inside = |out: &RgbImage| -> Vec<[f32; 3]> {
            out.enumerate_pixels()
                .filter(|(x, y, _)| mask.get(*x as i64, *y as i64))
                .map(|(_, _, p)| p.0)
                .collect()
        };
        let blue = |px: &[[f32; 3]]| px.iter().filter(|p| p[2] > p[0]).count();
        let inpainter = PatchMatchInpainter::default();
        let guided = inpainter.inpaint_guided(&img, &mask, &flat_red).unwrap();
        let unguided = inside(&inpainter.inpaint(&img, &mask).unwrap());
        let px = inside(&guided);
        assert!(blue(&unguided) > 100, "unguided: {} blue", blue(&unguided));
        // Only the hole's edge beside the blue side (patches there overlap real blue) may differ.
        assert!(
            blue(&px) * 3 < blue(&unguided),
            "guided: {} of {} blue, unguided {}",
            blue(&px),
            px.len(),
            blue(&unguided)
        );
        let red = px.iter().map(|p| p[0]).collect::<Vec<_>>();
        let mean = red.iter().sum::<f32>() / red.len() as f32;
        let sd = (red.iter().map(|r| (r - mean).powi(2)).sum::<f32>() / red.len() as f32).sqrt();
        // The red side's grain: values 0.7..0.86 in steps of 0.04, sd ≈ 0.057.
        assert!(
            sd > 0.03,
            "the guided fill's red varies by {sd}: no texture copied"
        );
        for (x, y, p) in guided.enumerate_pixels() {
            if !mask.get(x as i64, y as i64) {
                assert_eq!(p, img.get_pixel(x, y));
            }
        }
    }

    #[test]
    fn is_deterministic_for_a_seed() {
        let img = RgbImage::from_fn(80, 60, |x, y| {
            ::image::Rgb([(x * 7 % 13) as f32 / 13.0, (y * 5 % 11) as f32 / 11.0, 0.3])
        });
        let mask = square_mask(80, 60, 30, 20, 20);
        let a = PatchMatchInpainter::default().inpaint(&img, &mask).unwrap();
        let b = PatchMatchInpainter::default().inpaint(&img, &mask).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn hole_covering_everything_falls_back_to_diffusion() {
        let img = stripes(20, 20, 4);
        let mask = Mask::from_fn(20, 20, |x, y| x != 0 || y != 0);
        let out = PatchMatchInpainter::default().inpaint(&img, &mask).unwrap();
        let corner = img.get_pixel(0, 0);
        for p in out.pixels() {
            for c in 0..3 {
                assert!((p[c] - corner[c]).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn size_mismatch_is_an_error() {
        let img = stripes(20, 20, 4);
        let mask = Mask::new(21, 20);
        assert!(matches!(
            PatchMatchInpainter::default().inpaint(&img, &mask),
            Err(InpaintError::SizeMismatch { .. })
        ));
    }
}
