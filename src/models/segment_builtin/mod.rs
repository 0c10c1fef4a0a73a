//! The built-in segmenter: colour Gaussian mixtures + a graph cut (GrabCut-style), no weights.
//!
//! Why this design: HoMM's prompts already carry a good guess of the object — the coarse mask
//! warped from the previous view, or the user's box — so what is needed is a method that snaps
//! that guess to the object's true outline. A graph cut does exactly that: per-pixel costs from
//! foreground/background colour models fitted to the inside/outside of the guess, a spatial prior
//! that keeps the answer near the guess (the "refined against the coarse mask" part), and a
//! contrast-sensitive smoothness term that puts the boundary on image edges. Prompt points become
//! hard seeds, so the anchor-circle points of HoMM change the answer the way they change SAM's.
//!
//! Speed: the image is prepared once at a working resolution (at most `work_pixels` pixels,
//! area-averaged) and each prompt cuts only a region of interest around the guess, so one prompt
//! costs a few milliseconds at 1008×567 and the radius search can afford a dozen of them.

pub mod gmm;
pub mod maxflow;
mod regions;

use serde::{Deserialize, Serialize};

use crate::image::{Mask, RgbImage};
use crate::models::segmenter::{PreparedImage, SegmentError, SegmentPrompt, Segmenter};
use gmm::ColourModel;
use maxflow::Graph;
use regions::{keep_supported_components, signed_distance};

/// Parameters of the built-in segmenter (config `homm.builtin`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuiltinSegmenterConfig {
    /// Pixel budget of the working resolution; larger images are area-downsampled to it.
    pub work_pixels: u32,
    /// Gaussian components per colour model.
    pub components: usize,
    /// Weight of the contrast-sensitive smoothness term (GrabCut's γ), in nats per edge.
    pub smoothness: f64,
    /// Weight of the coarse-mask prior, in nats: what it costs to flip a pixel deep inside/outside
    /// the coarse mask.
    pub coarse_prior: f64,
    /// Width of the uncertain band around the coarse mask, as a fraction of the mask's equivalent
    /// radius (√(area/π)); at least 2 working pixels.
    pub band: f64,
    /// Colour-model refits (GrabCut iterations) after the first cut.
    pub refits: usize,
    /// Radius of the hard seed disk around each prompt point, in working pixels.
    pub seed_radius: u32,
}

impl Default for BuiltinSegmenterConfig {
    fn default() -> Self {
        Self {
            work_pixels: 160_000,
            components: 5,
            smoothness: 25.0,
            coarse_prior: 4.0,
            band: 0.2,
            refits: 1,
            seed_radius: 1,
        }
    }
}

/// Graph-cut segmenter; see the module documentation.
#[derive(Clone, Debug, Default)]
pub struct BuiltinSegmenter {
    pub config: BuiltinSegmenterConfig,
}

impl BuiltinSegmenter {
    pub fn new(config: BuiltinSegmenterConfig) -> Self {
        Self { config }
    }
}

/// Energies are scaled to integers for the max-flow; 1 nat = `ENERGY_SCALE` units.
const ENERGY_SCALE: f64 = 64.0;
const HARD: i64 = 1 << 40;

struct Prepared<'a> {
    config: &'a BuiltinSegmenterConfig,
    full: (u32, u32),
    size: (usize, usize),
    /// Working pixels per full-resolution pixel (≤ 1).
    scale: f64,
    pixels: Vec<[f32; 3]>,
    /// exp(−β‖ΔI‖²) to the right, down, down-right and down-left neighbours.
    contrast: Vec<[f32; 4]>,
    /// The last prompt's shared part, keyed by a hash of what it depends on.
    cache: std::sync::Mutex<Option<(u64, std::sync::Arc<Base>)>>,
}

impl Segmenter for BuiltinSegmenter {
    fn name(&self) -> &str {
        "builtin-graphcut"
    }

