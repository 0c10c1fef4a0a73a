//! The hash encoding as a burn custom operation with a hand-written autodiff backward.
//!
//! `HashEncodeOps` is a burn backend extension like the splat rasteriser's (`field::gs::op`):
//! on `Flex` it runs the CPU kernel of `hash.rs`; on `Autodiff<Flex>` it records one graph
//! node whose backward scatter-adds the output gradient into the table (`hash::backward`), so
//! the MLPs after it are ordinary burn tensor code that autodiff differentiates end to end.
//! Positions are constants of a step (the sampler makes them) and get no gradient.

use std::sync::Arc;

use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients as AutodiffGradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, DispatchDevice, Flex, backend_extension};
use burn::tensor::{Device, Tensor, TensorData};

use super::hash::{self, GridLayout};
use crate::field::gs::op::{UnsupportedDevice, flex_values};

/// The hash encoding as a burn backend extension (see the module header).
#[backend_extension(Flex, Autodiff)]
pub trait HashEncodeOps: Backend {
    /// Encodes `positions [N, 3]` (unit cube) with the flat `table [P]` laid out by `layout`;
    /// returns `[N, levels · features]`.
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self>;
}

fn flex_tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

impl HashEncodeOps for Flex {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self> {
        let pos = flex_values(positions);
        let n = pos.len() / 3;
        let out = hash::forward(&layout, &flex_values(table), &pos);
        flex_tensor(out, vec![n, layout.out_dim()])
    }
}

#[derive(Debug)]
struct HashState {
    layout: Arc<GridLayout>,
    positions: Vec<f32>,
}

#[derive(Debug)]
struct HashBackward;

impl Backward<Flex, 2> for HashBackward {
    type State = Arc<HashState>;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut AutodiffGradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let d_out = flex_values(grads.consume::<Flex>(&ops.node));
        let [table, _positions] = ops.parents;
        if let Some(node) = table {
            let state = ops.state;
            let g = hash::backward(&state.layout, &state.positions, &d_out);
            let len = g.len();
            grads.register::<Flex>(node.id, flex_tensor(g, vec![len]));
        }
    }
}

impl<C: CheckpointStrategy> HashEncodeOps for Autodiff<Flex, C> {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        layout: Arc<GridLayout>,
    ) -> FloatTensor<Self> {
        let guards = [table.node(), positions.node()];
        let pos = flex_values(positions.into_primitive());
        let n = pos.len() / 3;
        let out = hash::forward(&layout, &flex_values(table.into_primitive()), &pos);
        let out = flex_tensor(out, vec![n, layout.out_dim()]);
        match HashBackward.prepare::<C>(guards).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish(
                Arc::new(HashState {
                    layout,
                    positions: pos,
                }),
                out,
            ),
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

/// The op runs on burn's flex backend only (see `field::gs::op` for why).
pub fn check_device(device: &Device) -> Result<(), UnsupportedDevice> {
    if matches!(device.as_dispatch(), DispatchDevice::Flex(_)) {
        Ok(())
    } else {
        Err(UnsupportedDevice {
            device: format!("{device:?}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::gs::op::tensor_values;
    use crate::field::nerf::hash::GridSpec;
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
