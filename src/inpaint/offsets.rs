//! A fill stacked from copies of the image shifted by its dominant offsets (He & Sun, "Statistics
//! of Patch Offsets for Image Completion", ECCV 2012; `inpaint.candidates = [..., "offsets"]`).
//!
//! Why: a facade, a tiled floor or a fence repeats itself, and what lies behind the object is
//! most likely the repetition continued: the next window of the row, the next tile. A learned
//! fill draws windows of its own (other frames, other places) and PatchMatch copies patches that
//! match locally but not the lattice; shifting the image by the lattice's own periods puts real
//! windows where they belong.
//!
//! **The offsets** are where the fine structure around the hole matches itself: the image minus
//! its local mean (so that a wall matching a wall, or the sky the sky, does not count), compared
//! with itself shifted, over a band around the hole, as a mean squared difference over the pairs'
//! variance (one minus a correlation). The local minima of that map, lowest first, are the
//! lattice's periods and their sums.
//!
//! **The fill** gives every pixel of the hole one offset, chosen so that neighbouring pixels
//! copied by different offsets agree, the copies continue the pixels at the hole's edge, and the
//! copy follows the layout of a guide fill (the method's fill, or a harmonic one) at a coarse
//! scale, so a wall is copied where the guide has wall: an MRF with the paper's smoothness term,
//! minimised by a greedy pass from the edge inwards and sweeps of iterated conditional modes
//! rather than the paper's graph cuts (few labels, small holes, and a candidate the ring rule can
//! always reject). A lattice's periods are shorter than a large hole is wide, so the hole is
//! filled in layers: what the offsets reach from known pixels first, then, reading those copies
//! as known, the next layer inwards. What nothing reaches is filled harmonically.

use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::harmonic::harmonic_fill_image;
use super::{InpaintError, Inpainter, check_sizes};
use crate::image::{BoundingBox, Mask, RgbImage};

/// Config section `[inpaint.offsets]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffsetConfig {
    /// Dominant offsets kept (the paper keeps 60; 30 looked as good on dtu_scan24 and costs half).
    pub count: usize,
    /// Shorter offsets are not candidates: every image matches itself shifted by a pixel.
    pub min_offset_px: u32,
    /// The offsets are measured on a band around the hole this many times its larger extent wide.
    pub band: f32,
    /// No offset is longer (along either axis) than this many times the hole's larger extent.
    pub max_offset: f32,
    /// The fine structure compared is the image minus its mean over squares of this radius.
    pub detail_radius_px: u32,
    /// At most this many layers of the hole are filled, each reading the copies before it.
    pub layers: usize,
    /// Sweeps of iterated conditional modes after the greedy pass.
    pub sweeps: usize,
    /// Pixels this close to the hole are never copied: the mask's edge is uncertain.
    pub source_margin_px: u32,
    /// The layout a copy must follow: the guide fill (the method's for `method_offsets`, a
    /// harmonic fill for `offsets`) and the copy, both averaged over squares of this radius, are
    /// compared at every hole pixel, so that a wall is copied where the guide has wall and a roof
    /// where it has roof; the smoothness term alone is indifferent to copying a flat region
    /// anywhere.
    pub layout_radius_px: u32,
    /// Weight of that comparison against the smoothness term.
    pub layout_weight: f32,
}

impl Default for OffsetConfig {
    fn default() -> Self {
        Self {
            count: 30,
            min_offset_px: 6,
            band: 0.4,
            max_offset: 1.0,
            detail_radius_px: 6,
            layers: 8,
            sweeps: 4,
            source_margin_px: 2,
            layout_radius_px: 4,
            layout_weight: 5.0,
        }
    }
}

/// The offset-statistics fill; see the module header.
#[derive(Clone, Default)]
pub struct OffsetInpainter {
    pub config: OffsetConfig,
    /// The fill whose layout the copies follow; `None`: a harmonic fill.
    guide: Option<Arc<dyn Inpainter>>,
}

