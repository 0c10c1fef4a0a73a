//! Volume rendering and nerfacto's losses, as burn tensor code (autodiff differentiates them).
//!
//! - weights `wᵢ = Tᵢ (1 − exp(−σᵢδᵢ))`, `Tᵢ = exp(−Σ_{j<i} σⱼδⱼ)` (an exclusive cumsum);
//! - colour `Σ wᵢ cᵢ + (1 − Σ wᵢ) c_last` (nerfstudio's "last_sample" background);
//! - interlevel loss (mip-NeRF 360's proposal loss, nerfstudio's `interlevel_loss`): for each
//!   proposal level, the sum of its weights over the intervals that overlap each final interval
//!   (the outer bound, a difference of cumulative sums gathered at `searchsorted` indices
//!   computed on the host from the detached bins) must cover the final weights;
//!   `mean(max(w − w_outer, 0)² / (w + 1e−7))` with `w` detached;
//! - distortion loss in the spacing coordinate: `Σᵢⱼ wᵢwⱼ|uᵢ − uⱼ| + Σ wᵢ² Δsᵢ / 3`, evaluated in
//!   O(S) as `2 Σᵢ wᵢ (uᵢ Wᵢ − Uᵢ)` with exclusive cumsums `Wᵢ = Σ_{j<i} wⱼ`, `Uᵢ = Σ_{j<i} wⱼuⱼ`;
//! - the expected ray distance of a depth map, on the host from the detached weights: nerfstudio's
//!   `DepthRenderer(method="expected")`, `Σ wᵢ tᵢ / Σ wᵢ` with tᵢ the interval midpoints, clipped
//!   to the sampled range. Normalised by Σ wᵢ rather than completed with the far plane, so a ray
//!   whose weights stop short is not dragged towards 1000 units; the accumulation comes with it
//!   and the depth map counts a ray with too little of it as no surface.

use burn::tensor::{Device, Int, Tensor, TensorData};

use super::sampler::Bins;

fn host2(values: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(values, [rows, cols]), device)
}

/// Exclusive cumulative sum along dim 1.
fn cumsum_exclusive(x: Tensor<2>) -> Tensor<2> {
    x.clone().cumsum(1) - x
}

/// Weights `[R, S]` from densities `[R, S]` and interval lengths `deltas` (host, `[R·S]`).
pub fn weights(density: Tensor<2>, deltas: &[f32]) -> Tensor<2> {
    let [r, s] = density.dims();
    let d = host2(deltas.to_vec(), r, s, &density.device());
    let sd = density * d;
    let transmittance = cumsum_exclusive(sd.clone()).neg().exp();
    let alpha = sd.neg().exp().neg() + 1.0;
    transmittance * alpha
}

/// Composited colour `[R, 3]` from weights `[R, S]` and colours `[R·S, 3]`, with the last
/// sample's colour behind the remaining transmittance.
pub fn composite(weights: Tensor<2>, rgb: Tensor<2>) -> Tensor<2> {
    let [r, s] = weights.dims();
    let rgb = rgb.reshape([r, s, 3]);
    let acc = weights.clone().sum_dim(1); // [R, 1]
    let color = (weights.unsqueeze_dim::<3>(2) * rgb.clone())
        .sum_dim(1)
        .reshape([r, 3]);
    let last = rgb.slice([0..r, s - 1..s, 0..3]).reshape([r, 3]);
    color + last * (acc.neg() + 1.0)
}

/// nerfstudio's `outer` indices for final bins `fine` against envelope bins `env` (edges in
/// spacing): per final interval, the first and last envelope interval it overlaps.
fn outer_indices(fine: &Bins, env: &Bins) -> (Vec<i64>, Vec<i64>) {
    let (n, m) = (fine.n, env.n);
    let mut lo = Vec::with_capacity(fine.rays * n);
    let mut hi = Vec::with_capacity(fine.rays * n);
    for r in 0..fine.rays {
        let f = &fine.s[r * (n + 1)..(r + 1) * (n + 1)];
        let e = &env.s[r * (m + 1)..(r + 1) * (m + 1)];
        let (starts, ends) = (&e[..m], &e[1..]);
        for i in 0..n {
            // searchsorted(side="right") − 1 and searchsorted(side="right"), clamped.
            let a = starts.partition_point(|&x| x <= f[i]) as i64 - 1;
            let b = ends.partition_point(|&x| x <= f[i + 1]) as i64;
            lo.push(a.clamp(0, m as i64 - 1));
            hi.push(b.clamp(0, m as i64 - 1));
        }
    }
    (lo, hi)
}