    fn prepare<'a>(
        &'a self,
        image: &'a RgbImage,
    ) -> Result<Box<dyn PreparedImage + 'a>, SegmentError> {
        let (w, h) = image.dimensions();
        if w == 0 || h == 0 {
            return Err(SegmentError::EmptyImage);
        }
        let scale = (self.config.work_pixels.max(64) as f64 / (w as f64 * h as f64))
            .sqrt()
            .min(1.0);
        let ws = ((w as f64 * scale).round() as usize).max(1);
        let hs = ((h as f64 * scale).round() as usize).max(1);
        let pixels = area_downsample(image, ws, hs);
        let contrast = contrast_weights(&pixels, ws, hs);
        Ok(Box::new(Prepared {
            config: &self.config,
            full: (w, h),
            size: (ws, hs),
            scale: ws as f64 / w as f64,
            pixels,
            contrast,
            cache: std::sync::Mutex::new(None),
        }))
    }
}

fn area_downsample(image: &RgbImage, ws: usize, hs: usize) -> Vec<[f32; 3]> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    if (ws, hs) == (w, h) {
        return image.pixels().map(|p| p.0).collect();
    }
    let mut out = vec![[0f32; 3]; ws * hs];
    for ys in 0..hs {
        let (y0, y1) = (ys * h / hs, ((ys + 1) * h / hs).max(ys * h / hs + 1));
        for xs in 0..ws {
            let (x0, x1) = (xs * w / ws, ((xs + 1) * w / ws).max(xs * w / ws + 1));
            let mut acc = [0f32; 3];
            for y in y0..y1 {
                for x in x0..x1 {
                    let p = image.get_pixel(x as u32, y as u32).0;
                    for c in 0..3 {
                        acc[c] += p[c];
                    }
                }
            }
            let n = ((y1 - y0) * (x1 - x0)) as f32;
            out[ys * ws + xs] = acc.map(|v| v / n);
        }
    }
    out
}

const NEIGHBOURS: [(isize, isize, f32); 4] = [
    (1, 0, 1.0),
    (0, 1, 1.0),
    (1, 1, std::f32::consts::FRAC_1_SQRT_2),
    (-1, 1, std::f32::consts::FRAC_1_SQRT_2),
];