impl OffsetInpainter {
    pub fn new(config: OffsetConfig) -> Self {
        Self {
            config,
            guide: None,
        }
    }

    /// The copies follow `guide`'s fill of the hole at the scale of `layout_radius_px`.
    pub fn guided_by(config: OffsetConfig, guide: Arc<dyn Inpainter>) -> Self {
        Self {
            config,
            guide: Some(guide),
        }
    }

    fn guide_fill(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        if let Some(guide) = &self.guide {
            return guide.inpaint(image, mask);
        }
        Ok(harmonic_fill_image(image, mask))
    }
}

impl Inpainter for OffsetInpainter {
    fn name(&self) -> &str {
        "offsets"
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        check_sizes(image, mask)?;
        let Some(hole) = mask.bounding_box() else {
            return Ok(image.clone());
        };
        let unknown = mask.dilated(self.config.source_margin_px);
        let offsets = dominant_offsets(image, &unknown, hole, &self.config);
        let layout = box_mean(&self.guide_fill(image, mask)?, self.config.layout_radius_px);
        let mut filled = image.clone();
        let mut unreadable = unknown;
        let mut remaining = mask.clone();
        for _ in 0..self.config.layers {
            if remaining.is_empty() {
                break;
            }
            let problem = Labelling {
                image: &filled,
                mask: &remaining,
                unknown: &unreadable,
                offsets: &offsets,
                layout: &layout,
                layout_weight: self.config.layout_weight,
            };
            let labels = problem.solve(self.config.sweeps);
            let layer = copy_layer(&mut filled, &remaining, &offsets, &labels);
            if layer.is_empty() {
                break;
            }
            remaining = remaining.difference(&layer);
            unreadable = unreadable.difference(&layer);
        }
        Ok(harmonic_fill_image(&filled, &remaining))
    }
}

/// Each pixel's mean over the square of `radius` around it (clipped to the image).
fn box_mean(image: &RgbImage, radius: u32) -> Vec<[f32; 3]> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    // Summed-area table with a zero row and column in front.
    let mut table = vec![[0.0f64; 3]; (w + 1) * (h + 1)];
    for y in 0..h {
        for x in 0..w {
            let p = image.get_pixel(x as u32, y as u32);
            for c in 0..3 {
                table[(y + 1) * (w + 1) + x + 1][c] =
                    p[c] as f64 + table[y * (w + 1) + x + 1][c] + table[(y + 1) * (w + 1) + x][c]
                        - table[y * (w + 1) + x][c];
            }
        }
    }
    let r = radius as usize;
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let (x0, y0, x1, y1) = (
                x.saturating_sub(r),
                y.saturating_sub(r),
                (x + r + 1).min(w),
                (y + r + 1).min(h),
            );
            let n = ((x1 - x0) * (y1 - y0)) as f64;
            let at = |xx: usize, yy: usize| table[yy * (w + 1) + xx];
            let mut out = [0.0f32; 3];
            for (c, o) in out.iter_mut().enumerate() {
                *o = ((at(x1, y1)[c] - at(x0, y1)[c] - at(x1, y0)[c] + at(x0, y0)[c]) / n) as f32;
            }
            out
        })
        .collect()
}

/// A shift `(dx, dy)`: pixel p of the hole copies pixel p + (dx, dy).
type Offset = (i32, i32);

fn squared(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum()
}

