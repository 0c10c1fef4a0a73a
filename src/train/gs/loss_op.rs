//! The photometric loss as a burn custom operation whose backward is the hand-written gradient
//! of [`photometric_loss`].
//!
//! The loss exists twice on purpose: [`photometric_loss_tensor`] is plain burn tensor code
//! (backend-agnostic, differentiated by burn), and this op runs hand-written kernels: on flex
//! the CPU version of `loss.rs`, and, built with `--features gpu`, on `Cube` (wgpu) the CubeCL
//! kernels of `loss_gpu.rs`. Training uses the op because on flex burn's depthwise `conv2d`
//! backward made the SSIM gradient cost ~600 ms per 504×378 step against ~40 ms here
//! (benches/gs_step.rs), and on the GPU the tensor version is some thirty launches and autodiff
//! nodes where the kernels are seven and one; the tests check all three against each other and
//! the CPU one against finite differences.
//!
//! [`photometric_loss_tensor`]: super::loss::photometric_loss_tensor

use std::sync::Arc;

use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients as AutodiffGradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, TensorMetadata, backend_extension};
use burn::tensor::{Tensor, TensorData};

use super::loss::photometric_loss;
use crate::compute::tensors::flex_values as values;

#[backend_extension(Flex, Cube: cfg(feature = "gpu"), Autodiff)]
pub trait PhotometricLossOps: Backend {
    /// `(1 − λ)·L1 + λ·(1 − SSIM)` of `render` against `target` (both `[H, W, 3]`), over the
    /// pixels `valid` (`[H, W, 1]`, 1 where a pixel counts) keeps when `masked`, else over all
    /// (`valid` is then not read: burn's extensions take no optional tensors). Returns `[1]`;
    /// differentiable in `render` only.
    fn photometric_loss_op(
        render: FloatTensor<Self>,
        target: FloatTensor<Self>,
        valid: FloatTensor<Self>,
        masked: bool,
        ssim_lambda: f32,
    ) -> FloatTensor<Self>;
}

/// The two kernels of one device: the loss with what its gradient needs, and the gradient. The
/// autodiff node is written once over this trait, so each device adds only its kernels.
pub trait LossKernels: Backend {
    type State: Clone + Send + Sync + std::fmt::Debug + 'static;

    /// The loss `[1]` (see [`PhotometricLossOps::photometric_loss_op`]; `valid` `None`: every
    /// pixel counts) and the state for [`LossKernels::loss_backward`].
    fn loss_forward(
        render: FloatTensor<Self>,
        target: FloatTensor<Self>,
        valid: Option<FloatTensor<Self>>,
        ssim_lambda: f32,
    ) -> (FloatTensor<Self>, Self::State);

