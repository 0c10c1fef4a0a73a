//! Sub-pixel refinement of a track's observations along their epipolar lines.
//!
//! A detector places the "same" keypoint in two views only up to its own repeatability (on
//! fern at 504×378 this search moves XFeat's observations by 1.4 px on average). Adjacent views
//! of a forward-facing capture see a point with a disparity of some tens of pixels, so that
//! error is several percent of the depth, and the splats start in a blurred shell instead of on
//! the surface. The poses are known, so the true
//! correspondence of a reference observation lies on one line in every other view: each other
//! observation is moved onto that line and slid along it to the position whose patch matches
//! the reference's best (normalised cross-correlation, a parabola through the best score and
//! its neighbours for the sub-sample peak). One degree of freedom instead of two keeps the search
//! from wandering along edges, and all of a track's observations end up on the reference's
//! ray, so their disagreement no longer goes into the depth.
//!
//! The patch model is a translation, right for the small changes between neighbouring views of
//! a capture. Where it does not hold (depth edges, strong rotation, no texture) the score stays
//! low or peaks at the end of the search window and the observation keeps its keypoint.

use nalgebra::{Matrix3, Vector3};

use crate::image::RgbImage;

/// Half the side of the compared patches: 11 × 11 pixels, enough texture for a sharp peak,
/// small enough to stay on one surface next to a depth edge most of the time.
const PATCH_RADIUS: i32 = 5;
const PATCH_LEN: usize = ((2 * PATCH_RADIUS + 1) * (2 * PATCH_RADIUS + 1)) as usize;
/// Spacing of the positions tried along the line, pixels; the parabola refines between them.
const SEARCH_STEP_PX: f64 = 0.25;

/// A view as luminance, for patch comparison.
pub struct GrayView {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl GrayView {
    pub fn new(image: &RgbImage) -> Self {
        let (w, h) = image.dimensions();
        let data = image
            .pixels()
            .map(|p| 0.299 * p.0[0] + 0.587 * p.0[1] + 0.114 * p.0[2])
            .collect();
        Self {
            width: w as usize,
            height: h as usize,
            data,
        }
    }

    /// Bilinear luminance at continuous pixel coordinates (pixel centres at +0.5); `None`
    /// where the sample's neighbours leave the image.
    fn at(&self, x: f64, y: f64) -> Option<f32> {
        let taps = crate::image::sample::bilinear_taps(self.width, self.height, x, y)?;
        Some(taps.iter().map(|&(i, w)| self.data[i] * w).sum())
    }

    /// The patch around `centre`, zero-mean and unit-norm; `None` off the image or where the
    /// patch is flat (nothing to align).
    fn patch(&self, centre: [f64; 2]) -> Option<[f32; PATCH_LEN]> {
        self.patch_or_flat(centre).flatten()
    }

    /// The patch around `centre`: `None` off the image, `Some(None)` where it is flat, else
    /// zero-mean and unit-norm.
    fn patch_or_flat(&self, centre: [f64; 2]) -> Option<Option<[f32; PATCH_LEN]>> {
        let mut out = [0.0f32; PATCH_LEN];
        let mut k = 0;
        for dy in -PATCH_RADIUS..=PATCH_RADIUS {
            for dx in -PATCH_RADIUS..=PATCH_RADIUS {
                out[k] = self.at(centre[0] + dx as f64, centre[1] + dy as f64)?;
                k += 1;
            }
        }
        let mean = out.iter().sum::<f32>() / PATCH_LEN as f32;
        out.iter_mut().for_each(|v| *v -= mean);
        let norm = out.iter().map(|v| v * v).sum::<f32>().sqrt();
        // Below about 0.5 % contrast per pixel the peak is noise.
        if norm < 0.005 * (PATCH_LEN as f32).sqrt() {
            return Some(None);
        }
        out.iter_mut().for_each(|v| *v /= norm);
        Some(Some(out))
    }
}

/// Settings of the search (from `PointsConfig`).
#[derive(Clone, Copy, Debug)]
pub struct RefineSettings {
    /// How far along the line from the keypoint's foot the search goes, each way, pixels.
    pub search_px: f64,
    /// The best normalised cross-correlation must reach this, else the observation is
    /// [`Refinement::Unconfirmed`].
    pub min_ncc: f64,
}

/// What the search along the line found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Refinement {
    /// The best-matching position on the line.
    Moved([f64; 2]),
    /// The patches were compared and none inside the window matches the reference: the
    /// observation is likely not of the reference's point (or of a surface the translation
    /// model does not fit).
    Unconfirmed,
    /// Nothing to compare: a patch leaves its image, the reference patch is flat, or there is
    /// no line (no baseline) or no search.
    Untestable,
}

