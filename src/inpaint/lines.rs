//! Straight edges that run into a hole on one side and out of it on the other, and a PatchMatch
//! fill that continues them (`inpaint.candidates = [..., "patchmatch_lines"]`).
//!
//! Why: an exemplar or learned fill continues texture well but breaks long boundaries — a roof
//! line, the corner of a wall, a table's edge — into a rounded blob, and multi-view carrying then
//! puts that blob in every view. A straight boundary seen on *both* sides of the hole, with the
//! same two colours beside it at both ends, almost surely continues across, so it is found and
//! imposed: a Hough transform over the colour gradient in a band around the hole proposes
//! lines, each is kept only if edge pixels along it support it on both sides and the colours
//! beside it agree end to end, and is then fitted to its supporting pixels (total least squares).
//! The kept lines cut the hole into cells; each cell is filled by PatchMatch copying only from
//! the pixels on its own side of every line (`PatchMatchInpainter::inpaint_from`), so the
//! boundary between cells is the continued edge. An edge that ends inside the hole (a corner, a
//! T-junction) is not continued: what happens there cannot be told from one side. Without a line
//! the fill is plain PatchMatch, so the candidate rule weighs like against like.

use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::{InpaintError, Inpainter, PatchMatchInpainter, check_sizes};
use crate::image::{Mask, RgbImage};

/// Thresholds of the edge search (config `[inpaint.lines]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LineConfig {
    /// At most this many lines are continued through one hole (cells grow with its square).
    pub max_lines: usize,
    /// A pixel is an edge pixel at this colour gradient or more (the strongest channel's
    /// Sobel / 8: a step of 0.1 between two flat colours reads 0.05).
    pub min_gradient: f32,
    /// Share of the line's samples in the band, on each side of the hole, that must lie on an
    /// edge pixel of the line's orientation.
    pub min_support: f32,
    /// Mean absolute colour difference between the two sides of the line, at both ends.
    pub min_contrast: f32,
    /// Largest mean absolute colour difference between one side's colour where the line enters
    /// and where it leaves.
    pub max_side_mismatch: f32,
}

impl Default for LineConfig {
    fn default() -> Self {
        Self {
            max_lines: 2,
            min_gradient: 0.03,
            min_support: 0.6,
            min_contrast: 0.06,
            max_side_mismatch: 0.12,
        }
    }
}

/// A line `normal · p = offset` in pixel coordinates (pixel centres at integers), `normal` of
/// unit length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StraightEdge {
    pub normal: [f32; 2],
    pub offset: f32,
    /// Edge-pixel support where the line enters and where it leaves the hole.
    pub support: [f32; 2],
    /// Colour difference across the line, the smaller of its two ends.
    pub contrast: f32,
}

impl StraightEdge {
    pub fn signed_distance(&self, x: f32, y: f32) -> f32 {
        self.normal[0] * x + self.normal[1] * y - self.offset
    }
}

/// Colour gradient of a crop (the strongest channel's Sobel / 8): `(gx, gy)` per pixel, zero on
/// the crop's border.
struct Gradient {
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    g: Vec<[f32; 2]>,
}

impl Gradient {
    fn of(image: &RgbImage, x0: i64, y0: i64, w: usize, h: usize) -> Gradient {
        let value = |x: i64, y: i64, c: usize| {
            let x = x.clamp(0, image.width() as i64 - 1) as u32;
            let y = y.clamp(0, image.height() as i64 - 1) as u32;
            image.get_pixel(x, y)[c]
        };
        let mut g = vec![[0.0; 2]; w * h];
        for y in 1..h.saturating_sub(1) {
            for x in 1..w.saturating_sub(1) {
                let (ix, iy) = (x0 + x as i64, y0 + y as i64);
                // The strongest channel's: an edge between two colours of equal brightness is
                // still an edge.
                let mut best = [0.0f32; 2];
                for c in 0..3 {
                    let l = |dx: i64, dy: i64| value(ix + dx, iy + dy, c);
                    let gx = (l(1, -1) + 2.0 * l(1, 0) + l(1, 1)
                        - l(-1, -1)
                        - 2.0 * l(-1, 0)
                        - l(-1, 1))
                        / 8.0;
                    let gy = (l(-1, 1) + 2.0 * l(0, 1) + l(1, 1)
                        - l(-1, -1)
                        - 2.0 * l(0, -1)
                        - l(1, -1))
                        / 8.0;
                    if gx * gx + gy * gy > best[0] * best[0] + best[1] * best[1] {
                        best = [gx, gy];
                    }
                }
                g[y * w + x] = best;
            }
        }
        Gradient { x0, y0, w, h, g }
    }

