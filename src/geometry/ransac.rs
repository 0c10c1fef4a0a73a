//! Robust homography estimation from matches: RANSAC over minimal 4-point samples, adaptive
//! iteration count, refit on all inliers.
//!
//! All the arithmetic happens in one Hartley-normalised frame computed from the whole match set,
//! so minimal samples and the final refit share the conditioning and inlier tests stay in pixels.
//! The failure modes are told apart because the caller reacts differently to each: too few
//! matches or a degenerate configuration means "this pair cannot give a homography", while no
//! consensus means "the matches disagree" (a different scene part, a failed matcher).

use nalgebra::Matrix3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use super::Match;
use super::homography::{
    Homography, dlt_normalised, hartley_normalisation, matrix_conditioning, transform_points,
};

/// RANSAC settings (config section values of the HoMM stage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RansacParams {
    /// Inlier threshold on the transfer error in image B, pixels.
    pub threshold_px: f64,
    /// Upper bound on the number of samples drawn.
    pub max_iterations: usize,
    /// Probability of having drawn at least one all-inlier sample when the adaptive count stops.
    pub confidence: f64,
    /// Seed of the sampler, so a run is reproducible.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            threshold_px: 3.0,
            max_iterations: 2000,
            confidence: 0.995,
            seed: 0,
        }
    }
}

/// A robustly fitted homography and the matches that support it.
#[derive(Clone, Debug, PartialEq)]
pub struct HomographyFit {
    /// Maps image A pixel coordinates to image B.
    pub h: Homography,
    /// One flag per input match.
    pub inliers: Vec<bool>,
    pub num_inliers: usize,
    /// Root-mean-square transfer error of the inliers, pixels.
    pub rms_px: f64,
}

/// Why a point configuration cannot determine a homography.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Degeneracy {
    /// Fewer than four distinct points in image A.
    Coincident,
    /// All points of image A (or every sample drawn) lie on one line.
    Collinear,
    /// A coordinate is NaN or infinite.
    NonFinite,
}

impl std::fmt::Display for Degeneracy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Degeneracy::Coincident => "fewer than four distinct points",
            Degeneracy::Collinear => "the points lie on a line",
            Degeneracy::NonFinite => "a match coordinate is not finite",
        })
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum HomographyError {
    #[error("too few matches for a homography (at least {MIN_MATCHES} needed)")]
    TooFewMatches,
    #[error("degenerate matches: {0}")]
    Degenerate(Degeneracy),
    #[error("the homography that fits the matches is (nearly) singular")]
    NearSingular,
    #[error("no homography is supported by enough matches")]
    NoConsensus,
}

/// A homography has 8 degrees of freedom: four point pairs.
pub const MIN_MATCHES: usize = 4;
/// Below this many inliers (or all matches, when fewer) a model is not considered supported:
/// four inliers are met by any sample, so some redundancy is required.
const MIN_SUPPORT: usize = 8;
/// ... and at least this fraction of the matches must agree.
const MIN_INLIER_RATIO: f64 = 0.1;
/// Smallest-to-largest singular value ratio (normalised frame) below which H is singular.
const MIN_CONDITIONING: f64 = 1e-6;
/// Refits on the inlier set until it stops changing, at most this often.
const MAX_REFITS: usize = 5;

