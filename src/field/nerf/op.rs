//! The hash encoding as a burn custom operation with a hand-written autodiff backward.
//!
//! `HashEncodeOps` is a burn backend extension like the splat rasteriser's (`field::gs::op`).
//! Each device supplies two kernels through `HashKernels`: on `Flex` the CPU ones of `hash.rs`,
//! and, built with `--features gpu`, on `Cube` (wgpu) the CubeCL ones of `hash_gpu.rs`. On
//! `Autodiff<B>` the op records one graph node whose backward scatter-adds the output gradient
//! into the table with that device's kernel, so the MLPs after it are ordinary burn tensor code
//! that autodiff differentiates end to end, on whichever device the tensors live.
//! Positions are constants of a step (the sampler makes them) and get no gradient.

use std::sync::Arc;

use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients as AutodiffGradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, backend_extension};
use burn::tensor::{Tensor, TensorData};

use super::hash::{self, GridLayout};
use crate::compute::tensors::flex_values;

/// The hash encoding as a burn backend extension (see the module header).
#[backend_extension(Flex, Cube: cfg(feature = "gpu"), Autodiff)]
pub trait HashEncodeOps: Backend {
    /// Encodes `positions [N, 3]` (unit cube) with the flat `table [P]` laid out by `layout`;
    /// returns `[N, levels · features]`.
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self>;
}

/// The two kernels of one device: the forward and the table gradient. The autodiff node is
/// written once over this trait, so each device adds only its kernels.
pub trait HashKernels: Backend {
    fn encode_forward(
        layout: &GridLayout,
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// The gradient `[P]` of the table for the output gradient `d_out [N, levels · features]`.
    fn encode_backward(
        layout: &GridLayout,
        positions: FloatTensor<Self>,
        d_out: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

fn flex_tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

impl HashKernels for Flex {
    fn encode_forward(
        layout: &GridLayout,
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let pos = flex_values(positions);
        let n = pos.len() / 3;
        let out = hash::forward(layout, &flex_values(table), &pos);
        flex_tensor(out, vec![n, layout.out_dim()])
    }

    fn encode_backward(
        layout: &GridLayout,
        positions: FloatTensor<Self>,
        d_out: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let g = hash::backward(layout, &flex_values(positions), &flex_values(d_out));
        let len = g.len();
        flex_tensor(g, vec![len])
    }
}

impl HashEncodeOps for Flex {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self> {
        Self::encode_forward(&layout, table, positions)
    }
}

#[cfg(feature = "gpu")]
impl HashKernels for burn::backend::Cube {
    fn encode_forward(
        layout: &GridLayout,
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        super::hash_gpu::encode(layout, table, positions)
    }

    fn encode_backward(
        layout: &GridLayout,
        positions: FloatTensor<Self>,
        d_out: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        super::hash_gpu::backward(layout, positions, d_out)
    }
}

#[cfg(feature = "gpu")]
impl HashEncodeOps for burn::backend::Cube {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self> {
        Self::encode_forward(&layout, table, positions)
    }
}

#[derive(Debug)]
struct HashState<B: Backend> {
    layout: Arc<GridLayout>,
    positions: FloatTensor<B>,
}

#[derive(Debug)]
struct HashBackward;

impl<B: HashKernels> Backward<B, 2> for HashBackward {
    type State = Arc<HashState<B>>;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut AutodiffGradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let d_out = grads.consume::<B>(&ops.node);
        let [table, _positions] = ops.parents;
        if let Some(node) = table {
            let state = ops.state;
            let g = B::encode_backward(&state.layout, state.positions.clone(), d_out);
            grads.register::<B>(node.id, g);
        }
    }
}

impl<B: HashKernels, C: CheckpointStrategy> HashEncodeOps for Autodiff<B, C> {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self> {
        let guards = [table.node(), positions.node()];
        let positions = positions.into_primitive();
        let out = B::encode_forward(&layout, table.into_primitive(), positions.clone());
        match HashBackward.prepare::<C>(guards).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish(Arc::new(HashState { layout, positions }), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}

/// Encodes `positions` (`[N, 3]`, unit cube) with `table` (`[P]`): `[N, levels · features]`,
/// differentiable in the table when it tracks gradients.
pub fn encode(table: Tensor<1>, positions: Tensor<2>, layout: &Arc<GridLayout>) -> Tensor<2> {
    let out = <burn::backend::Dispatch as HashEncodeOps>::hash_encode(
        table.into_dispatch(),
        positions.into_dispatch(),
        layout.clone(),
    );
    Tensor::<2>::from_dispatch(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::tensor_values;
    use crate::field::nerf::hash::GridSpec;
    use burn::tensor::Device;
    use rand::{Rng, SeedableRng};

    #[test]
    fn op_forward_and_backward_are_the_kernels() {
        let layout = Arc::new(
            GridLayout::new(&GridSpec {
                levels: 3,
                features: 2,
                log2_table: 8,
                base_res: 3,
                max_res: 12,
            })
            .unwrap(),
        );
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let table: Vec<f32> = (0..layout.params())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let pos: Vec<f32> = (0..30 * 3).map(|_| rng.random_range(0.0..1.0)).collect();
        let w: Vec<f32> = (0..30 * 6).map(|_| rng.random_range(-1.0..1.0)).collect();
        let device = Device::flex().autodiff();
        let t = Tensor::<1>::from_data(TensorData::new(table.clone(), [table.len()]), &device)
            .require_grad();
        let p = Tensor::<2>::from_data(TensorData::new(pos.clone(), [30, 3]), &device);
        let out = encode(t.clone(), p, &layout);
        assert_eq!(out.dims(), [30, 6]);
        assert_eq!(
            tensor_values(out.clone().detach()),
            hash::forward(&layout, &table, &pos)
        );
        let wt = Tensor::<2>::from_data(TensorData::new(w.clone(), [30, 6]), &device);
        let grads = (out * wt).sum().backward();
        let g = tensor_values(t.grad(&grads).unwrap());
        assert_eq!(g, hash::backward(&layout, &pos, &w));
    }
}