/// The interlevel loss of one proposal level: `env_weights [R, M]` on `env` bins against the
/// final (detached) weights `fine_weights` (`[R·N]`) on `fine` bins.
pub fn interlevel(
    fine: &Bins,
    fine_weights: &[f32],
    env: &Bins,
    env_weights: Tensor<2>,
) -> Tensor<1> {
    let device = env_weights.device();
    let (r, n) = (fine.rays, fine.n);
    let (lo, hi) = outer_indices(fine, env);
    let lo = Tensor::<2, Int>::from_data(TensorData::new(lo, [r, n]), &device);
    let hi = Tensor::<2, Int>::from_data(TensorData::new(hi, [r, n]), &device);
    let inclusive = env_weights.clone().cumsum(1);
    let exclusive = inclusive.clone() - env_weights;
    let w_outer = inclusive.gather(1, hi) - exclusive.gather(1, lo);
    let w = host2(fine_weights.to_vec(), r, n, &device);
    let excess = (w.clone() - w_outer).clamp_min(0.0);
    (excess.clone() * excess / (w + 1e-7)).mean()
}

/// The distortion loss of weights `[R, S]` on `bins`, averaged over rays.
pub fn distortion(weights: Tensor<2>, bins: &Bins) -> Tensor<1> {
    let device = weights.device();
    let [r, s] = weights.dims();
    let (mid, width) = bins.s_mid_and_width();
    let u = host2(mid, r, s, &device);
    let ds = host2(width, r, s, &device);
    let wu = weights.clone() * u.clone();
    let inter = (weights.clone() * (u * cumsum_exclusive(weights.clone()) - cumsum_exclusive(wu)))
        .sum_dim(1)
        * 2.0;
    let intra = (weights.clone() * weights * ds).sum_dim(1) / 3.0;
    (inter + intra).mean()
}