/// Estimates the homography A → B from matches (`m.a` in image A, `m.b` in image B).
pub fn estimate_homography(
    matches: &[Match],
    params: &RansacParams,
) -> Result<HomographyFit, HomographyError> {
    let n = matches.len();
    if n < MIN_MATCHES {
        return Err(HomographyError::TooFewMatches);
    }
    let a: Vec<[f64; 2]> = matches
        .iter()
        .map(|m| [m.a[0] as f64, m.a[1] as f64])
        .collect();
    let b: Vec<[f64; 2]> = matches
        .iter()
        .map(|m| [m.b[0] as f64, m.b[1] as f64])
        .collect();
    if a.iter()
        .chain(&b)
        .any(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return Err(HomographyError::Degenerate(Degeneracy::NonFinite));
    }
    check_spread(&a)?;
    let ta =
        hartley_normalisation(&a).ok_or(HomographyError::Degenerate(Degeneracy::Coincident))?;
    // B collapsing to a point is not a configuration error of the input image but a map that
    // destroys the plane: report it as singular.
    let tb = hartley_normalisation(&b).ok_or(HomographyError::NearSingular)?;
    let tb_inv = tb.try_inverse().ok_or(HomographyError::NearSingular)?;
    let an = transform_points(&ta, &a);
    let bn = transform_points(&tb, &b);
    let to_pixels = |hn: &Matrix3<f64>| Homography::from_matrix(tb_inv * hn * ta);
    let threshold2 = params.threshold_px * params.threshold_px;

    let mut rng = Pcg64::seed_from_u64(params.seed);
    let mut best: Option<(usize, Homography)> = None;
    let mut needed_iterations = params.max_iterations;
    let (mut degenerate_samples, mut singular_samples) = (0usize, 0usize);
    let mut iteration = 0;
    let mut inlier_flags = vec![false; n];
    while iteration < needed_iterations.min(params.max_iterations) {
        iteration += 1;
        let sample = rand::seq::index::sample(&mut rng, n, MIN_MATCHES).into_vec();
        let sa: Vec<[f64; 2]> = sample.iter().map(|&i| an[i]).collect();
        if sample_is_degenerate(&sa) {
            degenerate_samples += 1;
            continue;
        }
        let sb: Vec<[f64; 2]> = sample.iter().map(|&i| bn[i]).collect();
        let Some(hn) = dlt_normalised(&sa, &sb) else {
            degenerate_samples += 1;
            continue;
        };
        if matrix_conditioning(&hn) < MIN_CONDITIONING {
            singular_samples += 1;
            continue;
        }
        let Some(h) = to_pixels(&hn) else {
            singular_samples += 1;
            continue;
        };
        let count = mark_inliers(&h, &a, &b, threshold2, &mut inlier_flags);
        if best.as_ref().is_none_or(|(c, _)| count > *c) {
            best = Some((count, h));
            needed_iterations = adaptive_iterations(count, n, params.confidence);
        }
    }
    let Some((_, mut h)) = best else {
        return Err(if singular_samples > 0 || degenerate_samples == 0 {
            HomographyError::NearSingular
        } else {
            HomographyError::Degenerate(Degeneracy::Collinear)
        });
    };

    let mut num_inliers = mark_inliers(&h, &a, &b, threshold2, &mut inlier_flags);
    for _ in 0..MAX_REFITS {
        let (ia, ib): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (0..n)
            .filter(|&i| inlier_flags[i])
            .map(|i| (an[i], bn[i]))
            .unzip();
        let Some(hn) = dlt_normalised(&ia, &ib) else {
            break;
        };
        if matrix_conditioning(&hn) < MIN_CONDITIONING {
            return Err(HomographyError::NearSingular);
        }
        let Some(refit) = to_pixels(&hn) else { break };
        let mut flags = vec![false; n];
        let count = mark_inliers(&refit, &a, &b, threshold2, &mut flags);
        if count < num_inliers {
            break;
        }
        let unchanged = flags == inlier_flags;
        (h, inlier_flags, num_inliers) = (refit, flags, count);
        if unchanged {
            break;
        }
    }

    let needed = MIN_SUPPORT
        .min(n)
        .max((MIN_INLIER_RATIO * n as f64).ceil() as usize);
    if num_inliers < needed {
        return Err(HomographyError::NoConsensus);
    }
    let sum2: f64 = (0..n)
        .filter(|&i| inlier_flags[i])
        .map(|i| transfer_error2(&h, a[i], b[i]))
        .sum();
    Ok(HomographyFit {
        h,
        inliers: inlier_flags,
        num_inliers,
        rms_px: (sum2 / num_inliers as f64).sqrt(),
    })
}

/// Squared transfer error in image B; infinite when A's point maps to infinity.
fn transfer_error2(h: &Homography, a: [f64; 2], b: [f64; 2]) -> f64 {
    match h.apply(a[0], a[1]) {
        Some((u, v)) => (u - b[0]).powi(2) + (v - b[1]).powi(2),
        None => f64::INFINITY,
    }
}

