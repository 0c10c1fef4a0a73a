//! The hidden surface's depth in each view's hole, and the fill carried through it in 3D
//! (`inpaint.propagation = "depth"`).
//!
//! The paper carries a fill from view to view by one homography per pair: right when what lies
//! behind the object is one plane, wrong where it is a top face, a side face and the ground
//! beyond. With poses known, each view's hole gets a depth instead, and a pixel of the hole is
//! unprojected at that depth and looked up in the view that was filled: the fill lands where its
//! surface is, from every viewpoint.
//!
//! **The depth of a hole** comes from the scene's points that project just around it (a band
//! outside the mask; points inside it were on the object or are hidden). Per 4-px cell the
//! nearest point stands for the visible surface. Inside the hole the inverse depth is a moving
//! least-squares fit of planes to those points: at every node of a 4-px grid a plane, affine in
//! the pixel coordinates, weighted by a Gaussian of the distance (σ half the hole's size) and
//! made robust by Cauchy reweighting. Why planes in inverse depth: a 3D plane's inverse depth is
//! exactly affine in pixel coordinates, so a hole in front of one plane gets that plane back
//! exactly, and where the surroundings are several surfaces each node follows the ones nearest
//! it; a harmonic interpolation would need a closed ring of known depths, which sparse points
//! do not give. Too few points (fewer than `min_support` cells) and the view keeps the
//! homography path.
//!
//! **One surface for the carried fill** (`shared_surface`): each hole's fit rests on the points
//! around that hole, which differ from view to view, so the source's fill would lie on a slightly
//! different surface in each; [`on_source_surface`] gives every other view the depth where its
//! rays meet the source view's surface instead (its own fit where they miss it).
//!
//! **Seeding splats**: [`unproject_fill`] turns the filled pixels of the holes into coloured
//! points at their depth, so a splat run starts the removed region on the surface the fill
//! describes (as InFusion does) instead of leaving it to densification and random splats.

use nalgebra::{Matrix6, Point3, Vector6};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::PosedCamera;
use crate::geometry::warp::{warp_mask_by, warp_rgb_by};
use crate::image::sample::Interpolation;
use crate::image::{Mask, RgbImage};

/// Config section `[inpaint.depth]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthFillConfig {
    /// Width of the band around a hole whose points give its depth, in pixels.
    pub band_px: u32,
    /// Points this close to the mask (pixels) are not used: the mask's edge is uncertain.
    pub exclusion_px: u32,
    /// Fewer 4-px cells with a point than this and the view falls back to homographies.
    pub min_support: usize,
    /// At most this many points unprojected from the fills seed a splat run (0: none). 3000
    /// since fills invented view by view are not trained: two seeds each of the box benchmark,
    /// fern's box LPIPS −0.012 against 1000, dtu_scan24's equal (docs/BENCHMARKS.md).
    pub seed_points: usize,
    /// Every other view's hole depth is where its rays meet the source view's hidden surface
    /// ([`on_source_surface`]), so all views see the source's fill on one surface; off: each
    /// view keeps the surface fitted to its own surroundings.
    pub shared_surface: bool,
    /// A fill carried by depth is refused in a view where the view it comes from, carried the
    /// same way, differs from this one on the ring around the hole by more than this (mean
    /// absolute colour error, colours in [0, 1]); the pixels then come from the next carrier or
    /// the inpainter. 1 never refuses. On dtu_scan24 the views where the prompted view's fill lands
    /// as a smear have ring errors 0.20–0.52 (fills 9.5–12.9 dB against the photographs), the rest
    /// 0.05–0.19 (12.8–16.3 dB); 0.15 did better than 0.2 on both of its seeds, and fern's views stay
    /// below 0.14 (docs/BENCHMARKS.md).
    pub carry_max_ring_error: f32,
}

impl Default for DepthFillConfig {
    fn default() -> Self {
        Self {
            band_px: 32,
            exclusion_px: 3,
            min_support: 12,
            seed_points: 3000,
            shared_surface: true,
            carry_max_ring_error: 0.15,
        }
    }
}

/// What the depth-based fill needs besides the images: each view's camera (in the order of the
/// views) and the scene's points in world coordinates.
#[derive(Clone, Debug, Default)]
pub struct FillGeometry {
    pub cameras: Vec<PosedCamera>,
    pub points: Vec<[f32; 3]>,
}

impl FillGeometry {
    /// Why these cameras cannot carry a fill by depth, if they cannot.
    pub fn unusable_because(&self, views: usize) -> Option<String> {
        if self.cameras.len() != views {
            return Some(format!("{} cameras for {views} views", self.cameras.len()));
        }
        if let Some(c) = self.cameras.iter().find(|c| !c.camera.is_pinhole()) {
            return Some(format!("camera {} is not a pinhole", c.camera.id));
        }
        if self.points.is_empty() {
            return Some("the scene has no points".to_string());
        }
        None
    }
}