fn contrast_weights(px: &[[f32; 3]], w: usize, h: usize) -> Vec<[f32; 4]> {
    let diff = |a: [f32; 3], b: [f32; 3]| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>();
    let neighbour = |x: usize, y: usize, k: usize| {
        let (dx, dy, _) = NEIGHBOURS[k];
        let (nx, ny) = (x as isize + dx, y as isize + dy);
        (nx >= 0 && (nx as usize) < w && (ny as usize) < h).then(|| ny as usize * w + nx as usize)
    };
    // β = 1 / (2 E‖ΔI‖²), GrabCut's choice: makes the weights invariant to overall contrast.
    let (mut sum, mut n) = (0f64, 0usize);
    for y in 0..h {
        for x in 0..w {
            for k in 0..4 {
                if let Some(j) = neighbour(x, y, k) {
                    sum += diff(px[y * w + x], px[j]) as f64;
                    n += 1;
                }
            }
        }
    }
    let beta = if sum > 0.0 {
        (n as f64 / (2.0 * sum)) as f32
    } else {
        0.0
    };
    let mut out = vec![[0f32; 4]; w * h];
    for y in 0..h {
        for x in 0..w {
            for k in 0..4 {
                if let Some(j) = neighbour(x, y, k) {
                    out[y * w + x][k] =
                        (-beta * diff(px[y * w + x], px[j])).exp() * NEIGHBOURS[k].2;
                }
            }
        }
    }
    out
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Seed {
    None,
    Fg,
    Bg,
}

/// A rectangle of the working image, `x0..x1` × `y0..y1` (exclusive ends).
#[derive(Clone, Copy, Debug)]
struct Roi {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Roi {
    fn width(&self) -> usize {
        self.x1 - self.x0
    }
    fn height(&self) -> usize {
        self.y1 - self.y0
    }
}

impl Prepared<'_> {
    fn to_work(&self, p: [f32; 2]) -> (f64, f64) {
        (p[0] as f64 * self.scale, p[1] as f64 * self.scale)
    }

    /// The coarse mask at the working resolution: a working pixel is set when at least half of
    /// the full-resolution pixels it covers are.
    fn coarse_work(&self, coarse: &Mask) -> Vec<bool> {
        let (ws, hs) = self.size;
        let (w, h) = (self.full.0 as usize, self.full.1 as usize);
        if (ws, hs) == (w, h) {
            return coarse.as_slice().to_vec();
        }
        let src = coarse.as_slice();
        let mut out = vec![false; ws * hs];
        for ys in 0..hs {
            let (y0, y1) = (ys * h / hs, ((ys + 1) * h / hs).max(ys * h / hs + 1));
            for xs in 0..ws {
                let (x0, x1) = (xs * w / ws, ((xs + 1) * w / ws).max(xs * w / ws + 1));
                let mut n = 0usize;
                for y in y0..y1 {
                    n += src[y * w + x0..y * w + x1].iter().filter(|&&b| b).count();
                }
                out[ys * ws + xs] = 2 * n >= (y1 - y0) * (x1 - x0);
            }
        }
        out
    }

    fn region_of_interest(&self, prompt: &SegmentPrompt, coarse: Option<&[bool]>) -> Option<Roi> {
        let (ws, hs) = self.size;
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        let mut grow = |x: f64, y: f64| {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        };
        // With a coarse mask the ROI ignores the points, so that prompts differing only in their
        // points (the anchor-circle search) share one ROI and its colour models.
        if coarse.is_none() {
            for p in &prompt.positive {
                let (x, y) = self.to_work(*p);
                grow(x, y);
            }
        }
        if let Some(b) = prompt.bbox {
            let (a, c) = (self.to_work([b[0], b[1]]), self.to_work([b[2], b[3]]));
            grow(a.0, a.1);
            grow(c.0, c.1);
        }
        if let Some(c) = coarse {
            for (i, _) in c.iter().enumerate().filter(|(_, b)| **b) {
                grow((i % ws) as f64, (i / ws) as f64);
                grow((i % ws) as f64 + 1.0, (i / ws) as f64 + 1.0);
            }
        }
        if x0 > x1 {
            return None;
        }
        // Room around the guess for the boundary to move and for the background model to see
        // what surrounds the object; a lone point gets a region proportional to the image.
        let extent = (x1 - x0).max(y1 - y0);
        let margin = if extent < 4.0 {
            0.15 * ws.min(hs) as f64
        } else {
            (0.3 * extent).max(6.0)
        };
        let clamp = |v: f64, hi: usize| (v.max(0.0) as usize).min(hi);
        let roi = Roi {
            x0: clamp((x0 - margin).floor(), ws),
            y0: clamp((y0 - margin).floor(), hs),
            x1: clamp((x1 + margin).ceil(), ws),
            y1: clamp((y1 + margin).ceil(), hs),
        };
        (roi.width() >= 2 && roi.height() >= 2).then_some(roi)
    }
}

impl PreparedImage for Prepared<'_> {
    fn segment(&self, prompt: &SegmentPrompt) -> Result<Mask, SegmentError> {
        let (fw, fh) = self.full;
        if let Some(c) = &prompt.coarse
            && c.dimensions() != self.full
        {
            return Err(SegmentError::CoarseSize {
                got: c.dimensions(),
                expected: self.full,
            });
        }
        let empty = Mask::new(fw, fh);
        if prompt.is_empty() {
            return Ok(empty);
        }
        let coarse = prompt
            .coarse
            .as_ref()
            .filter(|c| !c.is_empty())
            .map(|c| self.coarse_work(c));
        let Some(roi) = self.region_of_interest(prompt, coarse.as_deref()) else {
            return Ok(empty);
        };
        let labels = self.cut(prompt, coarse.as_deref(), roi);
        let (ws, _) = self.size;
        let rw = roi.width();
        Ok(Mask::from_fn(fw, fh, |x, y| {
            let xs = (((x as f64 + 0.5) * self.scale) as usize).min(ws - 1);
            let ys = ((y as f64 + 0.5) * self.scale) as usize;
            xs >= roi.x0
                && xs < roi.x1
                && ys >= roi.y0
                && ys < roi.y1
                && labels[(ys - roi.y0) * rw + (xs - roi.x0)]
        }))
    }
}

/// What a prompt's cut shares with every other prompt that has the same coarse mask, box and
/// negative points: the anchor-circle search changes only the positive points, so this is
/// computed once per view and object.
struct Base {
    roi: Roi,
    /// Seeds from the box, the ROI border and the negative points.
    seeds: Vec<Seed>,
    signed: Option<Vec<f64>>,
    band: f64,
    coarse_roi: Option<Vec<bool>>,
    /// Quantised (foreground cost, background cost) per ROI pixel, before seeds.
    unary: Vec<(i64, i64)>,
}

