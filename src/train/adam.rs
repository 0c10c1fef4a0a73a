//! Adam over the splat parameter groups, one learning rate per group (as gsplat's per-group
//! optimisers), with the moments stored in the same flat per-group layout as the parameters so
//! densification can prune and grow them with the same row operations.

use crate::field::gs::splats::{Group, GroupData, append_strided, retain_strided};

pub const BETA1: f32 = 0.9;
pub const BETA2: f32 = 0.999;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Adam {
    pub m: GroupData,
    pub v: GroupData,
    /// Updates applied so far (for bias correction).
    pub t: u64,
    pub eps: f32,
}

impl Adam {
    /// Zeroed moments for `n` splats.
    pub fn new(n: usize, eps: f32) -> Self {
        let mut a = Adam {
            eps,
            ..Default::default()
        };
        for g in Group::ALL {
            a.m[g.index()] = vec![0.0; n * g.stride()];
            a.v[g.index()] = vec![0.0; n * g.stride()];
        }
        a
    }

    /// One step: `params[g] -= lr[g] · m̂ / (sqrt(v̂) + eps)`.
    pub fn step(&mut self, params: &mut GroupData, grads: &GroupData, lrs: &[f32; 6]) {
        self.t += 1;
        for g in Group::ALL {
            let i = g.index();
            update(
                &mut params[i],
                &mut self.m[i],
                &mut self.v[i],
                &grads[i],
                lrs[i],
                self.eps,
                self.t,
            );
        }
    }

    pub fn retain(&mut self, keep: &[bool]) {
        for g in Group::ALL {
            retain_strided(&mut self.m[g.index()], g.stride(), keep);
            retain_strided(&mut self.v[g.index()], g.stride(), keep);
        }
    }

    /// New splats start with zero moments, as gsplat does for grown splats.
    pub fn grow_zeros(&mut self, count: usize) {
        for g in Group::ALL {
            let n = count * g.stride();
            self.m[g.index()].extend(std::iter::repeat_n(0.0, n));
            self.v[g.index()].extend(std::iter::repeat_n(0.0, n));
        }
    }

    /// Copies the moments of the listed splats (unused by the default strategy; kept for
    /// strategies that inherit state).
    pub fn append_copies(&mut self, indices: &[usize]) {
        for g in Group::ALL {
            append_strided(&mut self.m[g.index()], g.stride(), indices);
            append_strided(&mut self.v[g.index()], g.stride(), indices);
        }
    }

    /// Forgets the moments of one group (after an opacity reset).
    pub fn reset_group(&mut self, g: Group) {
        self.m[g.index()].iter_mut().for_each(|v| *v = 0.0);
        self.v[g.index()].iter_mut().for_each(|v| *v = 0.0);
    }
}

/// One Adam update of a flat parameter array, the `t`-th for it (bias correction), in
/// parallel; the splat groups and the NeRF's tensors both go through it.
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

/// The means' learning rate decays exponentially from `initial` to `initial · final_factor`
/// over `total` steps (gsplat's ExponentialLR with gamma = final_factor^(1/total)).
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
        let mut params: GroupData = Default::default();
        let mut adam = Adam::new(1, 1e-15);
        for g in Group::ALL {
            params[g.index()] = vec![1.0; g.stride()];
        }
        let lrs = [0.01; 6];
        // First Adam step moves each coordinate by exactly lr (bias-corrected m̂/sqrt(v̂) = ±1).
        let grads: GroupData = std::array::from_fn(|i| params[i].iter().map(|p| 2.0 * p).collect());
        adam.step(&mut params, &grads, &lrs);
        assert!((params[0][0] - 0.99).abs() < 1e-6);
        for _ in 0..2000 {
            let grads: GroupData =
                std::array::from_fn(|i| params[i].iter().map(|p| 2.0 * p).collect());
            adam.step(&mut params, &grads, &lrs);
        }
        assert!(
            params.iter().flatten().all(|p| p.abs() < 0.02),
            "{:?}",
            params[0]
        );
    }

    #[test]
    fn schedule_hits_its_end_points() {
        assert!((exponential_lr(1.0, 0.01, 0, 100) - 1.0).abs() < 1e-6);
        assert!((exponential_lr(1.0, 0.01, 50, 100) - 0.1).abs() < 1e-5);
        assert!((exponential_lr(1.0, 0.01, 100, 100) - 0.01).abs() < 1e-6);
    }
}
