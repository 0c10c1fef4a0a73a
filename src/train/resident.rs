//! The device-resident form of a trainer's parameters and their [`AdamState`], kept on the
//! training device between steps (GPU runs): the NeRF's tensors, or the splat trainer's six
//! parameter groups.
//!
//! On the CPU the trainers keep them in host vectors: uploading them to flex is a copy, and the
//! host Adam loop (`adam::update`, fused and parallel) is cheaper than a dozen burn tensor
//! ops over the same arrays. On a GPU that would move every parameter across the bus twice per
//! step (the tables alone are 4–17 million floats), so there the tensors stay where they are:
//! each step makes autodiff leaves of them, reads back only the loss and one finiteness flag,
//! and applies Adam with tensor ops on the device. It is the same update as the host one
//! (same β, ε, bias correction); the host copy is refreshed only when a checkpoint or the final
//! model is written.

use burn::tensor::{Device, Tensor, TensorData};

use super::adam::{AdamState, BETA1, BETA2};
use crate::compute::tensor_values;

pub struct ResidentParams {
    params: Vec<Tensor<1>>,
    m: Vec<Tensor<1>>,
    v: Vec<Tensor<1>>,
    /// Updates applied to each tensor, as `AdamState::t`.
    pub t: Vec<u64>,
}

fn upload(values: &[Vec<f32>], device: &Device) -> Vec<Tensor<1>> {
    values
        .iter()
        .map(|v| Tensor::<1>::from_data(TensorData::new(v.clone(), [v.len()]), device))
        .collect()
}

impl ResidentParams {
    /// Copies `params` and `adam` onto `device` (a device without autodiff).
    pub fn upload(params: &[Vec<f32>], adam: &AdamState, device: &Device) -> Self {
        Self {
            params: upload(params, device),
            m: upload(&adam.m, device),
            v: upload(&adam.v, device),
            t: adam.t.clone(),
        }
    }

    /// This step's autodiff leaves: tensor `i` tracks its gradient when `track(i)`.
    pub fn leaves(&self, track: impl Fn(usize) -> bool) -> Vec<Tensor<1>> {
        self.params
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let p = p.clone().autodiff();
                if track(i) { p.require_grad() } else { p }
            })
            .collect()
    }

    /// 0 when every gradient is finite, NaN otherwise (`g − g` is NaN exactly for NaN and ±∞),
    /// as a one-element tensor to read back with the loss.
    pub fn non_finite_probe(grads: &[Option<Tensor<1>>], device: &Device) -> Tensor<1> {
        grads
            .iter()
            .flatten()
            .map(|g| (g.clone() - g.clone()).sum())
            .fold(Tensor::<1>::zeros([1], device), |acc, s| acc + s)
    }

    /// Adam on tensor `i` with gradient `grad`.
    pub fn step(&mut self, i: usize, grad: Tensor<1>, lr: f32, eps: f32) {
        self.t[i] += 1;
        let t = self.t[i] as i32;
        let bc1 = 1.0 - BETA1.powi(t);
        let bc2 = 1.0 - BETA2.powi(t);
        let m = self.m[i].clone() * BETA1 + grad.clone() * (1.0 - BETA1);
        let v = self.v[i].clone() * BETA2 + grad.clone() * grad * (1.0 - BETA2);
        let update = (m.clone() / bc1) / ((v.clone() / bc2).sqrt() + eps) * lr;
        self.params[i] = self.params[i].clone() - update;
        self.m[i] = m;
        self.v[i] = v;
    }

    /// Zeros shaped as tensor `i` (the gradient of a tensor the loss did not reach).
    pub fn zeros_like(&self, i: usize) -> Tensor<1> {
        self.params[i].zeros_like()
    }

    /// Copies the parameters and moments back to the host (ε stays as `adam` has it).
    pub fn download(&self, params: &mut [Vec<f32>], adam: &mut AdamState) {
        for (i, p) in self.params.iter().enumerate() {
            params[i] = tensor_values(p.clone());
            adam.m[i] = tensor_values(self.m[i].clone());
            adam.v[i] = tensor_values(self.v[i].clone());
        }
        adam.t.clone_from(&self.t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three steps of the device update give the host update's parameters and moments.
    #[test]
    fn device_adam_is_the_host_update() {
        let device = Device::flex();
        let p0 = vec![vec![0.5f32, -1.0, 2.0, 0.0], vec![3.0f32, -0.25]];
        let grads = [
            vec![vec![0.1f32, -0.2, 0.0, 4.0], vec![1e-3f32, -5.0]],
            vec![vec![-0.3f32, 0.2, 0.5, 1.0], vec![0.0f32, 2.0]],
            vec![vec![0.0f32, 0.7, -0.1, -2.0], vec![0.5f32, 0.5]],
        ];
        let mut host_p = p0.clone();
        let mut host = AdamState::zeros(&p0, 1e-15);
        let mut resident = ResidentParams::upload(&p0, &host, &device);
        for (k, g) in grads.iter().enumerate() {
            let lr = 0.01 / (k + 1) as f32;
            for i in 0..2 {
                host.step_tensor(i, &mut host_p[i], &g[i], lr);
                let gt =
                    Tensor::<1>::from_data(TensorData::new(g[i].clone(), [g[i].len()]), &device);
                resident.step(i, gt, lr, 1e-15);
            }
        }
        let mut dev_p = p0.clone();
        let mut dev = AdamState::zeros(&p0, 1e-15);
        resident.download(&mut dev_p, &mut dev);
        assert_eq!(dev.t, host.t);
        for i in 0..2 {
            for (a, b) in dev_p[i].iter().zip(&host_p[i]) {
                assert!((a - b).abs() < 1e-6, "param {a} vs {b}");
            }
            for (a, b) in dev.v[i].iter().zip(&host.v[i]) {
                assert!((a - b).abs() < 1e-6, "second moment {a} vs {b}");
            }
        }
    }

    #[test]
    fn the_probe_flags_non_finite_gradients() {
        let device = Device::flex();
        let t = |v: Vec<f32>| {
            Some(Tensor::<1>::from_data(
                TensorData::new(v.clone(), [v.len()]),
                &device,
            ))
        };
        let finite = [t(vec![1.0, -2.0]), None, t(vec![3.0])];
        assert_eq!(
            tensor_values(ResidentParams::non_finite_probe(&finite, &device)),
            [0.0]
        );
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let grads = [t(vec![1.0, bad]), t(vec![3.0])];
            let probe = tensor_values(ResidentParams::non_finite_probe(&grads, &device))[0];
            assert!(probe.is_nan(), "{bad}: probe {probe}");
        }
    }
}
