//! Gaussian mixtures over RGB colour: the foreground and background models of the graph cut.
//!
//! Full 3×3 covariances, because object and background colours are often separated along a
//! diagonal of RGB (shading changes all channels together) that diagonal covariances would blur.
//! Fitting is k-means for the start (deterministic: seeds from luminance quantiles, so the same
//! prompt always gives the same mask) and a few EM steps; samples are subsampled to a fixed
//! budget so the fit costs the same for a small and a large object.

use nalgebra::{Matrix3, Vector3};

/// Variance floor, in (RGB units)²: keeps a flat-coloured region from giving a singular model.
const VARIANCE_FLOOR: f64 = 2e-4;
const MAX_SAMPLES: usize = 3000;

#[derive(Clone, Debug)]
struct Component {
    weight: f64,
    mean: Vector3<f64>,
    inv_cov: Matrix3<f64>,
    /// log(weight) − ½ log det(2π Σ).
    log_norm: f64,
}

#[derive(Clone, Debug)]
pub struct ColourModel {
    components: Vec<Component>,
}

impl ColourModel {
    /// Fits `k` components to `samples`; `None` when there are no samples.
    pub fn fit(samples: &[[f32; 3]], k: usize) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        let stride = samples.len().div_ceil(MAX_SAMPLES).max(1);
        let xs: Vec<Vector3<f64>> = samples
            .iter()
            .step_by(stride)
            .map(|s| Vector3::new(s[0] as f64, s[1] as f64, s[2] as f64))
            .collect();
        let k = k.clamp(1, xs.len());
        let mut means = quantile_seeds(&xs, k);
        let mut assign = vec![0usize; xs.len()];
        for _ in 0..6 {
            for (a, x) in assign.iter_mut().zip(&xs) {
                *a = nearest(&means, x);
            }
            let mut sums = vec![(Vector3::zeros(), 0usize); k];
            for (a, x) in assign.iter().zip(&xs) {
                sums[*a].0 += x;
                sums[*a].1 += 1;
            }
            for (m, (s, n)) in means.iter_mut().zip(&sums) {
                if *n > 0 {
                    *m = s / *n as f64;
                }
            }
        }
        // Responsibilities start hard (from k-means) and become soft with EM.
        let mut resp: Vec<Vec<f64>> = assign
            .iter()
            .map(|&a| (0..k).map(|j| (j == a) as u8 as f64).collect())
            .collect();
        let mut model = Self::m_step(&xs, &resp, k);
        for _ in 0..3 {
            for (r, x) in resp.iter_mut().zip(&xs) {
                let logs: Vec<f64> = model.components.iter().map(|c| c.log_density(x)).collect();
                let max = logs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let total: f64 = logs.iter().map(|l| (l - max).exp()).sum();
                for (rj, l) in r.iter_mut().zip(&logs) {
                    *rj = (l - max).exp() / total;
                }
            }
            model = Self::m_step(&xs, &resp, k);
        }
        Some(model)
    }

    fn m_step(xs: &[Vector3<f64>], resp: &[Vec<f64>], k: usize) -> Self {
        let n = xs.len() as f64;
        let mut components = Vec::with_capacity(k);
        for j in 0..k {
            let nj: f64 = resp.iter().map(|r| r[j]).sum();
            if nj < 1e-6 {
                continue;
            }
            let mean = xs
                .iter()
                .zip(resp)
                .fold(Vector3::zeros(), |acc, (x, r)| acc + x * r[j])
                / nj;
            let mut cov = xs.iter().zip(resp).fold(Matrix3::zeros(), |acc, (x, r)| {
                let d = x - mean;
                acc + d * d.transpose() * r[j]
            }) / nj;
            cov += Matrix3::identity() * VARIANCE_FLOOR;
            let det = cov.determinant().max(1e-300);
            let inv_cov = cov
                .try_inverse()
                .unwrap_or_else(|| Matrix3::identity() / VARIANCE_FLOOR);
            let weight = nj / n;
            let log_norm = weight.ln() - 0.5 * ((2.0 * std::f64::consts::PI).powi(3) * det).ln();
            components.push(Component {
                weight,
                mean,
                inv_cov,
                log_norm,
            });
        }
        Self { components }
    }

    /// −log p(colour), the data cost of giving a pixel of this colour this model's label.
    pub fn neg_log_likelihood(&self, c: [f32; 3]) -> f64 {
        let x = Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        let logs = self.components.iter().map(|comp| comp.log_density(&x));
        let max = logs.clone().fold(f64::NEG_INFINITY, f64::max);
        let total: f64 = logs.map(|l| (l - max).exp()).sum();
        -(max + total.ln())
    }

    pub fn num_components(&self) -> usize {
        self.components.len()
    }

    pub fn total_weight(&self) -> f64 {
        self.components.iter().map(|c| c.weight).sum()
    }
}