/// The `count` offsets by which the fine structure around the hole best matches itself (see the
/// module header), each a local minimum of the mismatch over the offsets around it: searched on a
/// grid of step `hole's extent / 64` (at least 1), refined to the pixel.
fn dominant_offsets(
    image: &RgbImage,
    unknown: &Mask,
    hole: BoundingBox,
    config: &OffsetConfig,
) -> Vec<Offset> {
    let extent = hole.width().max(hole.height());
    let (w, h) = (image.width() as i64, image.height() as i64);
    let radius = config.detail_radius_px;
    let mean = box_mean(image, radius);
    let detail: Vec<[f32; 3]> = (image.pixels().zip(&mean))
        .map(|(p, m)| [p[0] - m[0], p[1] - m[1], p[2] - m[2]])
        .collect();
    // A pixel's local mean must not reach into the hole either.
    let unusable = unknown.dilated(radius);
    let band_px = ((extent as f32 * config.band).round() as u32).max(8);
    let band = unknown.dilated(band_px).difference(&unusable);
    let step = extent.div_ceil(64).max(1) as i64;
    // The band's pixels, sampled every other pixel when searching.
    let samples = |stride: usize| -> Vec<(i64, i64)> {
        (0..h)
            .step_by(stride)
            .flat_map(|y| (0..w).step_by(stride).map(move |x| (x, y)))
            .filter(|&(x, y)| band.get(x, y))
            .collect()
    };
    let (coarse, fine) = (samples(2), samples(1));
    let mismatch = |(dx, dy): Offset, at: &[(i64, i64)]| -> f32 {
        let mut matched = Mismatch::default();
        for &(x, y) in at {
            let (sx, sy) = (x + dx as i64, y + dy as i64);
            if sx < 0 || sy < 0 || sx >= w || sy >= h || unusable.get(sx, sy) {
                continue;
            }
            matched.add(
                &detail[(y * w + x) as usize],
                &detail[(sy * w + sx) as usize],
            );
        }
        // Offsets that pair only a sliver of the band match by chance.
        matched.score(at.len() / 4)
    };
    let reach = ((extent as f32 * config.max_offset).ceil() as i64 / step).max(1) as i32;
    let side = (2 * reach + 1) as usize;
    let grid: Vec<f32> = (0..side * side)
        .into_par_iter()
        .map(|i| {
            let (gx, gy) = ((i % side) as i32 - reach, (i / side) as i32 - reach);
            mismatch((gx * step as i32, gy * step as i32), &coarse)
        })
        .collect();
    let at = |gx: i32, gy: i32| -> f32 {
        if gx.abs() > reach || gy.abs() > reach {
            return f32::INFINITY;
        }
        grid[((gy + reach) as usize) * side + (gx + reach) as usize]
    };
    let min_len = config.min_offset_px as f32;
    let long_enough = |(dx, dy): Offset| ((dx * dx + dy * dy) as f32).sqrt() >= min_len;
    let mut minima: Vec<(f32, Offset)> = Vec::new();
    for gy in -reach..=reach {
        for gx in -reach..=reach {
            let s = at(gx, gy);
            let offset = (gx * step as i32, gy * step as i32);
            // Near the search's edge a minimum may only be the edge.
            let on_edge = gx.abs() > reach - 2 || gy.abs() > reach - 2;
            if !s.is_finite() || !long_enough(offset) || on_edge {
                continue;
            }
            let is_minimum = (-2..=2)
                .flat_map(|j| (-2..=2).map(move |i| (i, j)))
                .filter(|&(i, j)| (i, j) != (0, 0))
                .all(|(i, j)| {
                    let t = at(gx + i, gy + j);
                    // Ties broken by position so that a flat valley keeps one minimum.
                    s < t || (s == t && (gy + j, gx + i) > (gy, gx))
                });
            if is_minimum {
                minima.push((s, offset));
            }
        }
    }
    minima.sort_by(|a, b| a.0.total_cmp(&b.0));
    minima.truncate(config.count * 2);
    let step = step as i32;
    let mut refined: Vec<(f32, Offset)> = minima
        .par_iter()
        .map(|&(_, (dx, dy))| {
            (dy - step..=dy + step)
                .flat_map(|y| (dx - step..=dx + step).map(move |x| (x, y)))
                .filter(|&d| long_enough(d))
                .map(|d| (mismatch(d, &fine), d))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap_or((f32::INFINITY, (dx, dy)))
        })
        .filter(|(s, _)| s.is_finite())
        .collect();
    refined.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut kept: Vec<Offset> = Vec::new();
    for (_, d) in refined {
        if !kept.contains(&d) {
            kept.push(d);
        }
        if kept.len() == config.count {
            break;
        }
    }
    kept
}

