//! Adam, the one optimiser state both trainers keep: per parameter tensor its two moments and
//! its update count, plus ε. The splat trainer's tensors are its six parameter groups (one
//! learning rate each, as gsplat's per-group optimisers), the NeRF's are its hash tables and
//! MLP weights. The counts are per tensor because the NeRF's proposal fields skip the steps
//! between their updates; the splat groups are updated together, so theirs stay equal.
//!
//! The moments are flat like the parameters, so the splat densification prunes and grows them
//! with the same row operations (`retain_rows`, `grow_zero_rows`), and the device-resident form
//! (`resident::ResidentParams`) uploads and downloads them without conversion.

use crate::field::gs::splats::{append_strided, retain_strided};

pub const BETA1: f32 = 0.9;
pub const BETA2: f32 = 0.999;

/// Adam's state for every parameter tensor.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AdamState {
    pub m: Vec<Vec<f32>>,
    pub v: Vec<Vec<f32>>,
    /// Updates applied to each tensor (for bias correction).
    pub t: Vec<u64>,
    pub eps: f32,
}

impl AdamState {
    /// Zeroed moments shaped as `params`.
    pub fn zeros(params: &[Vec<f32>], eps: f32) -> Self {
        Self {
            m: params.iter().map(|p| vec![0.0; p.len()]).collect(),
            v: params.iter().map(|p| vec![0.0; p.len()]).collect(),
            t: vec![0; params.len()],
            eps,
        }
    }

    /// The next update of tensor `i`: `param -= lr · m̂ / (sqrt(v̂) + eps)`.
    pub fn step_tensor(&mut self, i: usize, param: &mut [f32], grad: &[f32], lr: f32) {
        self.t[i] += 1;
        update(
            param,
            &mut self.m[i],
            &mut self.v[i],
            grad,
            lr,
            self.eps,
            self.t[i],
        );
    }

    /// One update of every tensor, tensor `i` with `lrs[i]`.
    pub fn step(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>], lrs: &[f32]) {
        for (i, (param, grad)) in params.iter_mut().zip(grads).enumerate() {
            self.step_tensor(i, param, grad, lrs[i]);
        }
    }

    /// Keeps the rows (tensor `i` holding rows of `strides[i]` floats) whose flag is set.
    pub fn retain_rows(&mut self, strides: &[usize], keep: &[bool]) {
        for (i, &stride) in strides.iter().enumerate() {
            retain_strided(&mut self.m[i], stride, keep);
            retain_strided(&mut self.v[i], stride, keep);
        }
    }

    /// `count` new rows with zero moments, as gsplat does for grown splats.
    pub fn grow_zero_rows(&mut self, strides: &[usize], count: usize) {
        for (i, &stride) in strides.iter().enumerate() {
            let n = count * stride;
            self.m[i].extend(std::iter::repeat_n(0.0, n));
            self.v[i].extend(std::iter::repeat_n(0.0, n));
        }
    }

    /// Copies the moments of the listed rows (unused by the default strategy; kept for
    /// strategies that inherit state).
    pub fn append_row_copies(&mut self, strides: &[usize], indices: &[usize]) {
        for (i, &stride) in strides.iter().enumerate() {
            append_strided(&mut self.m[i], stride, indices);
            append_strided(&mut self.v[i], stride, indices);
        }
    }

    /// Forgets the moments of tensor `i` (after an opacity reset); its count goes on.
    pub fn reset_tensor(&mut self, i: usize) {
        self.m[i].iter_mut().for_each(|v| *v = 0.0);
        self.v[i].iter_mut().for_each(|v| *v = 0.0);
    }
}

/// One Adam update of a flat parameter array, the `t`-th for it (bias correction), in
/// parallel; the host side of both trainers goes through it.
pub fn update(p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], lr: f32, eps: f32, t: u64) {
    use rayon::prelude::*;
    let bc1 = 1.0 - BETA1.powi(t as i32);
    let bc2 = 1.0 - BETA2.powi(t as i32);
    p.par_iter_mut()
        .zip(m.par_iter_mut())
        .zip(v.par_iter_mut())
        .zip(g.par_iter())
        .with_min_len(4096)
        .for_each(|(((p, m), v), &grad)| {
            *m = BETA1 * *m + (1.0 - BETA1) * grad;
            *v = BETA2 * *v + (1.0 - BETA2) * grad * grad;
            let m_hat = *m / bc1;
            let v_hat = *v / bc2;
            *p -= lr * m_hat / (v_hat.sqrt() + eps);
        });
}

/// A learning rate decaying exponentially from `initial` to `initial · final_factor` over
/// `total` steps (gsplat's ExponentialLR with gamma = final_factor^(1/total)).
pub fn exponential_lr(initial: f32, final_factor: f32, step: u64, total: u64) -> f32 {
    let frac = if total == 0 {
        1.0
    } else {
        (step as f32 / total as f32).min(1.0)
    };
    initial * final_factor.powf(frac)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_minimises_a_quadratic_and_first_step_is_lr_sized() {
        let mut params: Vec<Vec<f32>> = [3usize, 3, 4, 1, 3, 45].map(|n| vec![1.0; n]).to_vec();
        let mut adam = AdamState::zeros(&params, 1e-15);
        let lrs = [0.01; 6];
        // First Adam step moves each coordinate by exactly lr (bias-corrected m̂/sqrt(v̂) = ±1).
        let grads: Vec<Vec<f32>> = params
            .iter()
            .map(|p| p.iter().map(|p| 2.0 * p).collect())
            .collect();
        adam.step(&mut params, &grads, &lrs);
        assert!((params[0][0] - 0.99).abs() < 1e-6);
        for _ in 0..2000 {
            let grads: Vec<Vec<f32>> = params
                .iter()
                .map(|p| p.iter().map(|p| 2.0 * p).collect())
                .collect();
            adam.step(&mut params, &grads, &lrs);
        }
        assert_eq!(adam.t, vec![2001; 6]);
        assert!(
            params.iter().flatten().all(|p| p.abs() < 0.02),
            "{:?}",
            params[0]
        );
    }

    #[test]
    fn row_edits_follow_each_tensors_stride() {
        let params = vec![vec![0.0; 6], vec![0.0; 2]];
        let mut adam = AdamState::zeros(&params, 1e-15);
        adam.m[0] = vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        adam.m[1] = vec![7.0, 8.0];
        let strides = [3, 1];
        adam.retain_rows(&strides, &[false, true]);
        assert_eq!(adam.m, vec![vec![4.0, 5.0, 6.0], vec![8.0]]);
        adam.append_row_copies(&strides, &[0]);
        adam.grow_zero_rows(&strides, 1);
        assert_eq!(adam.m[0], [4.0, 5.0, 6.0, 4.0, 5.0, 6.0, 0.0, 0.0, 0.0]);
        assert_eq!(adam.v[1].len(), 3);
        adam.reset_tensor(1);
        assert_eq!(adam.m[1], [0.0; 3]);
    }

    #[test]
    fn schedule_hits_its_end_points() {
        assert!((exponential_lr(1.0, 0.01, 0, 100) - 1.0).abs() < 1e-6);
        assert!((exponential_lr(1.0, 0.01, 50, 100) - 0.1).abs() < 1e-5);
        assert!((exponential_lr(1.0, 0.01, 100, 100) - 0.01).abs() < 1e-6);
    }
}