    /// ∂loss/∂render `[H, W, 3]` for the loss's upstream gradient `[1]`.
    fn loss_backward(state: &Self::State, upstream: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// On flex the CPU loss computes the gradient with the value: the state is ∂loss/∂render and
/// the render's shape.
impl LossKernels for Flex {
    type State = Arc<(Vec<f32>, Vec<usize>)>;

    fn loss_forward(
        render: FlexTensor,
        target: FlexTensor,
        valid: Option<FlexTensor>,
        ssim_lambda: f32,
    ) -> (FlexTensor, Self::State) {
        let shape = render.shape().to_vec();
        let (h, w) = (shape[0], shape[1]);
        let ignore: Option<Vec<bool>> = valid.map(|v| values(v).iter().map(|&f| f < 0.5).collect());
        let out = photometric_loss(
            &values(render),
            &values(target),
            ignore.as_deref(),
            w,
            h,
            ssim_lambda,
        );
        let loss = FlexTensor::from_data(TensorData::new(vec![out.loss], [1]));
        (loss, Arc::new((out.d_render, shape)))
    }

    fn loss_backward(state: &Self::State, upstream: FlexTensor) -> FlexTensor {
        let upstream = values(upstream)[0];
        let (d_render, shape) = &**state;
        let scaled: Vec<f32> = d_render.iter().map(|g| g * upstream).collect();
        FlexTensor::from_data(TensorData::new(scaled, shape.clone()))
    }
}

#[cfg(feature = "gpu")]
impl LossKernels for burn::backend::Cube {
    type State = Arc<super::loss_gpu::LossState>;

    fn loss_forward(
        render: FloatTensor<Self>,
        target: FloatTensor<Self>,
        valid: Option<FloatTensor<Self>>,
        ssim_lambda: f32,
    ) -> (FloatTensor<Self>, Self::State) {
        let (loss, state) = super::loss_gpu::forward(render, target, valid, ssim_lambda);
        (loss, Arc::new(state))
    }

    fn loss_backward(state: &Self::State, upstream: FloatTensor<Self>) -> FloatTensor<Self> {
        super::loss_gpu::backward(state, upstream)
    }
}

impl PhotometricLossOps for Flex {
    fn photometric_loss_op(
        render: FloatTensor<Self>,
        target: FloatTensor<Self>,
        valid: FloatTensor<Self>,
        masked: bool,
        ssim_lambda: f32,
    ) -> FloatTensor<Self> {
        Self::loss_forward(render, target, masked.then_some(valid), ssim_lambda).0
    }
}

#[cfg(feature = "gpu")]
impl PhotometricLossOps for burn::backend::Cube {
    fn photometric_loss_op(
        render: FloatTensor<Self>,
        target: FloatTensor<Self>,
        valid: FloatTensor<Self>,
        masked: bool,
        ssim_lambda: f32,
    ) -> FloatTensor<Self> {
        Self::loss_forward(render, target, masked.then_some(valid), ssim_lambda).0
    }
}

#[derive(Debug)]
struct LossBackward;

impl<B: LossKernels> Backward<B, 2> for LossBackward {
    type State = B::State;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut AutodiffGradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let upstream = grads.consume::<B>(&ops.node);
        let [render, _target] = ops.parents;
        if let Some(node) = render {
            grads.register::<B>(node.id, B::loss_backward(&ops.state, upstream));
        }
    }
}

impl<B: LossKernels, C: CheckpointStrategy> PhotometricLossOps for Autodiff<B, C> {
    fn photometric_loss_op(
        render: FloatTensor<Self>,
        target: FloatTensor<Self>,
        valid: FloatTensor<Self>,
        masked: bool,
        ssim_lambda: f32,
    ) -> FloatTensor<Self> {
        let guards = [render.node(), target.node()];
        let (loss, state) = B::loss_forward(
            render.into_primitive(),
            target.into_primitive(),
            masked.then(|| valid.into_primitive()),
            ssim_lambda,
        );
        match LossBackward.prepare::<C>(guards).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish(state, loss),
            OpsKind::UnTracked(prep) => prep.finish(loss),
        }
    }
}

