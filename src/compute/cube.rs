//! Small pieces the CubeCL kernels of both fields share (built with `--features gpu`): the
//! atomic float add their backward passes scatter with, and host-to-device uploads of the
//! small arrays the kernels take beside burn's tensors (level layouts, tile data in tests).

use burn::tensor::{DType, Shape};
use burn_cubecl::CubeDevice;
use burn_cubecl::cubecl::client::Client;
use burn_cubecl::cubecl::prelude::*;
use burn_cubecl::cubecl::{self};
use burn_cubecl::tensor::CubeTensor;

/// How the backward adds a float atomically.
#[cube]
pub(crate) trait AtomicAddF32: Send + Sync + 'static {
    type Proxy: Numeric;

    fn add(target: &mut Atomic<Self::Proxy>, value: f32);
}

/// A compare-and-swap loop on the value's bits: for adapters without atomic float adds (WGSL
/// without wgpu's `SHADER_FLOAT32_ATOMIC`).
#[derive(CubeType)]
pub(crate) struct CasAdd;

/// The adapter's own atomic float add.
#[derive(CubeType)]
pub(crate) struct NativeAdd;

#[cube]
impl AtomicAddF32 for CasAdd {
    type Proxy = u32;

    fn add(target: &mut Atomic<u32>, value: f32) {
        let mut current = target.load();
        loop {
            let expected = current;
            let updated = (f32::from_bits(expected) + value).to_bits();
            current = target.compare_exchange_weak(expected, updated);
            if current == expected {
                break;
            }
        }
    }
}

#[cube]
impl AtomicAddF32 for NativeAdd {
    type Proxy = f32;

    fn add(target: &mut Atomic<f32>, value: f32) {
        target.fetch_add(value);
    }
}

/// Whether the adapter adds `f32` atomically (Vulkan, Metal and DX12 GPUs mostly do, through
/// wgpu's `SHADER_FLOAT32_ATOMIC`); the compare-and-swap loop is the fallback.
pub(crate) fn native_float_atomics(client: &cubecl::client::Client) -> bool {
    client
        .properties()
        .atomic_type_usage(cubecl::ir::Type::atomic(cubecl::ir::ElemType::Float(
            cubecl::ir::FloatKind::F32,
        )))
        .contains(cubecl::features::AtomicUsage::Add)
}

/// A 32-bit element the uploads take.
pub(crate) trait Word: Copy {
    const DTYPE: DType;
    fn bytes(self) -> [u8; 4];
}

impl Word for f32 {
    const DTYPE: DType = DType::F32;
    fn bytes(self) -> [u8; 4] {
        self.to_ne_bytes()
    }
}

impl Word for u32 {
    const DTYPE: DType = DType::U32;
    fn bytes(self) -> [u8; 4] {
        self.to_ne_bytes()
    }
}

/// `values` as a contiguous device tensor of `shape` (its element count must match).
pub(crate) fn upload<W: Word>(
    client: &Client,
    device: &CubeDevice,
    shape: impl Into<Shape>,
    values: &[W],
) -> CubeTensor {
    let shape = shape.into();
    debug_assert_eq!(shape.num_elements(), values.len());
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.bytes()).collect();
    CubeTensor::new_contiguous(
        client.clone(),
        device.clone(),
        shape,
        client.create_from_slice(&bytes),
        W::DTYPE,
    )
}