/// Where the observation of `reference_px` (in `reference`) lies in `target`, searched along
/// the epipolar line `line` (homogeneous, `line · (x, y, 1) = 0` in `target`'s pixels) around
/// the foot of `start` on it.
pub fn refine_on_line(
    reference: &GrayView,
    reference_px: [f64; 2],
    target: &GrayView,
    start: [f64; 2],
    line: &Vector3<f64>,
    settings: &RefineSettings,
) -> Refinement {
    let norm = (line.x * line.x + line.y * line.y).sqrt();
    if norm.is_nan() || norm <= 0.0 || settings.search_px <= 0.0 {
        return Refinement::Untestable;
    }
    let (a, b, c) = (line.x / norm, line.y / norm, line.z / norm);
    let off = a * start[0] + b * start[1] + c;
    let foot = [start[0] - off * a, start[1] - off * b];
    let dir = [-b, a];
    let Some(wanted) = reference.patch(reference_px) else {
        return Refinement::Untestable;
    };
    let steps = (settings.search_px / SEARCH_STEP_PX).ceil() as i32;
    let scores: Option<Vec<f64>> = (-steps..=steps)
        .map(|k| {
            let t = k as f64 * SEARCH_STEP_PX;
            // A flat target patch (no texture there) scores as no match.
            target
                .patch_or_flat([foot[0] + t * dir[0], foot[1] + t * dir[1]])
                .map(|p| match p {
                    Some(p) => wanted.iter().zip(&p).map(|(x, y)| x * y).sum::<f32>() as f64,
                    None => f64::NEG_INFINITY,
                })
        })
        .collect();
    let Some(scores) = scores else {
        return Refinement::Untestable;
    };
    let Some((best, &score)) = scores.iter().enumerate().max_by(|x, y| x.1.total_cmp(y.1)) else {
        return Refinement::Untestable;
    };
    // A peak at the window's end may be the slope of one outside it.
    if score < settings.min_ncc || best == 0 || best + 1 == scores.len() {
        return Refinement::Unconfirmed;
    }
    let (l, m, r) = (scores[best - 1], score, scores[best + 1]);
    let curvature = l - 2.0 * m + r;
    let sub = if curvature < 0.0 && l.is_finite() && r.is_finite() {
        (0.5 * (l - r) / curvature).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let t = (best as f64 - steps as f64 + sub) * SEARCH_STEP_PX;
    Refinement::Moved([foot[0] + t * dir[0], foot[1] + t * dir[1]])
}

/// The epipolar line in the second view of pixel `p` in the first, for the fundamental matrix
/// `f` mapping the first view's pixels to the second's lines.
pub fn epipolar_line(f: &Matrix3<f64>, p: [f64; 2]) -> Vector3<f64> {
    f * Vector3::new(p[0], p[1], 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth random-looking texture (sums of sines), sampled at continuous coordinates.
    fn texture(x: f64, y: f64) -> f32 {
        let v = 0.5
            + 0.15 * (0.71 * x + 0.23 * y).sin()
            + 0.12 * (0.37 * x - 0.91 * y + 1.0).sin()
            + 0.10 * (1.13 * x + 0.57 * y + 2.0).sin()
            + 0.08 * (-0.29 * x + 1.31 * y + 3.0).sin();
        v as f32
    }

    fn view(shift: [f64; 2]) -> GrayView {
        let mut img = RgbImage::new(80, 60);
        for (x, y, p) in img.enumerate_pixels_mut() {
            let v = texture(x as f64 + 0.5 - shift[0], y as f64 + 0.5 - shift[1]);
            *p = ::image::Rgb([v, v, v]);
        }
        GrayView::new(&img)
    }

    const SETTINGS: RefineSettings = RefineSettings {
        search_px: 2.0,
        min_ncc: 0.8,
    };

    fn moved(r: Refinement) -> [f64; 2] {
        match r {
            Refinement::Moved(p) => p,
            other => panic!("no peak: {other:?}"),
        }
    }

    #[test]
    fn a_sub_pixel_shift_along_the_line_is_found() {
        // The target is the reference moved by (1.37, 0.0): the point at (40, 30) is at
        // (41.37, 30) there. The line is y = 30; the search starts 0.8 px off on both axes.
        let (reference, target) = (view([0.0, 0.0]), view([1.37, 0.0]));
        let line = Vector3::new(0.0, 1.0, -30.0);
        let found = moved(refine_on_line(
            &reference,
            [40.0, 30.0],
            &target,
            [40.6, 30.8],
            &line,
            &SETTINGS,
        ));
        assert!((found[1] - 30.0).abs() < 1e-9, "{found:?}");
        assert!((found[0] - 41.37).abs() < 0.05, "{found:?}");
    }

    #[test]
    fn an_oblique_line_is_searched_along_its_direction() {
        let shift = [0.9, 0.6];
        let (reference, target) = (view([0.0, 0.0]), view(shift));
        // The line through (30 + 0.9, 25 + 0.6) along (3, 2).
        let (px, py) = (30.9, 25.6);
        let line = Vector3::new(2.0, -3.0, -(2.0 * px - 3.0 * py));
        let found = moved(refine_on_line(
            &reference,
            [30.0, 25.0],
            &target,
            [30.0, 25.0],
            &line,
            &SETTINGS,
        ));
        let err = ((found[0] - px).powi(2) + (found[1] - py).powi(2)).sqrt();
        assert!(err < 0.06, "{found:?}");
    }

    #[test]
    fn a_peak_outside_the_window_is_unconfirmed_and_no_texture_untestable() {
        let (reference, target) = (view([0.0, 0.0]), view([4.0, 0.0]));
        let line = Vector3::new(0.0, 1.0, -30.0);
        let at = |r: &GrayView, rp: [f64; 2], t: &GrayView, start: [f64; 2]| {
            refine_on_line(r, rp, t, start, &line, &SETTINGS)
        };
        // The true position is 4 px away, outside a 2 px search.
        assert_eq!(
            at(&reference, [40.0, 30.0], &target, [40.0, 30.0]),
            Refinement::Unconfirmed
        );
        // A textured reference against a flat target: compared, nothing matches.
        let flat = GrayView::new(&RgbImage::from_pixel(80, 60, ::image::Rgb([0.4, 0.4, 0.4])));
        assert_eq!(
            at(&reference, [40.0, 30.0], &flat, [40.0, 30.0]),
            Refinement::Unconfirmed
        );
        // A flat reference, or patches that leave the image: nothing to compare.
        assert_eq!(
            at(&flat, [40.0, 30.0], &target, [40.0, 30.0]),
            Refinement::Untestable
        );
        assert_eq!(
            at(&reference, [2.0, 30.0], &target, [3.0, 30.0]),
            Refinement::Untestable
        );
    }
}
