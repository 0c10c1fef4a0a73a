//! The device glue, in one place: which device a run uses (the CPU through burn's flex backend,
//! or a GPU through burn's CubeCL backend on wgpu, built with `--features gpu`), the tensor
//! read-back and device checks every custom op shares (`tensors`), and the CubeCL runtime
//! helpers both fields' kernels use (`cube`).
//!
//! `auto` takes a hardware GPU when the build has the `gpu` feature and wgpu finds one, and the
//! CPU otherwise: a software Vulkan driver such as Mesa's lavapipe runs the GPU kernels on the
//! CPU several times slower than the CPU kernels, so `auto` never picks it; asking for `gpu`
//! explicitly does (that is how the GPU kernels are tested on machines without a GPU). A
//! trainer whose kernels have no GPU version says so instead of falling back behind the user's
//! back when `gpu` was asked for; a build without the `gpu` feature asked for `gpu` says to rebuild with it. The choice and the adapter's name go into the run record.

use burn::tensor::Device;
use serde::Serialize;

#[cfg(feature = "gpu")]
pub mod cube;
pub mod tensors;

pub use tensors::{UnsupportedDevice, check_device, tensor_values};

/// What the user asked for (`--device`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceRequest {
    /// A hardware GPU when the build has the `gpu` feature and one is found, else the CPU.
    #[default]
    Auto,
    /// The CPU kernels (burn's flex backend).
    Cpu,
    /// A wgpu adapter (Vulkan, Metal or DX12), including a software one such as lavapipe.
    Gpu,
}

/// The device a run uses, with what to write in its run record.
#[derive(Clone, Debug)]
pub struct ComputeDevice {
    pub device: Device,
    /// `"cpu"` or `"gpu"`.
    pub kind: &'static str,
    /// The adapter (name, type, graphics API) or "CPU (flex)".
    pub description: String,
}

#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    #[error(
        "--device gpu: this homer was built without the gpu feature: rebuild with --features gpu \
         (`cargo build --features gpu --bin homer`; scripts/demo.sh does so itself where a hardware \
         GPU has a Vulkan driver, or with HOMER_GPU=1); it needs a Vulkan, Metal or DX12 driver at \
         run time"
    )]
    NotBuilt,
    #[error(
        "--device gpu: no GPU adapter found (wgpu saw: {seen}); install the GPU's Vulkan driver \
         (or Mesa's lavapipe, `mesa-vulkan-drivers`, to run the kernels on the CPU), or use --device cpu"
    )]
    NoAdapter { seen: String },
    #[error("--device gpu: starting {adapter} failed: {reason}")]
    Init { adapter: String, reason: String },
}

impl Default for ComputeDevice {
    fn default() -> Self {
        Self::cpu()
    }
}

impl ComputeDevice {
    pub fn cpu() -> Self {
        Self {
            device: Device::flex(),
            kind: "cpu",
            description: "CPU (flex)".to_string(),
        }
    }

    pub fn is_gpu(&self) -> bool {
        self.kind == "gpu"
    }

    /// The record of this choice for run.json.
    pub fn record(&self, request: DeviceRequest) -> serde_json::Value {
        serde_json::json!({
            "requested": request,
            "kind": self.kind,
            "adapter": self.description,
        })
    }
}

/// Resolves `request`: every trainer and renderer of homer has GPU kernels, so `gpu` fails only
/// where the build or the machine has none.
pub fn select(request: DeviceRequest) -> Result<ComputeDevice, DeviceError> {
    match request {
        DeviceRequest::Cpu => Ok(ComputeDevice::cpu()),
        DeviceRequest::Gpu => gpu::open(true),
        DeviceRequest::Auto => match gpu::open(false) {
            Ok(device) => Ok(device),
            Err(DeviceError::NotBuilt | DeviceError::NoAdapter { .. }) => Ok(ComputeDevice::cpu()),
            Err(e) => {
                // The user did not insist on a GPU: say why it was not used and go on.
                tracing::warn!("{e}; training on the CPU instead");
                Ok(ComputeDevice::cpu())
            }
        },
    }
}

#[cfg(not(feature = "gpu"))]
mod gpu {
    use super::{ComputeDevice, DeviceError};

    pub fn open(_allow_software: bool) -> Result<ComputeDevice, DeviceError> {
        Err(DeviceError::NotBuilt)
    }
}

#[cfg(feature = "gpu")]
mod gpu {
    use std::future::Future;
    use std::pin::pin;
    use std::sync::Mutex;
    use std::task::{Context, Poll, Waker};

    use burn::tensor::wgpu::wgpu;
    use burn::tensor::{Device, DeviceKind};

    use super::{ComputeDevice, DeviceError};