impl Prepared<'_> {
    fn stamp(&self, seeds: &mut [Seed], roi: Roi, p: [f32; 2], seed: Seed) {
        let r = self.config.seed_radius as isize;
        let (rw, rh) = (roi.width(), roi.height());
        let (px, py) = self.to_work(p);
        let (cx, cy) = (px.floor() as isize, py.floor() as isize);
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy > r * r {
                    continue;
                }
                let (x, y) = (cx + dx - roi.x0 as isize, cy + dy - roi.y0 as isize);
                if x >= 0 && y >= 0 && (x as usize) < rw && (y as usize) < rh {
                    seeds[y as usize * rw + x as usize] = seed;
                }
            }
        }
    }

    fn cache_key(prompt: &SegmentPrompt, coarse: Option<&[bool]>, roi: Roi) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        coarse.hash(&mut h);
        (roi.x0, roi.y0, roi.x1, roi.y1).hash(&mut h);
        prompt.bbox.map(|b| b.map(f32::to_bits)).hash(&mut h);
        for p in &prompt.negative {
            p.map(f32::to_bits).hash(&mut h);
        }
        // Without a coarse mask the positive points shape the colour models too.
        if coarse.is_none() {
            for p in &prompt.positive {
                p.map(f32::to_bits).hash(&mut h);
            }
        }
        h.finish()
    }

    fn base(
        &self,
        prompt: &SegmentPrompt,
        coarse: Option<&[bool]>,
        roi: Roi,
    ) -> Option<std::sync::Arc<Base>> {
        let key = Self::cache_key(prompt, coarse, roi);
        if let Some((k, b)) = self
            .cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            && *k == key
        {
            return Some(b.clone());
        }
        let base = std::sync::Arc::new(self.compute_base(prompt, coarse, roi)?);
        *self.cache.lock().unwrap_or_else(|e| e.into_inner()) = Some((key, base.clone()));
        Some(base)
    }

    fn compute_base(
        &self,
        prompt: &SegmentPrompt,
        coarse: Option<&[bool]>,
        roi: Roi,
    ) -> Option<Base> {
        let cfg = self.config;
        let (ws, hs) = self.size;
        let (rw, rh) = (roi.width(), roi.height());
        let n = rw * rh;
        let at = |i: usize| (roi.x0 + i % rw, roi.y0 + i / rw);
        let global = |i: usize| {
            let (x, y) = at(i);
            y * ws + x
        };

        // Signed distance to the coarse boundary (positive inside), in working pixels.
        let coarse_roi: Option<Vec<bool>> = coarse.map(|c| (0..n).map(|i| c[global(i)]).collect());
        let signed = coarse_roi.as_ref().map(|c| signed_distance(c, rw, rh));
        let band = coarse_roi.as_ref().map_or(2.0, |c| {
            let area = c.iter().filter(|&&b| b).count() as f64;
            (cfg.band * (area / std::f64::consts::PI).sqrt()).max(2.0)
        });

        let mut seeds = vec![Seed::None; n];
        // Outside the box is background (GrabCut's convention), with one pixel of tolerance.
        if let Some(b) = prompt.bbox {
            let (a, c) = (self.to_work([b[0], b[1]]), self.to_work([b[2], b[3]]));
            for (i, s) in seeds.iter_mut().enumerate() {
                let (x, y) = at(i);
                let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
                if x < a.0 - 1.0 || x > c.0 + 1.0 || y < a.1 - 1.0 || y > c.1 + 1.0 {
                    *s = Seed::Bg;
                }
            }
        }
        // The ROI's edges that are not image edges are background: the object was inside the
        // guess plus margin. Image edges stay free, so objects cut by the frame keep their pixels.
        for (i, s) in seeds.iter_mut().enumerate() {
            let (x, y) = at(i);
            let inner_edge = (x == roi.x0 && roi.x0 > 0)
                || (y == roi.y0 && roi.y0 > 0)
                || (x + 1 == roi.x1 && roi.x1 < ws)
                || (y + 1 == roi.y1 && roi.y1 < hs);
            if inner_edge {
                *s = Seed::Bg;
            }
        }
        for &p in &prompt.negative {
            self.stamp(&mut seeds, roi, p, Seed::Bg);
        }

        // First guess of the labels, for fitting the colour models.
        let mut labels: Vec<bool> = (0..n)
            .map(|i| match (seeds[i], &signed) {
                (Seed::Fg, _) => true,
                (Seed::Bg, _) => false,
                (Seed::None, Some(sd)) => sd[i] > 0.0,
                // Box only: everything inside is "probably object" (GrabCut); points only: near
                // the points.
                (Seed::None, None) if prompt.bbox.is_some() => true,
                (Seed::None, None) => false,
            })
            .collect();
        if signed.is_none() && prompt.bbox.is_none() {
            // Points alone: a disk around each point seeds the foreground model.
            let rr = (0.05 * ws.min(hs) as f64).max(3.0);
            for p in &prompt.positive {
                let (px, py) = self.to_work(*p);
                for (i, l) in labels.iter_mut().enumerate() {
                    let (x, y) = at(i);
                    if seeds[i] != Seed::Bg
                        && (x as f64 + 0.5 - px).hypot(y as f64 + 0.5 - py) <= rr
                    {
                        *l = true;
                    }
                }
            }
        }
        let positives: &[[f32; 2]] = if coarse.is_some() {
            &[]
        } else {
            &prompt.positive
        };
        let (fg, bg) = self.fit_models(
            &labels,
            &seeds,
            signed.as_deref(),
            band,
            roi,
            positives,
            &prompt.negative,
        )?;
        let unary = self.unaries(&fg, &bg, signed.as_deref(), band, roi);
        Some(Base {
            roi,
            seeds,
            signed,
            band,
            coarse_roi,
            unary,
        })
    }

    /// Colour models from the current labels, on confident pixels only: the band around the
    /// coarse boundary is where the guess is most likely wrong.
    #[allow(clippy::too_many_arguments)]
    fn fit_models(
        &self,
        labels: &[bool],
        seeds: &[Seed],
        signed: Option<&[f64]>,
        band: f64,
        roi: Roi,
        positive: &[[f32; 2]],
        negative: &[[f32; 2]],
    ) -> Option<(ColourModel, ColourModel)> {
        let (ws, _) = self.size;
        let rw = roi.width();
        let global = |i: usize| (roi.y0 + i / rw) * ws + roi.x0 + i % rw;
        let confident = |i: usize, fg: bool| match signed {
            Some(sd) if seeds[i] == Seed::None => {
                if fg {
                    sd[i] >= band * 0.5
                } else {
                    sd[i] <= -band * 0.5
                }
            }
            _ => true,
        };
        let mut fg_samples: Vec<[f32; 3]> = (0..labels.len())
            .filter(|&i| labels[i] && confident(i, true))
            .map(|i| self.pixels[global(i)])
            .collect();
        let mut bg_samples: Vec<[f32; 3]> = (0..labels.len())
            .filter(|&i| !labels[i] && confident(i, false))
            .map(|i| self.pixels[global(i)])
            .collect();
        // A few prompt points would be lost among thousands of region samples; their
        // neighbourhoods are replicated to a fixed share so that a point on a colour the region
        // does not show still teaches the model that colour.
        self.add_point_samples(&mut fg_samples, positive);
        self.add_point_samples(&mut bg_samples, negative);
        let k = self.config.components;
        Some((
            ColourModel::fit(&fg_samples, k)?,
            ColourModel::fit(&bg_samples, k)?,
        ))
    }

    /// Seeds, colour models and the cut, all inside `roi`; returns the foreground labels of the
    /// ROI's pixels (row-major).
    fn cut(&self, prompt: &SegmentPrompt, coarse: Option<&[bool]>, roi: Roi) -> Vec<bool> {
        let Some(base) = self.base(prompt, coarse, roi) else {
            return vec![false; roi.width() * roi.height()];
        };
        let mut seeds = base.seeds.clone();
        for &p in &prompt.positive {
            self.stamp(&mut seeds, roi, p, Seed::Fg);
        }
        let mut labels = self.solve(&base.unary, &seeds, roi);
        let positives: &[[f32; 2]] = if coarse.is_some() {
            &[]
        } else {
            &prompt.positive
        };
        for _ in 0..self.config.refits {
            let Some((fg, bg)) = self.fit_models(
                &labels,
                &seeds,
                base.signed.as_deref(),
                base.band,
                roi,
                positives,
                &prompt.negative,
            ) else {
                break;
            };
            let unary = self.unaries(&fg, &bg, base.signed.as_deref(), base.band, roi);
            labels = self.solve(&unary, &seeds, roi);
        }
        debug_assert_eq!(base.roi.width(), roi.width());
        keep_supported_components(
            &mut labels,
            roi.width(),
            roi.height(),
            &seeds,
            base.coarse_roi.as_deref(),
        );
        labels
    }

    fn unaries(
        &self,
        fg: &ColourModel,
        bg: &ColourModel,
        signed: Option<&[f64]>,
        band: f64,
        roi: Roi,
    ) -> Vec<(i64, i64)> {
        let (ws, _) = self.size;
        let rw = roi.width();
        let q = |v: f64| (v * ENERGY_SCALE).round() as i64;
        (0..rw * roi.height())
            .map(|i| {
                let c = self.pixels[(roi.y0 + i / rw) * ws + roi.x0 + i % rw];
                let (mut cf, mut cb) = (fg.neg_log_likelihood(c), bg.neg_log_likelihood(c));
                if let Some(sd) = signed {
                    let t = (0.5 + sd[i] / (2.0 * band)).clamp(0.0, 1.0);
                    cf += self.config.coarse_prior * (1.0 - t);
                    cb += self.config.coarse_prior * t;
                }
                let m = cf.min(cb);
                (q(cf - m), q(cb - m))
            })
            .collect()
    }

    fn add_point_samples(&self, samples: &mut Vec<[f32; 3]>, points: &[[f32; 2]]) {
        const SHARE: f64 = 0.2;
        let (ws, hs) = self.size;
        let r = (0.01 * ws.min(hs) as f64).max(2.0) as isize;
        let mut near = Vec::new();
        for &p in points {
            let (px, py) = self.to_work(p);
            for dy in -r..=r {
                for dx in -r..=r {
                    let (x, y) = (px as isize + dx, py as isize + dy);
                    if dx * dx + dy * dy <= r * r
                        && x >= 0
                        && y >= 0
                        && (x as usize) < ws
                        && (y as usize) < hs
                    {
                        near.push(self.pixels[y as usize * ws + x as usize]);
                    }
                }
            }
        }
        if near.is_empty() {
            return;
        }
        let copies = ((SHARE * samples.len() as f64 / near.len() as f64).ceil() as usize).max(1);
        for _ in 0..copies {
            samples.extend_from_slice(&near);
        }
    }

    fn solve(&self, unary: &[(i64, i64)], seeds: &[Seed], roi: Roi) -> Vec<bool> {
        let cfg = self.config;
        let (ws, _) = self.size;
        let (rw, rh) = (roi.width(), roi.height());
        let n = rw * rh;
        let mut g = Graph::new(n);
        for i in 0..n {
            let (x, y) = (roi.x0 + i % rw, roi.y0 + i / rw);
            // Source side = object: the source capacity is paid when the pixel goes to the
            // background, so it carries the background label's cost.
            let (cost_fg, cost_bg) = match seeds[i] {
                Seed::Fg => (0, HARD),
                Seed::Bg => (HARD, 0),
                Seed::None => unary[i],
            };
            g.add_terminal(i, cost_bg, cost_fg);
            for (k, &(dx, dy, _)) in NEIGHBOURS.iter().enumerate() {
                let (nx, ny) = (x as isize + dx, y as isize + dy);
                if nx < roi.x0 as isize || nx >= roi.x1 as isize || ny as usize >= roi.y1 {
                    continue;
                }
                let j = (ny as usize - roi.y0) * rw + (nx as usize - roi.x0);
                let wgt = (cfg.smoothness * self.contrast[y * ws + x][k] as f64 * ENERGY_SCALE)
                    .round() as i32;
                if wgt > 0 {
                    g.add_edge(i, j, wgt, wgt);
                }
            }
        }
        let _ = rh;
        g.max_flow();
        (0..n).map(|i| g.is_source_side(i)).collect()
    }
}

#[cfg(test)]
mod tests;