/// Depths over one view's hole and the band around it (camera-space z, along the optical axis).
#[derive(Clone, Debug)]
pub struct HoleDepth {
    width: u32,
    height: u32,
    /// Row-major inverse depth, 0 where it is not estimated.
    inverse: Vec<f32>,
    /// Cells with a point that the estimate rests on.
    pub support: usize,
    /// Pixels whose depth was taken from the source view's surface ([`on_source_surface`]).
    pub on_source_surface: usize,
}

impl HoleDepth {
    /// The depth at pixel (x, y), where it was estimated.
    pub fn depth(&self, x: u32, y: u32) -> Option<f64> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let rho = self.inverse[(y * self.width + x) as usize];
        (rho > 0.0).then(|| 1.0 / rho as f64)
    }

    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Inverse depth at continuous pixel coordinates, bilinear between pixel centres; `None`
    /// unless all four neighbours were estimated.
    fn inverse_at(&self, u: f64, v: f64) -> Option<f64> {
        let (w, h) = (self.width as usize, self.height as usize);
        let taps = crate::image::sample::bilinear_taps(w, h, u, v)?;
        let mut value = 0.0;
        for (i, weight) in taps {
            let rho = self.inverse[i] as f64;
            if rho <= 0.0 {
                return None;
            }
            value += rho * weight as f64;
        }
        Some(value)
    }
}

/// Samples along each ray in the search for where it meets the source's surface.
const RAY_SAMPLES: usize = 64;

/// View `to`'s hole depth `own`, replaced wherever `to`'s ray meets the hidden surface that
/// `source` describes in view `from` (the prompted view, whose fill every view carries).
///
/// Why: each hole's depth is fitted to the points around that hole, and the points around
/// different views' holes differ (parallax shows other leaves, other edges), so each view would
/// lay the source's fill on a slightly different surface and the views disagree about where
/// each filled colour is in 3D: the splats trained on them average the disagreement into a blur.
/// On the source's own surface the fill is one texture on one surface, seen from every view, as
/// the splats seeded from it are. Each ray is searched from near to far, in steps of inverse
/// depth over twice the range of `own`, for its first crossing of the surface (the nearer
/// face, as a z-buffer would keep); rays that miss it (it is only known around the source's
/// hole) keep `own`.
pub fn on_source_surface(
    own: &HoleDepth,
    to: &PosedCamera,
    source: &HoleDepth,
    from: &PosedCamera,
) -> HoleDepth {
    let (lo, hi) = own
        .inverse
        .iter()
        .filter(|&&r| r > 0.0)
        .fold((f64::MAX, 0.0f64), |(lo, hi), &r| {
            (lo.min(r as f64), hi.max(r as f64))
        });
    if hi <= 0.0 {
        return own.clone();
    }
    let (near, far) = (2.0 * hi, 0.5 * lo);
    let width = own.width as usize;
    let crossing = |x: usize, y: usize| -> Option<f64> {
        let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
        // Signed gap between the ray's point and the surface, both as inverse depths in `from`.
        let gap = |rho: f64| {
            let (su, sv, sz) = from.project(&to.unproject(u, v, 1.0 / rho))?;
            (sz > 0.0).then_some(())?;
            Some(1.0 / sz - source.inverse_at(su, sv)?)
        };
        let mut previous: Option<(f64, f64)> = None;
        for k in 0..=RAY_SAMPLES {
            let rho = near + (far - near) * k as f64 / RAY_SAMPLES as f64;
            let g = gap(rho);
            if let (Some((rho_p, g_p)), Some(g)) = (previous, g)
                && g_p > 0.0
                && g <= 0.0
            {
                return Some(rho_p + (rho - rho_p) * g_p / (g_p - g));
            }
            previous = g.map(|g| (rho, g));
        }
        None
    };
    let adopted: Vec<Option<f32>> = (0..own.inverse.len())
        .into_par_iter()
        .map(|i| {
            (own.inverse[i] > 0.0)
                .then(|| crossing(i % width, i / width))
                .flatten()
                .map(|rho| rho as f32)
        })
        .collect();
    let mut out = own.clone();
    out.on_source_surface = 0;
    for (value, found) in out.inverse.iter_mut().zip(adopted) {
        if let Some(rho) = found {
            *value = rho;
            out.on_source_surface += 1;
        }
    }
    out
}