/// The loss through the op, as a tensor (see the trait); `valid` as there.
pub fn photometric_loss_fast(
    render: Tensor<3>,
    target: Tensor<3>,
    valid: Option<Tensor<3>>,
    ssim_lambda: f32,
) -> Tensor<1> {
    let masked = valid.is_some();
    let valid = valid.unwrap_or_else(|| target.clone());
    Tensor::<1>::from_dispatch(
        <burn::backend::Dispatch as PhotometricLossOps>::photometric_loss_op(
            render.into_dispatch(),
            target.into_dispatch(),
            valid.into_dispatch(),
            masked,
            ssim_lambda,
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::tensor_values as values;
    use crate::train::gs::loss::photometric_loss_tensor;
    use burn::tensor::Device;
    use rand::{Rng, SeedableRng};

    /// The op's value and gradient against the pure-burn loss differentiated by burn, on
    /// random images with a mask (which in turn is checked against finite differences).
    #[test]
    fn op_matches_the_burn_tensor_loss() {
        let (h, w) = (13, 17);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        let x: Vec<f32> = (0..h * w * 3)
            .map(|_| rng.random_range(0.05..0.95))
            .collect();
        let y: Vec<f32> = (0..h * w * 3)
            .map(|_| rng.random_range(0.05..0.95))
            .collect();
        let ignore: Vec<bool> = (0..h * w).map(|p| p % 6 == 1).collect();
        let valid: Vec<f32> = ignore.iter().map(|&i| if i { 0.0 } else { 1.0 }).collect();
        let ad = Device::flex().autodiff();
        let make = |v: &[f32], c: usize| {
            Tensor::<3>::from_data(TensorData::new(v.to_vec(), [h, w, c]), &ad)
        };
        let (xa, xb) = (make(&x, 3).require_grad(), make(&x, 3).require_grad());
        let fast = photometric_loss_fast(xa.clone(), make(&y, 3), Some(make(&valid, 1)), 0.2);
        let plain = photometric_loss_tensor(xb.clone(), make(&y, 3), Some(make(&valid, 1)), 0.2);
        let (lf, lp) = (values(fast.clone())[0], values(plain.clone())[0]);
        assert!((lf - lp).abs() < 1e-5, "{lf} vs {lp}");
        let (gf, gp) = (
            values(xa.grad(&(fast * 2.0).backward()).unwrap()),
            values(xb.grad(&(plain * 2.0).backward()).unwrap()),
        );
        let scale = gp.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(scale > 0.0);
        for (a, b) in gf.iter().zip(&gp) {
            assert!((a - b).abs() < 1e-3 * scale, "{a} vs {b}");
        }
    }
}

/// The op on `Cube`, i.e. the kernels of `loss_gpu.rs`, against the hand-written CPU loss
/// (`loss.rs`, itself checked against finite differences and against burn's autodiff of the
/// tensor version), on whatever adapter `--device gpu` finds: Mesa's lavapipe on machines
/// without a GPU. They sit with the op, not the kernels, so the kernels' file does not import
/// the op that calls them; the name keeps `scripts/gpu_bench.sh`'s `loss_gpu` filter working.
#[cfg(all(test, feature = "gpu"))]
mod loss_gpu_tests {
    use burn::tensor::{Tensor, TensorData};
    use rand::{Rng, SeedableRng};

    use super::photometric_loss_fast;
    use crate::compute::tensor_values;
    use crate::train::gs::loss::{photometric_loss, valid_mask_tensor};

    fn gpu() -> burn::tensor::Device {
        crate::compute::test_gpu("photometric loss")
    }

    fn random(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n).map(|_| rng.random_range(0.02..0.98)).collect()
    }

    /// The loss and ∂loss/∂render on the device through the op, against `photometric_loss`,
    /// with the upstream gradient 2 (so the backward's scaling is checked too).
    fn check(w: usize, h: usize, ignore: Option<Vec<bool>>, seed: u64) {
        let x = random(w * h * 3, seed);
        // A target near the render, as in training, plus a few exact matches (|x − y| = 0).
        let mut y: Vec<f32> = x
            .iter()
            .zip(random(w * h * 3, seed + 1))
            .map(|(a, r)| (a + 0.3 * (r - 0.5)).clamp(0.0, 1.0))
            .collect();
        y[5] = x[5];
        let reference = photometric_loss(&x, &y, ignore.as_deref(), w, h, 0.2);
        let device = gpu().autodiff();
        let render = Tensor::<3>::from_data(TensorData::new(x, [h, w, 3]), &device).require_grad();
        let target = Tensor::<3>::from_data(TensorData::new(y, [h, w, 3]), &gpu());
        let valid = ignore
            .as_deref()
            .map(|m| valid_mask_tensor(m, w, h, &gpu()));
        let loss = photometric_loss_fast(render.clone(), target, valid, 0.2);
        let value = tensor_values(loss.clone().detach())[0];
        let grad = tensor_values(render.grad(&(loss * 2.0).backward()).unwrap());
        let rel = (value - reference.loss).abs() / reference.loss.abs();
        assert!(
            rel < 2e-5,
            "{w}×{h}: loss {value} on the device, {} on the CPU",
            reference.loss
        );
        let scale = reference
            .d_render
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(scale > 0.0);
        let mut worst = 0.0f32;
        for (i, (a, b)) in grad.iter().zip(&reference.d_render).enumerate() {
            let b = 2.0 * b;
            worst = worst.max((a - b).abs());
            if ignore.as_ref().is_some_and(|m| m[i / 3]) {
                assert_eq!(*a, 0.0, "ignored pixel {} got a gradient", i / 3);
            }
        }
        eprintln!(
            "loss {w}×{h}: relative error {rel:.1e}, gradient max |Δ| {worst:.1e} (largest {:.1e})",
            2.0 * scale
        );
        assert!(
            worst < 1e-4 * 2.0 * scale,
            "{w}×{h}: gradient off by {worst}"
        );
    }

    #[test]
    fn matches_the_cpu_loss_with_a_mask() {
        // 1073 pixels: several cubes of 256, the last one partial.
        let (w, h) = (37, 29);
        let ignore: Vec<bool> = (0..w * h).map(|p| p % 7 == 3 || p / w == 4).collect();
        check(w, h, Some(ignore), 11);
    }

    #[test]
    fn matches_the_cpu_loss_without_a_mask() {
        check(23, 9, None, 12);
    }

    #[test]
    fn matches_the_cpu_loss_on_a_frame_of_many_cubes() {
        // 300 × 250 = 75,000 pixels: 293 per-cube sums, more than the totalling cube's threads.
        let (w, h) = (300, 250);
        let ignore: Vec<bool> = (0..w * h).map(|p| (p % w) > 250 && (p / w) < 40).collect();
        check(w, h, Some(ignore), 13);
    }
}
