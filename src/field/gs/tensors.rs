//! The splats as the trainers and renderers hold them on a device: the six parameter tensors
//! (plus the densification probe) and the settings a render takes. This is the front both
//! implementations import: the CPU custom op (`op`, which also dispatches a render to the CPU or
//! the GPU path) and the GPU projection (`project_gpu`).

use burn::tensor::{Device, Tensor, TensorData};

use super::raster::{Gradients, RenderCamera};
use super::splats::{Group, Splats};
use crate::compute::{UnsupportedDevice, check_device, tensor_values};

/// What the rasteriser needs besides the splats.
#[derive(Clone, Debug, PartialEq)]
pub struct RasterSettings {
    pub camera: RenderCamera,
    pub sh_degree: u32,
    pub background: [f32; 3],
}

/// A splat set as burn tensors, one per parameter group (shapes as the op's
/// `rasterize_splats` takes them), plus the densification probe.
#[derive(Clone, Debug)]
pub struct SplatTensors {
    pub means: Tensor<2>,
    pub log_scales: Tensor<2>,
    pub quats: Tensor<2>,
    pub opacity_logits: Tensor<1>,
    pub sh_dc: Tensor<2>,
    pub sh_rest: Tensor<2>,
    pub probe: Tensor<2>,
}

impl SplatTensors {
    /// Copies `splats` onto `device`. With `track_gradients` every group (and the probe)
    /// becomes an autodiff leaf whose gradient `backward` fills.
    pub fn from_splats(
        splats: &Splats,
        device: &Device,
        track_gradients: bool,
    ) -> Result<Self, UnsupportedDevice> {
        check_device(device)?;
        let n = splats.len();
        let device = if track_gradients {
            device.clone().autodiff()
        } else {
            device.clone()
        };
        let leaf2 = |values: Vec<f32>, cols: usize| {
            let t = Tensor::<2>::from_data(TensorData::new(values, [n, cols]), &device);
            if track_gradients { t.require_grad() } else { t }
        };
        let opacity = Tensor::<1>::from_data(
            TensorData::new(splats.group(Group::OpacityLogits).to_vec(), [n]),
            &device,
        );
        Ok(Self {
            means: leaf2(splats.group(Group::Means).to_vec(), 3),
            log_scales: leaf2(splats.group(Group::LogScales).to_vec(), 3),
            quats: leaf2(splats.group(Group::Quats).to_vec(), 4),
            opacity_logits: if track_gradients {
                opacity.require_grad()
            } else {
                opacity
            },
            sh_dc: leaf2(splats.group(Group::ShDc).to_vec(), 3),
            sh_rest: leaf2(splats.group(Group::ShRest).to_vec(), Group::ShRest.stride()),
            probe: leaf2(vec![0.0; n * 2], 2),
        })
    }

    /// After `backward()`: every group's gradient (zeros for a leaf that got none) and the
    /// probe's densification statistics, in the rasteriser's own layout.
    pub fn gradients(&self, grads: &burn::tensor::Gradients) -> Gradients {
        let n = self.means.dims()[0];
        let read = |g: Option<Tensor<2>>, width: usize| {
            g.map(tensor_values).unwrap_or_else(|| vec![0.0; n * width])
        };
        let probe = read(self.probe.grad(grads), 2);
        Gradients {
            data: [
                read(self.means.grad(grads), 3),
                read(self.log_scales.grad(grads), 3),
                read(self.quats.grad(grads), 4),
                self.opacity_logits
                    .grad(grads)
                    .map(tensor_values)
                    .unwrap_or_else(|| vec![0.0; n]),
                read(self.sh_dc.grad(grads), 3),
                read(self.sh_rest.grad(grads), Group::ShRest.stride()),
            ],
            mean2d_norm: probe.iter().step_by(2).copied().collect(),
            visible: probe.iter().skip(1).step_by(2).map(|&r| r > 0.0).collect(),
            radius2d: probe.iter().skip(1).step_by(2).copied().collect(),
        }
    }
}