    /// Native wgpu answers its futures at once; this only drives them to that answer.
    fn block_on<F: Future>(future: F) -> F::Output {
        let mut future = pin!(future);
        let mut cx = Context::from_waker(Waker::noop());
        loop {
            if let Poll::Ready(v) = future.as_mut().poll(&mut cx) {
                return v;
            }
            std::thread::yield_now();
        }
    }

    /// The adapter kinds in order of preference, with cubecl's per-kind index.
    fn rank(t: wgpu::DeviceType) -> Option<u8> {
        match t {
            wgpu::DeviceType::DiscreteGpu => Some(0),
            wgpu::DeviceType::IntegratedGpu => Some(1),
            wgpu::DeviceType::VirtualGpu => Some(2),
            wgpu::DeviceType::Cpu => Some(3),
            wgpu::DeviceType::Other => None,
        }
    }

    pub fn open(allow_software: bool) -> Result<ComputeDevice, DeviceError> {
        let instance = wgpu::Instance::default();
        let backends = wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12;
        let infos: Vec<wgpu::AdapterInfo> = block_on(instance.enumerate_adapters(backends))
            .iter()
            .map(|a| a.get_info())
            .collect();
        let seen = if infos.is_empty() {
            "no adapters".to_string()
        } else {
            infos
                .iter()
                .map(|i| format!("{} ({:?}, {:?})", i.name, i.device_type, i.backend))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let best = infos
            .iter()
            .filter_map(|i| rank(i.device_type).map(|r| (r, i)))
            .filter(|(r, _)| allow_software || *r < 3)
            .min_by_key(|(r, _)| *r);
        let Some((_, info)) = best else {
            return Err(DeviceError::NoAdapter { seen });
        };
        let index = infos
            .iter()
            .filter(|i| i.device_type == info.device_type)
            .position(|i| i.name == info.name && i.backend == info.backend)
            .unwrap_or(0);
        let kind = match info.device_type {
            wgpu::DeviceType::DiscreteGpu => DeviceKind::DiscreteGpu(index),
            wgpu::DeviceType::IntegratedGpu => DeviceKind::IntegratedGpu(index),
            wgpu::DeviceType::VirtualGpu => DeviceKind::VirtualGpu(index),
            _ => DeviceKind::Cpu,
        };
        let description = format!(
            "{} ({:?}, {:?}, driver {})",
            info.name, info.device_type, info.backend, info.driver
        );
        // wgpu's runtime for an adapter is registered once per process; later requests share it.
        static OPENED: Mutex<Vec<(String, Device)>> = Mutex::new(Vec::new());
        let mut opened = OPENED.lock().unwrap_or_else(|e| e.into_inner());
        let device = match opened.iter().find(|(d, _)| *d == description) {
            Some((_, device)) => device.clone(),
            None => {
                let device: Device =
                    Device::wgpu_options()
                        .device_kind(kind)
                        .init()
                        .map_err(|e| DeviceError::Init {
                            adapter: description.clone(),
                            reason: e.to_string(),
                        })?;
                tracing::info!("GPU: {description}");
                opened.push((description.clone(), device.clone()));
                device
            }
        };
        Ok(ComputeDevice {
            device,
            kind: "gpu",
            description,
        })
    }
}

/// The wgpu device the GPU kernel tests run on (Mesa's lavapipe where there is no GPU); they
/// fail, rather than skip, without one.
#[cfg(all(test, feature = "gpu"))]
pub(crate) fn test_gpu(what: &str) -> Device {
    match select(DeviceRequest::Gpu) {
        Ok(gpu) => gpu.device,
        Err(e) => panic!(
            "the {what} GPU tests need a wgpu adapter (lavapipe: apt-get install mesa-vulkan-drivers): {e}"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_is_always_available_and_auto_never_fails() {
        assert_eq!(select(DeviceRequest::Cpu).unwrap().kind, "cpu");
        // Without a hardware GPU (or without the feature) auto is the CPU, never an error.
        let auto = select(DeviceRequest::Auto).unwrap();
        assert!(auto.kind == "cpu" || !auto.description.contains("Cpu"));
    }

    #[cfg(not(feature = "gpu"))]
    #[test]
    fn asking_for_a_gpu_without_the_feature_says_how_to_build_it() {
        let e = select(DeviceRequest::Gpu).unwrap_err();
        assert!(
            e.to_string()
                .contains("built without the gpu feature: rebuild with --features gpu"),
            "{e}"
        );
    }

    #[test]
    fn the_record_names_request_kind_and_adapter() {
        let r = ComputeDevice::cpu().record(DeviceRequest::Auto);
        assert_eq!(r["requested"], "auto");
        assert_eq!(r["kind"], "cpu");
        assert_eq!(r["adapter"], "CPU (flex)");
    }
}