    fn at(&self, x: i64, y: i64) -> [f32; 2] {
        let (lx, ly) = (x - self.x0, y - self.y0);
        if lx < 0 || ly < 0 || lx >= self.w as i64 || ly >= self.h as i64 {
            return [0.0; 2];
        }
        self.g[ly as usize * self.w + lx as usize]
    }
}

const ANGLE_BINS: usize = 180;

/// Whether `g` is an edge of normal angle `theta` (mod π) within `tolerance` radians.
fn aligned(g: [f32; 2], theta: f32, tolerance: f32, min_gradient: f32) -> bool {
    let magnitude = (g[0] * g[0] + g[1] * g[1]).sqrt();
    if magnitude < min_gradient {
        return false;
    }
    let cos = ((g[0] * theta.cos() + g[1] * theta.sin()) / magnitude).abs();
    cos >= tolerance.cos()
}

/// The straight edges that cross `hole` (see the module header), strongest first.
pub fn edges_through(image: &RgbImage, hole: &Mask, config: &LineConfig) -> Vec<StraightEdge> {
    let Some(bbox) = hole.bounding_box() else {
        return Vec::new();
    };
    if config.max_lines == 0 {
        return Vec::new();
    }
    let side = bbox.width().max(bbox.height()) as f32;
    let band_px = (0.35 * side).round().clamp(8.0, 40.0) as u32;
    let near = hole.dilated(2);
    let band = hole.dilated(band_px).difference(&near);
    let (iw, ih) = (image.width() as i64, image.height() as i64);
    let pad = band_px as i64 + 2;
    let x0 = (bbox.x0 as i64 - pad).max(0);
    let y0 = (bbox.y0 as i64 - pad).max(0);
    let x1 = (bbox.x1 as i64 + pad).min(iw - 1);
    let y1 = (bbox.y1 as i64 + pad).min(ih - 1);
    let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let gradient = Gradient::of(image, x0, y0, w, h);
    let (cx, cy) = (
        (bbox.x0 + bbox.x1) as f32 / 2.0,
        (bbox.y0 + bbox.y1) as f32 / 2.0,
    );
    let max_rho = ((w * w + h * h) as f32).sqrt().ceil() as usize + 1;
    let rho_bins = 2 * max_rho + 1;

    // Hough votes of the band's edge pixels, each for the angles near its own gradient's.
    let mut votes = vec![0.0f32; ANGLE_BINS * rho_bins];
    let bin_angle = |b: usize| b as f32 * std::f32::consts::PI / ANGLE_BINS as f32;
    for y in y0..=y1 {
        for x in x0..=x1 {
            if !band.get(x, y) {
                continue;
            }
            let g = gradient.at(x, y);
            let magnitude = (g[0] * g[0] + g[1] * g[1]).sqrt();
            if magnitude < config.min_gradient {
                continue;
            }
            let angle = g[1].atan2(g[0]).rem_euclid(std::f32::consts::PI);
            let centre = (angle / std::f32::consts::PI * ANGLE_BINS as f32).round() as i64;
            for db in -2..=2i64 {
                let b = (centre + db).rem_euclid(ANGLE_BINS as i64) as usize;
                let theta = bin_angle(b);
                let rho = (x as f32 - cx) * theta.cos() + (y as f32 - cy) * theta.sin();
                let r = (rho.round() as i64 + max_rho as i64).clamp(0, rho_bins as i64 - 1);
                votes[b * rho_bins + r as usize] += magnitude;
            }
        }
    }
    let mut order: Vec<usize> = (0..votes.len()).filter(|&i| votes[i] > 0.0).collect();
    order.sort_by(|&a, &b| votes[b].total_cmp(&votes[a]));

    let mut peaks: Vec<(usize, i64)> = Vec::new();
    let mut kept: Vec<StraightEdge> = Vec::new();
    for index in order {
        if peaks.len() >= 24 || kept.len() >= config.max_lines {
            break;
        }
        let (b, r) = (index / rho_bins, (index % rho_bins) as i64 - max_rho as i64);
        let near_peak = peaks.iter().any(|&(pb, pr)| {
            let db = (b as i64 - pb as i64).rem_euclid(ANGLE_BINS as i64);
            db.min(ANGLE_BINS as i64 - db) <= 3 && (r - pr).abs() <= 3
        });
        if near_peak {
            continue;
        }
        peaks.push((b, r));
        let theta = bin_angle(b);
        let normal = [theta.cos(), theta.sin()];
        let offset = r as f32 + normal[0] * cx + normal[1] * cy;
        let Some(edge) = verify(
            image, hole, &band, &gradient, normal, offset, band_px, config,
        ) else {
            continue;
        };
        // The same line found again (another peak of one edge): near-parallel and within 3 px
        // where it crosses the hole.
        let duplicate = kept.iter().any(|k| {
            let cos = k.normal[0] * edge.normal[0] + k.normal[1] * edge.normal[1];
            let (dk, de) = (k.signed_distance(cx, cy), edge.signed_distance(cx, cy));
            cos.abs() > 5f32.to_radians().cos() && (dk - cos.signum() * de).abs() < 3.0
        });
        if !duplicate {
            kept.push(edge);
        }
    }
    kept
}

