//! The splat rasteriser as a burn custom operation with a hand-written autodiff backward.
//!
//! `SplatRasterOps` is a burn backend extension: the forward takes the six parameter tensors
//! of a splat set and returns the rendered `[H, W, 3]` image; on `Autodiff<Flex>` it records
//! one graph node whose backward is the rasteriser's own (`raster::backward`), so a loss
//! written in ordinary burn tensor operations differentiates through it like any other op.
//!
//! On `Flex` the kernels are the CPU ones in `raster.rs`. Built with `--features gpu`, a splat
//! set on burn's `Cube` (wgpu) device renders through `project_gpu.rs` instead: the projection
//! as burn tensor code and the per-pixel work as a second custom op over CubeCL kernels, whose
//! backward fills the same probe, so the trainer's code is one for both devices. Calling the op
//! on a backend without kernels panics (burn's rule for extensions), which is why
//! `SplatTensors::from_splats` checks the device and returns an error instead.
//!
//! Densification needs the per-splat norm of the screen-space mean gradient, which is not a
//! gradient of any input. It leaves the backward through a *probe*: a `[N, 2]` zero tensor
//! passed with the parameters whose "gradient" the backward sets to (‖∂L/∂μ₂‖, r), r the
//! projected radius as a fraction of the larger image side (0 = culled, so r > 0 = visible),
//! which the screen-space size rule needs. Only the probe carries it; every other input receives its true gradient.

// burn's extension API names the splat inputs one by one; a struct would need its own
// dispatch mapping for no gain.
#![allow(clippy::too_many_arguments)]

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

use super::raster::{self, Rendered};
use super::splats::{Group, Splats};
use super::tensors::{RasterSettings, SplatTensors};
use crate::compute::tensors::flex_values;
#[cfg(feature = "gpu")]
use crate::compute::tensors::is_cube;

/// The rasteriser as a burn backend extension (see the module header).
#[backend_extension(Flex, Autodiff)]
pub trait SplatRasterOps: Backend {
    /// Renders splats given as `means [N,3]`, `log_scales [N,3]`, `quats [N,4]` (w, x, y, z),
    /// `opacity_logits [N]`, `sh_dc [N,3]`, `sh_rest [N,45]`; `probe [N,2]` only collects
    /// densification statistics in the backward. Returns `[H, W, 3]`.
    fn rasterize_splats(
        means: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        quats: FloatTensor<Self>,
        opacity_logits: FloatTensor<Self>,
        sh_dc: FloatTensor<Self>,
        sh_rest: FloatTensor<Self>,
        probe: FloatTensor<Self>,
        settings: RasterSettings,
    ) -> FloatTensor<Self>;
}

fn flex_tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

fn splats_from_flex(groups: [FlexTensor; 6]) -> Splats {
    Splats {
        data: groups.map(flex_values),
    }
}

fn render_flex(groups: [FlexTensor; 6], settings: &RasterSettings) -> (Splats, Rendered) {
    let splats = splats_from_flex(groups);
    let rendered = raster::render(
        &splats,
        &settings.camera,
        settings.sh_degree,
        settings.background,
    );
    (splats, rendered)
}

fn image_shape(settings: &RasterSettings) -> Vec<usize> {
    vec![settings.camera.height, settings.camera.width, 3]
}

impl SplatRasterOps for Flex {
    fn rasterize_splats(
        means: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        quats: FloatTensor<Self>,
        opacity_logits: FloatTensor<Self>,
        sh_dc: FloatTensor<Self>,
        sh_rest: FloatTensor<Self>,
        _probe: FloatTensor<Self>,
        settings: RasterSettings,
    ) -> FloatTensor<Self> {
        let groups = [means, log_scales, quats, opacity_logits, sh_dc, sh_rest];
        let (_, rendered) = render_flex(groups, &settings);
        flex_tensor(rendered.image, image_shape(&settings))
    }
}

