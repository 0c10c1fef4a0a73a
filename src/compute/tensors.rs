//! Reading tensors back to the host and checking that a device has homer's kernels: the glue
//! every custom op (the splat rasteriser, the NeRF's hash encoding, the photometric loss) and
//! every trainer needs, written once here rather than in one kernel file that the rest imports.

use burn::backend::DispatchDevice;
use burn::backend::flex::FlexTensor;
use burn::tensor::{Device, Tensor, TensorData};

/// The values of a tensor this crate built (always f32; anything else is a programming error,
/// not bad user input), for the CPU kernels and for reading gradients back.
pub fn data_values(data: TensorData) -> Vec<f32> {
    data.convert::<f32>()
        .try_into_vec::<f32>()
        .expect("the crate's tensors are f32")
}

pub fn flex_values(t: FlexTensor) -> Vec<f32> {
    data_values(t.into_data())
}

pub fn tensor_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    data_values(t.into_data())
}

/// The op was called on a device it has no kernels for.
#[derive(Debug, thiserror::Error)]
#[error(
    "homer's kernels run on burn's flex (CPU) backend and, built with `--features gpu`, on its \
     Cube (wgpu) one; device {device} has no kernels for them"
)]
pub struct UnsupportedDevice {
    pub device: String,
}

/// Whether `device` (with or without autodiff) is burn's Cube (wgpu) backend.
#[cfg(feature = "gpu")]
pub fn is_cube(device: &Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        DispatchDevice::Cube(_)
    )
}

/// Whether the custom ops have kernels for `device`: flex and, built with `gpu`, Cube.
pub fn check_device(device: &Device) -> Result<(), UnsupportedDevice> {
    let supported = match device.as_dispatch() {
        DispatchDevice::Flex(_) => true,
        #[cfg(feature = "gpu")]
        DispatchDevice::Cube(_) => true,
        _ => false,
    };
    if supported {
        Ok(())
    } else {
        Err(UnsupportedDevice {
            device: format!("{device:?}"),
        })
    }
}