const CELL: u32 = 4;
const ROBUST_ROUNDS: usize = 3;
const SLOPE_RIDGE: f64 = 0.01;
const CURVE_RIDGE: f64 = 0.05;

/// The depth of the surface hidden behind `hole` in the view `camera`, from the `points` around
/// it; `None` when too few points surround it (see the module header).
pub fn hole_depth(
    camera: &PosedCamera,
    hole: &Mask,
    points: &[[f32; 3]],
    config: &DepthFillConfig,
) -> Option<HoleDepth> {
    let (w, h) = hole.dimensions();
    let bbox = hole.bounding_box()?;
    let band = config.band_px;
    let (rx0, ry0) = (bbox.x0.saturating_sub(band), bbox.y0.saturating_sub(band));
    let (rx1, ry1) = ((bbox.x1 + band).min(w - 1), (bbox.y1 + band).min(h - 1));
    let excluded = hole.dilated(config.exclusion_px);
    let cells_x = (rx1 - rx0) / CELL + 1;
    let cells_y = (ry1 - ry0) / CELL + 1;
    // The nearest point per cell: (u, v, inverse depth).
    let mut nearest: Vec<Option<[f64; 3]>> = vec![None; (cells_x * cells_y) as usize];
    for p in points {
        let world = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let Some((u, v, z)) = camera.project(&world) else {
            continue;
        };
        if !(u >= rx0 as f64 && v >= ry0 as f64 && u < (rx1 + 1) as f64 && v < (ry1 + 1) as f64) {
            continue;
        }
        let (x, y) = (u.floor() as u32, v.floor() as u32);
        if excluded.get(x as i64, y as i64) {
            continue;
        }
        let cell = (((y - ry0) / CELL) * cells_x + (x - rx0) / CELL) as usize;
        let rho = 1.0 / z;
        if nearest[cell].is_none_or(|n| rho > n[2]) {
            nearest[cell] = Some([u, v, rho]);
        }
    }
    let support: Vec<[f64; 3]> = nearest.into_iter().flatten().collect();
    if support.len() < config.min_support.max(3) {
        return None;
    }
    let (lo, hi) = support.iter().fold((f64::MAX, 0.0f64), |(lo, hi), s| {
        (lo.min(s[2]), hi.max(s[2]))
    });
    let (lo, hi) = (0.8 * lo, 1.25 * hi);
    let sigma = (0.5 * bbox.width().max(bbox.height()) as f64).max(8.0);

    // Plane fits at the grid nodes, then bilinear between them.
    let nodes_x = (rx1 - rx0) / CELL + 2;
    let nodes_y = (ry1 - ry0) / CELL + 2;
    let node_values: Vec<f64> = (0..nodes_x * nodes_y)
        .into_par_iter()
        .map(|i| {
            let nx = (rx0 + (i % nodes_x) * CELL) as f64 + 0.5;
            let ny = (ry0 + (i / nodes_x) * CELL) as f64 + 0.5;
            local_fit(&support, nx, ny, sigma).clamp(lo, hi)
        })
        .collect();
    let mut inverse = vec![0.0f32; (w * h) as usize];
    for y in ry0..=ry1 {
        let gy = (y - ry0) as f64 / CELL as f64;
        let (j, ty) = (gy.floor() as u32, gy.fract());
        for x in rx0..=rx1 {
            let gx = (x - rx0) as f64 / CELL as f64;
            let (i, tx) = (gx.floor() as u32, gx.fract());
            let at = |a: u32, b: u32| node_values[(b * nodes_x + a) as usize];
            let top = at(i, j) * (1.0 - tx) + at(i + 1, j) * tx;
            let bottom = at(i, j + 1) * (1.0 - tx) + at(i + 1, j + 1) * tx;
            inverse[(y * w + x) as usize] = (top * (1.0 - ty) + bottom * ty) as f32;
        }
    }
    Some(HoleDepth {
        width: w,
        height: h,
        inverse,
        support: support.len(),
        on_source_surface: 0,
    })
}