/// How badly the image matches itself under one offset: the mean squared difference of the pairs
/// over their variance (one minus a correlation, in effect), so that flat regions matching flat
/// regions (a white table, a black backdrop) do not outrank a lattice matching itself.
#[derive(Default)]
struct Mismatch {
    pairs: usize,
    squared: f64,
    sum: [f64; 3],
    sum_squares: f64,
}

impl Mismatch {
    fn add(&mut self, a: &[f32; 3], b: &[f32; 3]) {
        self.pairs += 1;
        self.squared += squared(a, b) as f64;
        for c in 0..3 {
            self.sum[c] += (a[c] + b[c]) as f64;
            self.sum_squares += (a[c] * a[c] + b[c] * b[c]) as f64;
        }
    }

    /// Infinite below `min_pairs` pairs.
    fn score(&self, min_pairs: usize) -> f32 {
        if self.pairs < min_pairs.max(1) {
            return f32::INFINITY;
        }
        let n = 2.0 * self.pairs as f64;
        let mean_square: f64 = self.sum.iter().map(|s| (s / n).powi(2)).sum();
        let variance = (self.sum_squares / n - mean_square).max(0.0);
        ((self.squared / self.pairs as f64) / (2.0 * variance + 1e-3)) as f32
    }
}

/// What a pair costs when the two labels disagree and one copy cannot be read.
const UNREADABLE: f32 = 3.0;

/// The labelling problem: which offset each hole pixel copies through.
struct Labelling<'a> {
    image: &'a RgbImage,
    mask: &'a Mask,
    /// Pixels never copied (the hole and its margin).
    unknown: &'a Mask,
    offsets: &'a [Offset],
    /// The guide's fill averaged ([`box_mean`]), row-major.
    layout: &'a [[f32; 3]],
    layout_weight: f32,
}

impl Labelling<'_> {
    fn width(&self) -> i64 {
        self.mask.width() as i64
    }

    fn inside(&self, x: i64, y: i64) -> bool {
        x >= 0 && y >= 0 && x < self.width() && y < self.mask.height() as i64
    }

    /// The colour pixel (x, y) copies under offset `k`, where it is known.
    fn read(&self, x: i64, y: i64, k: usize) -> Option<[f32; 3]> {
        let (sx, sy) = (x + self.offsets[k].0 as i64, y + self.offsets[k].1 as i64);
        (self.inside(sx, sy) && !self.unknown.get(sx, sy))
            .then(|| self.image.get_pixel(sx as u32, sy as u32).0)
    }

    /// How far the copy's layout under offset `k` is from the guide's at (x, y).
    fn layout_cost(&self, x: i64, y: i64, k: usize) -> f32 {
        let (sx, sy) = (x + self.offsets[k].0 as i64, y + self.offsets[k].1 as i64);
        let w = self.width();
        self.layout_weight
            * squared(
                &self.layout[(sy * w + sx) as usize],
                &self.layout[(y * w + x) as usize],
            )
    }

    /// The cost of giving (x, y) label `k` (whose copy is `here`) against its neighbours.
    fn cost(&self, labels: &[Option<usize>], (x, y): (i64, i64), k: usize, here: [f32; 3]) -> f32 {
        let w = self.width();
        let mut total = self.layout_cost(x, y, k);
        for (nx, ny) in [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)] {
            if !self.inside(nx, ny) {
                continue;
            }
            if !self.mask.get(nx, ny) {
                // The copy must continue the known pixel beside it.
                total += match self.read(nx, ny, k) {
                    Some(c) => squared(&c, &self.image.get_pixel(nx as u32, ny as u32).0),
                    None => UNREADABLE,
                };
            } else if let Some(l) = labels[(ny * w + nx) as usize]
                && l != k
            {
                let there = self
                    .read(nx, ny, l)
                    .expect("a pixel's label reads a known pixel");
                total += match self.read(x, y, l) {
                    Some(c) => squared(&here, &c),
                    None => UNREADABLE,
                };
                total += match self.read(nx, ny, k) {
                    Some(c) => squared(&c, &there),
                    None => UNREADABLE,
                };
            }
        }
        total
    }

    /// Each hole pixel's offset (an index into `offsets`), `None` where none reaches a known
    /// pixel: a greedy pass from the hole's edge inwards, then `sweeps` sweeps.
    fn solve(&self, sweeps: usize) -> Vec<Option<usize>> {
        let w = self.width();
        let mut labels: Vec<Option<usize>> = vec![None; self.mask.as_slice().len()];
        let order = onion_order(self.mask);
        for _ in 0..=sweeps {
            for &(x, y) in &order {
                let chosen = (0..self.offsets.len())
                    .filter_map(|k| {
                        self.read(x, y, k)
                            .map(|c| (k, self.cost(&labels, (x, y), k, c)))
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(k, _)| k);
                labels[(y * w + x) as usize] = chosen;
            }
        }
        labels
    }
}