/// Checks a Hough line on both sides of the hole and refits it to its supporting pixels; `None`
/// unless it enters and leaves the hole as the same boundary between the same two colours.
#[allow(clippy::too_many_arguments)]
fn verify(
    image: &RgbImage,
    hole: &Mask,
    band: &Mask,
    gradient: &Gradient,
    normal: [f32; 2],
    offset: f32,
    band_px: u32,
    config: &LineConfig,
) -> Option<StraightEdge> {
    let theta = normal[1].atan2(normal[0]);
    let direction = [-normal[1], normal[0]];
    // Parametrised from the foot of the crop's centre, so the crop lies within `reach`.
    let centre = [
        gradient.x0 as f32 + gradient.w as f32 / 2.0,
        gradient.y0 as f32 + gradient.h as f32 / 2.0,
    ];
    let away = normal[0] * centre[0] + normal[1] * centre[1] - offset;
    let base = [centre[0] - away * normal[0], centre[1] - away * normal[1]];
    let reach = (gradient.w + gradient.h) as f32;
    let point = |t: f32| [base[0] + t * direction[0], base[1] + t * direction[1]];
    let pixel = |p: [f32; 2]| (p[0].round() as i64, p[1].round() as i64);

    // Where along the line the hole is.
    let steps = reach as i64;
    let (mut t_in, mut t_out) = (f32::INFINITY, f32::NEG_INFINITY);
    for k in -steps..=steps {
        let t = k as f32;
        let (x, y) = pixel(point(t));
        if hole.get(x, y) {
            t_in = t_in.min(t);
            t_out = t_out.max(t);
        }
    }
    if !t_in.is_finite() {
        return None;
    }
    let tolerance = 15f32.to_radians();
    let (mut support, mut contrast, mut colours) =
        ([0.0f32; 2], [0.0f32; 2], [[[0.0f32; 3]; 2]; 2]);
    let mut inliers: Vec<([f32; 2], f32)> = Vec::new();
    for (end, sign) in [(0usize, -1.0f32), (1, 1.0)] {
        let start = if end == 0 { t_in } else { t_out };
        let (mut samples, mut supported) = (0usize, 0usize);
        let (mut sums, mut counted) = ([[0.0f32; 3]; 2], [0usize; 2]);
        for k in 1..=(band_px as i64 + 4) * 2 {
            let t = start + sign * k as f32;
            let p = point(t);
            let (x, y) = pixel(p);
            if hole.get(x, y) {
                // The line re-enters a hole that is not convex: only the first stretch counts.
                break;
            }
            if !band.get(x, y) {
                continue;
            }
            samples += 1;
            let mut on_edge = None;
            for dn in [-1.0f32, 0.0, 1.0] {
                let q = [p[0] + dn * normal[0], p[1] + dn * normal[1]];
                let (qx, qy) = pixel(q);
                let g = gradient.at(qx, qy);
                if aligned(g, theta, tolerance, config.min_gradient) {
                    let m = (g[0] * g[0] + g[1] * g[1]).sqrt();
                    if on_edge.is_none_or(|(_, best)| m > best) {
                        on_edge = Some(([qx as f32, qy as f32], m));
                    }
                }
            }
            if let Some(found) = on_edge {
                supported += 1;
                inliers.push(found);
            }
            for (s, away) in [(0usize, -3.0f32), (1, 3.0)] {
                let (qx, qy) = pixel([p[0] + away * normal[0], p[1] + away * normal[1]]);
                if qx < 0
                    || qy < 0
                    || qx >= image.width() as i64
                    || qy >= image.height() as i64
                    || hole.dilated_get(qx, qy)
                {
                    continue;
                }
                let c = image.get_pixel(qx as u32, qy as u32);
                for ch in 0..3 {
                    sums[s][ch] += c[ch];
                }
                counted[s] += 1;
            }
        }
        if samples < (band_px as usize / 2).max(4) || counted[0] == 0 || counted[1] == 0 {
            return None;
        }
        support[end] = supported as f32 / samples as f32;
        for s in 0..2 {
            for ch in 0..3 {
                colours[end][s][ch] = sums[s][ch] / counted[s] as f32;
            }
        }
        contrast[end] = mean_abs(colours[end][0], colours[end][1]);
    }
    let contrast = contrast[0].min(contrast[1]);
    let mismatch =
        mean_abs(colours[0][0], colours[1][0]).max(mean_abs(colours[0][1], colours[1][1]));
    if support[0] < config.min_support
        || support[1] < config.min_support
        || contrast < config.min_contrast
        || mismatch > config.max_side_mismatch
    {
        return None;
    }
    let (normal, offset) = fit_line(&inliers).unwrap_or((normal, offset));
    Some(StraightEdge {
        normal,
        offset,
        support,
        contrast,
    })
}