impl Component {
    /// log(weight · N(x; mean, cov)).
    fn log_density(&self, x: &Vector3<f64>) -> f64 {
        let d = x - self.mean;
        self.log_norm - 0.5 * (d.transpose() * self.inv_cov * d)[0]
    }
}

fn quantile_seeds(xs: &[Vector3<f64>], k: usize) -> Vec<Vector3<f64>> {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&a, &b| xs[a].sum().total_cmp(&xs[b].sum()));
    (0..k)
        .map(|j| xs[order[(2 * j + 1) * xs.len() / (2 * k)]])
        .collect()
}

fn nearest(means: &[Vector3<f64>], x: &Vector3<f64>) -> usize {
    means
        .iter()
        .enumerate()
        .min_by(|a, b| {
            (a.1 - x)
                .norm_squared()
                .total_cmp(&(b.1 - x).norm_squared())
        })
        .map_or(0, |(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_gaussian_matches_closed_form_density() {
        // Samples on a symmetric grid around (0.5, 0.3, 0.2) with known per-axis variance.
        let mut s = Vec::new();
        for dx in [-0.1f32, 0.0, 0.1] {
            for dy in [-0.1f32, 0.0, 0.1] {
                for dz in [-0.1f32, 0.0, 0.1] {
                    s.push([0.5 + dx, 0.3 + dy, 0.2 + dz]);
                }
            }
        }
        let m = ColourModel::fit(&s, 1).unwrap();
        let var = 0.02f64 / 3.0 + VARIANCE_FLOOR; // mean of {0.01, 0, 0.01}
        let expected_at_mean = 1.5 * (2.0 * std::f64::consts::PI * var).ln();
        let got = m.neg_log_likelihood([0.5, 0.3, 0.2]);
        assert!(
            (got - expected_at_mean).abs() < 1e-3,
            "{got} vs {expected_at_mean}"
        );
        assert!((m.total_weight() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn two_colour_mixture_prefers_its_own_colours() {
        let red: Vec<[f32; 3]> = (0..200)
            .map(|i| [0.9, 0.1 + (i % 5) as f32 * 0.01, 0.1])
            .collect();
        let blue: Vec<[f32; 3]> = (0..200)
            .map(|i| [0.1, 0.1, 0.8 + (i % 7) as f32 * 0.01])
            .collect();
        let both: Vec<[f32; 3]> = red.iter().chain(&blue).copied().collect();
        let m = ColourModel::fit(&both, 2).unwrap();
        assert_eq!(m.num_components(), 2);
        let only_red = ColourModel::fit(&red, 3).unwrap();
        // The red model explains red far better than blue; the mixture explains both.
        assert!(
            only_red.neg_log_likelihood([0.1, 0.1, 0.85])
                > only_red.neg_log_likelihood([0.9, 0.12, 0.1]) + 10.0
        );
        assert!(
            m.neg_log_likelihood([0.1, 0.1, 0.85]) < only_red.neg_log_likelihood([0.1, 0.1, 0.85])
        );
        assert!(ColourModel::fit(&[], 3).is_none());
    }
}