/// The hole's pixels from its edge inwards (breadth first from the pixels beside a known one),
/// so that each pixel the greedy pass labels has a decided neighbour.
fn onion_order(mask: &Mask) -> Vec<(i64, i64)> {
    let (w, h) = (mask.width() as i64, mask.height() as i64);
    let mut seen = vec![false; (w * h) as usize];
    let mut queue = std::collections::VecDeque::new();
    for y in 0..h {
        for x in 0..w {
            let edge = mask.get(x, y)
                && [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
                    .iter()
                    .any(|&(nx, ny)| nx >= 0 && ny >= 0 && nx < w && ny < h && !mask.get(nx, ny));
            if edge {
                seen[(y * w + x) as usize] = true;
                queue.push_back((x, y));
            }
        }
    }
    let mut order = Vec::with_capacity(mask.count());
    while let Some((x, y)) = queue.pop_front() {
        order.push((x, y));
        for (nx, ny) in [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)] {
            if nx >= 0 && ny >= 0 && nx < w && ny < h && mask.get(nx, ny) {
                let i = (ny * w + nx) as usize;
                if !seen[i] {
                    seen[i] = true;
                    queue.push_back((nx, ny));
                }
            }
        }
    }
    // A hole that covers the whole image has no edge: its pixels stay unlabelled.
    order
}