/// The inverse depth at (x, y) of the quadric (in pixel coordinates) fitted to `support` with
/// Gaussian weights around (x, y) and Cauchy reweighting of the residuals.
fn local_fit(support: &[[f64; 3]], x: f64, y: f64, sigma: f64) -> f64 {
    let basis = |s: &[f64; 3]| {
        let (du, dv) = ((s[0] - x) / sigma, (s[1] - y) / sigma);
        Vector6::new(1.0, du, dv, du * du, du * dv, dv * dv)
    };
    let spatial: Vec<f64> = support
        .iter()
        .map(|s| {
            let d2 = ((s[0] - x) / sigma).powi(2) + ((s[1] - y) / sigma).powi(2);
            // The floor keeps far points in play, so an isolated node still gets a global fit.
            (-0.5 * d2).exp() + 1e-4
        })
        .collect();
    let mut robust = vec![1.0f64; support.len()];
    let mut value = 0.0;
    for _ in 0..ROBUST_ROUNDS {
        let mut a = Matrix6::<f64>::zeros();
        let mut b = Vector6::<f64>::zeros();
        let mut total = 0.0;
        for ((s, ws), wr) in support.iter().zip(&spatial).zip(&robust) {
            let weight = ws * wr;
            let f = basis(s);
            a += weight * f * f.transpose();
            b += weight * s[2] * f;
            total += weight;
        }
        // Pulls toward a plane and a constant: few or collinear points must not bend the fit
        // wildly (a plane needs less evidence than a curve).
        for (i, pull) in [
            (1, SLOPE_RIDGE),
            (2, SLOPE_RIDGE),
            (3, CURVE_RIDGE),
            (4, CURVE_RIDGE),
            (5, CURVE_RIDGE),
        ] {
            a[(i, i)] += pull * total;
        }
        let Some(coef) = a.try_inverse().map(|inv| inv * b) else {
            return b[0] / total.max(1e-12);
        };
        value = coef[0];
        let residuals: Vec<f64> = support.iter().map(|s| coef.dot(&basis(s)) - s[2]).collect();
        let mean_sq = residuals
            .iter()
            .zip(&spatial)
            .map(|(r, w)| w * r * r)
            .sum::<f64>()
            / spatial.iter().sum::<f64>();
        let scale = 2.5 * mean_sq.sqrt().max(1e-3 * value.abs()).max(1e-12);
        for (wr, r) in robust.iter_mut().zip(&residuals) {
            *wr = 1.0 / (1.0 + (r / scale).powi(2));
        }
    }
    value
}

/// `src` (view `from`) seen from view `to` through `to`'s hole depth: the warped image and where it
/// is defined (inside `to`'s estimated region and `src`'s frame).
pub fn warp_rgb_by_depth(
    src: &RgbImage,
    from: &PosedCamera,
    to: &PosedCamera,
    depth: &HoleDepth,
    interpolation: Interpolation,
) -> (RgbImage, Mask) {
    let (w, h) = depth.dimensions();
    warp_rgb_by(src, w, h, interpolation, |x, y| {
        preimage(from, to, depth, x, y)
    })
}

/// [`warp_rgb_by_depth`] for a mask (nearest).
pub fn warp_mask_by_depth(
    src: &Mask,
    from: &PosedCamera,
    to: &PosedCamera,
    depth: &HoleDepth,
) -> Mask {
    let (w, h) = depth.dimensions();
    warp_mask_by(src, w, h, |x, y| preimage(from, to, depth, x, y))
}

fn preimage(
    from: &PosedCamera,
    to: &PosedCamera,
    depth: &HoleDepth,
    x: usize,
    y: usize,
) -> Option<(f64, f64)> {
    let z = depth.depth(x as u32, y as u32)?;
    to.reproject(x as f64 + 0.5, y as f64 + 0.5, z, from)
}

/// Coloured world points for the filled pixels of every hole that has a depth, at most `max`
/// of them, spread evenly over all holes' pixels (every k-th in scan order, view by view).
pub fn unproject_fill(
    images: &[RgbImage],
    holes: &[Mask],
    depths: &[Option<HoleDepth>],
    cameras: &[PosedCamera],
    max: usize,
) -> Vec<([f32; 3], [f32; 3])> {
    let views = || {
        images
            .iter()
            .zip(holes)
            .zip(depths)
            .zip(cameras)
            .filter_map(|(((i, m), d), c)| d.as_ref().map(|d| (i, m, d, c)))
    };
    let total: usize = views().map(|(_, m, _, _)| m.count()).sum();
    if max == 0 || total == 0 {
        return Vec::new();
    }
    let stride = total.div_ceil(max);
    let mut seeds = Vec::with_capacity(total / stride + 1);
    let mut index = 0usize;
    for (image, hole, depth, camera) in views() {
        let (w, h) = hole.dimensions();
        for y in 0..h {
            for x in 0..w {
                if !hole.get(x as i64, y as i64) {
                    continue;
                }
                index += 1;
                if !index.is_multiple_of(stride) {
                    continue;
                }
                let Some(z) = depth.depth(x, y) else {
                    continue;
                };
                let p = camera.unproject(x as f64 + 0.5, y as f64 + 0.5, z);
                seeds.push((
                    [p.x as f32, p.y as f32, p.z as f32],
                    image.get_pixel(x, y).0,
                ));
            }
        }
    }
    seeds
}

#[cfg(test)]
mod tests;