fn mean_abs(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).abs()).sum::<f32>() / 3.0
}

/// Total-least-squares line through magnitude-weighted points: `(normal, offset)`.
fn fit_line(points: &[([f32; 2], f32)]) -> Option<([f32; 2], f32)> {
    let total: f64 = points.iter().map(|(_, w)| *w as f64).sum();
    if points.len() < 4 || total <= 0.0 {
        return None;
    }
    let (mut mx, mut my) = (0.0f64, 0.0f64);
    for (p, w) in points {
        mx += p[0] as f64 * *w as f64;
        my += p[1] as f64 * *w as f64;
    }
    (mx, my) = (mx / total, my / total);
    let (mut sxx, mut sxy, mut syy) = (0.0f64, 0.0f64, 0.0f64);
    for (p, w) in points {
        let (dx, dy, w) = (p[0] as f64 - mx, p[1] as f64 - my, *w as f64);
        sxx += w * dx * dx;
        sxy += w * dx * dy;
        syy += w * dy * dy;
    }
    // The normal is the covariance's eigenvector of the smaller eigenvalue.
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy) + std::f64::consts::FRAC_PI_2;
    let normal = [angle.cos(), angle.sin()];
    let offset = normal[0] * mx + normal[1] * my;
    Some(([normal[0] as f32, normal[1] as f32], offset as f32))
}

trait NearHole {
    /// Whether the pixel is in the hole or next to it (its anti-aliased rim).
    fn dilated_get(&self, x: i64, y: i64) -> bool;
}

impl NearHole for Mask {
    fn dilated_get(&self, x: i64, y: i64) -> bool {
        (-1..=1).any(|dy| (-1..=1).any(|dx| self.get(x + dx, y + dy)))
    }
}

/// PatchMatch that continues the straight edges crossing the hole (see the module header).
pub struct LineGuidedInpainter {
    patchmatch: PatchMatchInpainter,
    config: LineConfig,
    /// How many lines each fill continued, in order (for the run record and the benchmark).
    lines: Mutex<Vec<usize>>,
}

impl LineGuidedInpainter {
    pub fn new(patchmatch: PatchMatchInpainter, config: LineConfig) -> Self {
        Self {
            patchmatch,
            config,
            lines: Mutex::new(Vec::new()),
        }
    }

    /// Lines continued per fill so far.
    pub fn lines_per_fill(&self) -> Vec<usize> {
        self.lines.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

impl Inpainter for LineGuidedInpainter {
    fn name(&self) -> &str {
        "patchmatch_lines"
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        check_sizes(image, mask)?;
        let edges = edges_through(image, mask, &self.config);
        self.lines
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(edges.len());
        if edges.is_empty() {
            return self.patchmatch.inpaint(image, mask);
        }
        let cell_of = |x: u32, y: u32| -> u32 {
            edges.iter().enumerate().fold(0, |bits, (i, e)| {
                bits | ((e.signed_distance(x as f32, y as f32) > 0.0) as u32) << i
            })
        };
        let mut cells: Vec<u32> = mask
            .as_slice()
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| cell_of(i as u32 % mask.width(), i as u32 / mask.width()))
            .collect();
        cells.sort_unstable();
        cells.dedup();
        let patch = 2 * self.patchmatch.config.patch_radius as usize + 1;
        let mut out = image.clone();
        let mut plain: Option<RgbImage> = None;
        for cell in cells {
            // A cell's sources: known pixels on its side of every line, a pixel clear of each.
            let sources = Mask::from_fn(mask.width(), mask.height(), |x, y| {
                !mask.get(x as i64, y as i64)
                    && edges.iter().enumerate().all(|(i, e)| {
                        let d = e.signed_distance(x as f32, y as f32);
                        let want = (cell >> i) & 1 == 1;
                        if want { d >= 1.0 } else { d <= -1.0 }
                    })
            });
            let fill = if sources.count() >= 4 * patch * patch {
                self.patchmatch.inpaint_from(image, mask, Some(&sources))?
            } else {
                match &plain {
                    Some(fill) => fill.clone(),
                    None => {
                        let fill = self.patchmatch.inpaint(image, mask)?;
                        plain = Some(fill.clone());
                        fill
                    }
                }
            };
            for (x, y, p) in out.enumerate_pixels_mut() {
                if mask.get(x as i64, y as i64) && cell_of(x, y) == cell {
                    *p = *fill.get_pixel(x, y);
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests;