/// What the backward pass reads: the splats as rendered, the settings and the forward's
/// per-pixel lists. Shared, because burn clones a node's state when checkpointing.
#[derive(Debug)]
struct RasterState {
    splats: Splats,
    settings: RasterSettings,
    rendered: Rendered,
}

#[derive(Debug)]
struct RasterBackward;

impl Backward<Flex, 7> for RasterBackward {
    type State = Arc<RasterState>;

    fn backward(
        self,
        ops: Ops<Self::State, 7>,
        grads: &mut AutodiffGradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let d_image = flex_values(grads.consume::<Flex>(&ops.node));
        let state = ops.state;
        let g = raster::backward(
            &state.splats,
            &state.settings.camera,
            &state.rendered,
            &d_image,
        );
        let n = state.splats.len();
        let [means, log_scales, quats, opacities, sh_dc, sh_rest, probe] = ops.parents;
        let parameter_parents = [means, log_scales, quats, opacities, sh_dc, sh_rest];
        for ((parent, group), values) in parameter_parents.into_iter().zip(Group::ALL).zip(g.data) {
            if let Some(node) = parent {
                let shape = match group {
                    Group::OpacityLogits => vec![n],
                    _ => vec![n, group.stride()],
                };
                grads.register::<Flex>(node.id, flex_tensor(values, shape));
            }
        }
        if let Some(node) = probe {
            let stats: Vec<f32> = g
                .mean2d_norm
                .iter()
                .zip(&g.radius2d)
                .flat_map(|(&norm, &radius)| [norm, radius])
                .collect();
            grads.register::<Flex>(node.id, flex_tensor(stats, vec![n, 2]));
        }
    }
}

impl<C: CheckpointStrategy> SplatRasterOps for Autodiff<Flex, C> {
    fn rasterize_splats(
        means: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        quats: FloatTensor<Self>,
        opacity_logits: FloatTensor<Self>,
        sh_dc: FloatTensor<Self>,
        sh_rest: FloatTensor<Self>,
        probe: FloatTensor<Self>,
        settings: RasterSettings,
    ) -> FloatTensor<Self> {
        let guards = [
            means.node(),
            log_scales.node(),
            quats.node(),
            opacity_logits.node(),
            sh_dc.node(),
            sh_rest.node(),
            probe.node(),
        ];
        let groups = [
            means.into_primitive(),
            log_scales.into_primitive(),
            quats.into_primitive(),
            opacity_logits.into_primitive(),
            sh_dc.into_primitive(),
            sh_rest.into_primitive(),
        ];
        let (splats, rendered) = render_flex(groups, &settings);
        let image = flex_tensor(rendered.image.clone(), image_shape(&settings));
        match RasterBackward
            .prepare::<C>(guards)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(
                Arc::new(RasterState {
                    splats,
                    settings,
                    rendered,
                }),
                image,
            ),
            OpsKind::UnTracked(prep) => prep.finish(image),
        }
    }
}

impl SplatTensors {
    /// Renders through the custom op, or the GPU projection and kernels on a Cube device:
    /// `[H, W, 3]`, differentiable when the inputs track gradients. Written here, not beside the
    /// type in `tensors`, so that the front file imports neither implementation.
    pub fn render(&self, settings: &RasterSettings) -> Tensor<3> {
        #[cfg(feature = "gpu")]
        if is_cube(&self.means.device()) {
            return super::project_gpu::render(self, settings);
        }
        let out = <burn::backend::Dispatch as SplatRasterOps>::rasterize_splats(
            self.means.clone().into_dispatch(),
            self.log_scales.clone().into_dispatch(),
            self.quats.clone().into_dispatch(),
            self.opacity_logits.clone().into_dispatch(),
            self.sh_dc.clone().into_dispatch(),
            self.sh_rest.clone().into_dispatch(),
            self.probe.clone().into_dispatch(),
            settings.clone(),
        );
        Tensor::<3>::from_dispatch(out)
    }
}

#[cfg(test)]
mod tests;