/// Copies each labelled pixel of `mask` through its offset (all read before any is written), and
/// returns the pixels copied.
fn copy_layer(
    image: &mut RgbImage,
    mask: &Mask,
    offsets: &[Offset],
    labels: &[Option<usize>],
) -> Mask {
    let (w, h) = image.dimensions();
    let layer = Mask::from_fn(w, h, |x, y| {
        mask.get(x as i64, y as i64) && labels[(y * w + x) as usize].is_some()
    });
    let copies: Vec<(u32, u32, ::image::Rgb<f32>)> = (0..w * h)
        .filter_map(|i| {
            let k = labels[i as usize]?;
            let (x, y) = (i % w, i / w);
            let (sx, sy) = (
                x as i64 + offsets[k].0 as i64,
                y as i64 + offsets[k].1 as i64,
            );
            Some((x, y, *image.get_pixel(sx as u32, sy as u32)))
        })
        .collect();
    for (x, y, p) in copies {
        image.put_pixel(x, y, p);
    }
    layer
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::test_images::mean_abs_error_inside;

    /// A lattice of "windows": light squares 6 px wide every 14 px across and 17 px down, on a
    /// darker wall with a faint vertical gradient.
    fn facade(x: u32, y: u32) -> [f32; 3] {
        let window = x % 14 < 6 && y % 17 < 8;
        let wall = 0.35 + 0.1 * y as f32 / 120.0;
        match window {
            true => [0.9, 0.9, 0.85],
            false => [wall, 0.2, 0.15],
        }
    }

    fn facade_image() -> RgbImage {
        RgbImage::from_fn(160, 120, |x, y| ::image::Rgb(facade(x, y)))
    }

    fn hole() -> Mask {
        Mask::from_fn(160, 120, |x, y| {
            (60..95).contains(&x) && (40..80).contains(&y)
        })
    }

    #[test]
    fn the_lattice_periods_are_among_the_dominant_offsets() {
        let image = facade_image();
        let mask = hole();
        let config = OffsetConfig::default();
        let offsets = dominant_offsets(
            &image,
            &mask.dilated(2),
            mask.bounding_box().unwrap(),
            &config,
        );
        assert!(!offsets.is_empty());
        // Every kept offset maps the lattice onto itself (a multiple of both periods, up to the
        // gradient), and the plain periods are there.
        for &(dx, dy) in offsets.iter().take(6) {
            assert!(dx % 14 == 0 && dy % 17 == 0, "offset ({dx}, {dy})");
        }
        for period in [(14, 0), (0, 17)] {
            let found = offsets
                .iter()
                .any(|&d| d == period || d == (-period.0, -period.1));
            assert!(found, "{period:?} missing from {offsets:?}");
        }
    }

    /// The hole in the lattice comes back nearly exact (up to the wall's gradient), far nearer the
    /// truth than a harmonic fill, what the hole's edge alone gives. (PatchMatch also gets a
    /// perfect lattice right; a photograph's is not perfect, docs/BENCHMARKS.md.)
    #[test]
    fn a_hole_in_a_lattice_is_filled_with_the_lattice() {
        let truth = facade_image();
        let mask = hole();
        let mut holed = truth.clone();
        for (x, y, p) in holed.enumerate_pixels_mut() {
            if mask.get(x as i64, y as i64) {
                *p = ::image::Rgb([0.0, 1.0, 0.0]);
            }
        }
        let filled = OffsetInpainter::default().inpaint(&holed, &mask).unwrap();
        let error = mean_abs_error_inside(&filled, &truth, &mask);
        let harmonic = harmonic_fill_image(&holed, &mask);
        let harmonic_error = mean_abs_error_inside(&harmonic, &truth, &mask);
        assert!(error < 0.01, "offsets {error:.4}");
        assert!(
            error < 0.1 * harmonic_error,
            "offsets {error:.4}, harmonic {harmonic_error:.4}"
        );
        // Outside the hole nothing changes.
        for (x, y, p) in filled.enumerate_pixels() {
            if !mask.get(x as i64, y as i64) {
                assert_eq!(p, holed.get_pixel(x, y));
            }
        }
    }

    /// A hole over the whole image has nothing to copy from: every pixel still gets a finite
    /// value. A hole in a smooth ramp (no period to copy by) is filled with colours of the ramp's
    /// range. (Not the ramp itself: its only offsets run along it, so the copies shift its values,
    /// 0.058 mean error; the ring rule sees that.)
    #[test]
    fn a_hole_without_a_period_is_still_filled_within_its_surroundings_range() {
        let image = RgbImage::from_fn(40, 30, |x, _| ::image::Rgb([x as f32 / 40.0, 0.5, 0.5]));
        let mask = Mask::from_fn(40, 30, |_, _| true);
        let filled = OffsetInpainter::default().inpaint(&image, &mask).unwrap();
        assert!(filled.pixels().all(|p| p.0.iter().all(|v| v.is_finite())));
        let small = Mask::from_fn(40, 30, |x, y| {
            (15..25).contains(&x) && (10..20).contains(&y)
        });
        let filled = OffsetInpainter::default().inpaint(&image, &small).unwrap();
        for (x, y, p) in filled.enumerate_pixels() {
            if small.get(x as i64, y as i64) {
                assert!((0.0..=1.0).contains(&p[0]), "({x}, {y}) {p:?}");
            }
        }
    }
}