fn mark_inliers(
    h: &Homography,
    a: &[[f64; 2]],
    b: &[[f64; 2]],
    threshold2: f64,
    flags: &mut [bool],
) -> usize {
    let mut count = 0;
    for i in 0..a.len() {
        flags[i] = transfer_error2(h, a[i], b[i]) <= threshold2;
        count += flags[i] as usize;
    }
    count
}

/// Samples needed so that, with inlier ratio `count / n`, an all-inlier sample has been drawn
/// with probability `confidence`.
fn adaptive_iterations(count: usize, n: usize, confidence: f64) -> usize {
    let w = count as f64 / n as f64;
    let p_good = w.powi(MIN_MATCHES as i32);
    if p_good >= 1.0 {
        return 1;
    }
    if p_good <= 0.0 {
        return usize::MAX;
    }
    let k = (1.0 - confidence.clamp(0.0, 1.0 - 1e-12)).ln() / (1.0 - p_good).ln();
    if k.is_finite() {
        k.ceil().max(1.0) as usize
    } else {
        usize::MAX
    }
}

/// Rejects whole inputs that cannot determine a homography, so RANSAC does not spend its
/// iterations discovering it: fewer than four distinct points, or all on one line.
fn check_spread(a: &[[f64; 2]]) -> Result<(), HomographyError> {
    let mut distinct: Vec<[f64; 2]> = Vec::with_capacity(MIN_MATCHES);
    for p in a {
        if distinct
            .iter()
            .all(|q| (q[0] - p[0]).abs() > 1e-9 || (q[1] - p[1]).abs() > 1e-9)
        {
            distinct.push(*p);
            if distinct.len() == MIN_MATCHES {
                break;
            }
        }
    }
    if distinct.len() < MIN_MATCHES {
        return Err(HomographyError::Degenerate(Degeneracy::Coincident));
    }
    // Collinear when the scatter matrix has a (relatively) zero eigenvalue.
    let n = a.len() as f64;
    let (mx, my) = (
        a.iter().map(|p| p[0]).sum::<f64>() / n,
        a.iter().map(|p| p[1]).sum::<f64>() / n,
    );
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in a {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let trace = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = ((trace * trace / 4.0) - det).max(0.0).sqrt();
    let (small, large) = (trace / 2.0 - disc, trace / 2.0 + disc);
    if small <= 1e-10 * large {
        return Err(HomographyError::Degenerate(Degeneracy::Collinear));
    }
    Ok(())
}

/// A minimal sample is degenerate when two points coincide or three are (nearly) collinear: the
/// DLT then has a family of solutions and RANSAC would score an arbitrary one.
fn sample_is_degenerate(s: &[[f64; 2]]) -> bool {
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            for k in j + 1..s.len() {
                let (p, q, r) = (s[i], s[j], s[k]);
                let cross = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
                // Normalised frame: typical distances are ~1, so an absolute tolerance works.
                if cross.abs() < 1e-6 {
                    return true;
                }
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn truth() -> Homography {
        Homography::from_matrix(Matrix3::new(
            0.98, 0.05, 20.0, -0.03, 1.02, -11.0, 1.5e-4, -8e-5, 1.0,
        ))
        .unwrap()
    }

    fn matches_for(
        h: &Homography,
        n: usize,
        outlier_ratio: f64,
        noise: f64,
        seed: u64,
    ) -> Vec<Match> {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let (x, y) = (rng.random_range(0.0..1008.0), rng.random_range(0.0..567.0));
                let (u, v) = if (i as f64) < outlier_ratio * n as f64 {
                    (rng.random_range(0.0..1008.0), rng.random_range(0.0..567.0))
                } else {
                    let (u, v) = h.apply(x, y).unwrap();
                    (
                        u + rng.random_range(-noise..=noise),
                        v + rng.random_range(-noise..=noise),
                    )
                };
                Match {
                    a: [x as f32, y as f32],
                    b: [u as f32, v as f32],
                    score: 1.0,
                }
            })
            .collect()
    }

    fn max_corner_error(h: &Homography, g: &Homography) -> f64 {
        [
            (0.0, 0.0),
            (1008.0, 0.0),
            (0.0, 567.0),
            (1008.0, 567.0),
            (504.0, 283.0),
        ]
        .iter()
        .map(|&(x, y)| {
            let (u, v) = h.apply(x, y).unwrap();
            let (p, q) = g.apply(x, y).unwrap();
            (u - p).hypot(v - q)
        })
        .fold(0.0, f64::max)
    }

    #[test]
    fn recovers_homography_with_outliers_and_noise() {
        let h = truth();
        let matches = matches_for(&h, 300, 0.4, 0.5, 7);
        let fit = estimate_homography(&matches, &RansacParams::default()).unwrap();
        assert!(max_corner_error(&fit.h, &h) < 1.0, "{fit:?}");
        // Every inlier flag on a true match (within 3 px by construction), none on most outliers.
        let true_found = fit.inliers[120..].iter().filter(|&&f| f).count();
        assert!(true_found >= 175, "found {true_found} of 180 true matches");
        assert!(fit.num_inliers <= 180 + 5);
        assert!(fit.rms_px < 0.8, "rms {}", fit.rms_px);
    }

    #[test]
    fn same_seed_same_result() {
        let matches = matches_for(&truth(), 100, 0.3, 0.3, 3);
        let p = RansacParams::default();
        assert_eq!(
            estimate_homography(&matches, &p).unwrap(),
            estimate_homography(&matches, &p).unwrap()
        );
    }

    #[test]
    fn too_few_matches() {
        let matches = matches_for(&truth(), 3, 0.0, 0.0, 1);
        assert_eq!(
            estimate_homography(&matches, &RansacParams::default()),
            Err(HomographyError::TooFewMatches)
        );
    }

    fn m(a: [f32; 2], b: [f32; 2]) -> Match {
        Match { a, b, score: 1.0 }
    }

    #[test]
    fn collinear_and_coincident_sources_are_degenerate() {
        let line: Vec<Match> = (0..20)
            .map(|i| {
                m(
                    [i as f32 * 10.0, i as f32 * 5.0 + 3.0],
                    [i as f32, (i * i) as f32],
                )
            })
            .collect();
        assert_eq!(
            estimate_homography(&line, &RansacParams::default()),
            Err(HomographyError::Degenerate(Degeneracy::Collinear))
        );
        let same: Vec<Match> = (0..20)
            .map(|i| m([5.0 + (i % 3) as f32, 7.0], [i as f32, (i * i) as f32]))
            .collect();
        assert_eq!(
            estimate_homography(&same, &RansacParams::default()),
            Err(HomographyError::Degenerate(Degeneracy::Coincident))
        );
        let nan = vec![m([f32::NAN, 0.0], [0.0, 0.0]); 5];
        assert_eq!(
            estimate_homography(&nan, &RansacParams::default()),
            Err(HomographyError::Degenerate(Degeneracy::NonFinite))
        );
    }

    #[test]
    fn collapsing_target_is_near_singular() {
        // A spread out in the plane, B all on one line: only a rank-2 map fits.
        let mut rng = Pcg64::seed_from_u64(5);
        let onto_line: Vec<Match> = (0..30)
            .map(|_| {
                let (x, y): (f32, f32) =
                    (rng.random_range(0.0..500.0), rng.random_range(0.0..400.0));
                m([x, y], [x + y, 2.0 * (x + y) + 1.0])
            })
            .collect();
        assert_eq!(
            estimate_homography(&onto_line, &RansacParams::default()),
            Err(HomographyError::NearSingular)
        );
    }

    #[test]
    fn random_matches_have_no_consensus() {
        let matches = matches_for(&truth(), 200, 1.0, 0.0, 11);
        assert_eq!(
            estimate_homography(&matches, &RansacParams::default()),
            Err(HomographyError::NoConsensus)
        );
    }

    #[test]
    fn adaptive_count_matches_formula() {
        // w = 0.5: 1 - 0.5^4 = 0.9375; ln(0.005)/ln(0.9375) = 82.1 → 83.
        assert_eq!(adaptive_iterations(50, 100, 0.995), 83);
        assert_eq!(adaptive_iterations(100, 100, 0.995), 1);
        assert_eq!(adaptive_iterations(0, 100, 0.995), usize::MAX);
    }
}