/// Per ray of `bins`: the expected distance `Σ wᵢ tᵢ / Σ wᵢ` (clipped to the ray's first and
/// last midpoints; the first when Σ wᵢ = 0) and the accumulation `Σ wᵢ`, from `weights`
/// (`[rays · n]`, host).
pub fn expected_distance(weights: &[f32], bins: &Bins) -> Vec<(f32, f32)> {
    let n = bins.n;
    (0..bins.rays)
        .map(|r| {
            let t = &bins.t[r * (n + 1)..(r + 1) * (n + 1)];
            let w = &weights[r * n..(r + 1) * n];
            let mids = t.windows(2).map(|e| 0.5 * (e[0] + e[1]));
            let (acc, wt) = w
                .iter()
                .zip(mids)
                .fold((0.0f32, 0.0f32), |(a, s), (&wi, m)| (a + wi, s + wi * m));
            let (first, last) = (0.5 * (t[0] + t[1]), 0.5 * (t[n - 1] + t[n]));
            let d = if acc > 0.0 { wt / acc } else { first };
            (d.clamp(first, last), acc)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::tensor_values;
    use rand::{Rng, SeedableRng};

    /// The expected distance and accumulation of one ray through a slab of density `sigma`
    /// between distances `from` and `to` (nothing elsewhere), sampled as a render samples.
    fn through_slab(from: f32, to: f32, sigma: f32) -> (f32, f32) {
        let bins = Bins::uniform::<rand_pcg::Pcg64>(1, 512, 0.05, 1000.0, None);
        let density: Vec<f32> = bins
            .t
            .windows(2)
            .map(|e| 0.5 * (e[0] + e[1]))
            .map(|m| if (from..to).contains(&m) { sigma } else { 0.0 })
            .collect();
        let w = weights(host2(density, 1, 512, &Device::flex()), &bins.deltas());
        expected_distance(&tensor_values(w), &bins)[0]
    }

    #[test]
    fn expected_distance_finds_a_slab_at_its_front() {
        // Dense slabs: the weight sits in their first few samples (Δt ≈ 0.016 at t = 2).
        let (d2, acc2) = through_slab(2.0, 2.5, 100.0);
        assert!((acc2 - 1.0).abs() < 1e-3, "accumulation {acc2}");
        assert!((2.0..2.05).contains(&d2), "slab at 2: {d2}");
        let (d5, _) = through_slab(5.0, 6.0, 100.0);
        assert!((5.0..5.15).contains(&d5), "slab at 5: {d5}");
        // A thin haze: little accumulation, the depth still inside the haze.
        let (dh, acch) = through_slab(3.0, 4.0, 0.2);
        assert!((0.1..0.25).contains(&acch), "haze accumulation {acch}");
        assert!((3.0..4.0).contains(&dh), "haze depth {dh}");
        // Empty space: no accumulation.
        assert_eq!(through_slab(2.0, 2.5, 0.0).1, 0.0);
    }

    #[test]
    fn weights_and_colour_match_a_direct_loop() {
        let device = Device::flex();
        let sigma = [0.5f32, 2.0, 0.0, 3.0];
        let delta = [0.1f32, 0.2, 0.3, 0.4];
        let rgb: Vec<f32> = (0..12).map(|i| i as f32 / 12.0).collect();
        let w = weights(host2(sigma.to_vec(), 1, 4, &device), &delta);
        let got = tensor_values(w.clone());
        let mut t = 1.0f32;
        let mut want_c = [0.0f32; 3];
        for i in 0..4 {
            let a = 1.0 - (-sigma[i] * delta[i]).exp();
            assert!((got[i] - t * a).abs() < 1e-6);
            (0..3).for_each(|k| want_c[k] += t * a * rgb[i * 3 + k]);
            t *= 1.0 - a;
        }
        (0..3).for_each(|k| want_c[k] += t * rgb[9 + k]);
        let c = tensor_values(composite(w, host2(rgb, 4, 3, &device)));
        for k in 0..3 {
            assert!((c[k] - want_c[k]).abs() < 1e-6, "{c:?} vs {want_c:?}");
        }
    }

    #[test]
    fn distortion_matches_the_quadratic_form() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let bins = Bins::uniform(3, 7, 0.05, 1000.0, Some(&mut rng));
        let w: Vec<f32> = (0..21).map(|_| rng.random_range(0.0..0.3)).collect();
        let got = tensor_values(distortion(host2(w.clone(), 3, 7, &Device::flex()), &bins))[0];
        let (mid, width) = bins.s_mid_and_width();
        let mut want = 0.0f32;
        for r in 0..3 {
            for i in 0..7 {
                for j in 0..7 {
                    want += w[r * 7 + i] * w[r * 7 + j] * (mid[r * 7 + i] - mid[r * 7 + j]).abs();
                }
                want += w[r * 7 + i] * w[r * 7 + i] * width[r * 7 + i] / 3.0;
            }
        }
        assert!((got - want / 3.0).abs() < 1e-5, "{got} vs {}", want / 3.0);
    }

    #[test]
    fn interlevel_is_zero_when_the_envelope_covers_and_positive_otherwise() {
        let device = Device::flex();
        // Envelope: 2 intervals [0, .5], [.5, 1]; final: 4 intervals of .25.
        let env = Bins {
            rays: 1,
            n: 2,
            s: vec![0.0, 0.5, 1.0],
            t: vec![0.05, 1.0, 1000.0],
        };
        let fine = Bins {
            rays: 1,
            n: 4,
            s: vec![0.0, 0.25, 0.5, 0.75, 1.0],
            t: vec![0.05, 0.5, 1.0, 2.0, 1000.0],
        };
        let fw = [0.1, 0.3, 0.2, 0.2];
        let covered = interlevel(&fine, &fw, &env, host2(vec![0.4, 0.4], 1, 2, &device));
        assert!(tensor_values(covered)[0].abs() < 1e-9);
        // The second envelope interval holds 0.1 < 0.2: each of the last two final intervals
        // exceeds it by 0.1; loss = mean over 4 of 0.1² / 0.2 twice.
        let short = interlevel(&fine, &fw, &env, host2(vec![0.4, 0.1], 1, 2, &device));
        let want = 2.0 * 0.01 / 0.2 / 4.0;
        assert!((tensor_values(short)[0] - want).abs() < 1e-5);
    }
}
