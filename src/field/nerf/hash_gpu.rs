//! The hash encoding's GPU kernels (CubeCL, burn's `Cube` backend; built with `--features gpu`).
//!
//! The same arithmetic as the CPU kernels in `hash.rs`, one GPU thread per (point, level):
//! clamp the point to the unit cube, scale it to the level's grid, take the 8 surrounding
//! vertices with their trilinear weights, and look each up densely (`x + y·res + z·res²`,
//! clamped at the border) or through instant-ngp's spatial hash.
//!
//! - The forward writes its `features` outputs itself: each thread owns its slot of the
//!   output, so no synchronisation is needed.
//! - The backward scatter-adds `weight · ∂L/∂out` into the table gradient. Threads of
//!   different points hit the same entries, so the adds are atomic: the adapter's own atomic
//!   float add where it has one (wgpu's `SHADER_FLOAT32_ATOMIC`; NVIDIA, AMD and lavapipe do),
//!   else a compare-and-swap loop on the value's bits, as burn's deformable-convolution backward
//!   does (plain WGSL has no float atomics). Zero output gradients (rays that contributed
//!   nothing) skip the adds.
//!
//! The level layout (scale, resolution, offset, hash mask) travels as two small arrays, so one
//! compiled kernel serves every grid with the same number of levels and features.

use burn::backend::Cube;
use burn::backend::tensor::FloatTensor;
use burn::tensor::{DType, Shape};
use burn_cubecl::cubecl::prelude::*;
use burn_cubecl::cubecl::{self, CubeDim, calculate_cube_count_elemwise};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::{empty_device_dtype, zeros_client};
use burn_cubecl::tensor::CubeTensor;

use super::hash::{GridLayout, PRIMES};
use crate::compute::cube::{AtomicAddF32, CasAdd, NativeAdd, native_float_atomics, upload};

/// Points whose `(point, level)` threads one launch covers at most; larger batches launch
/// again, so the grid's cube count stays within every adapter's dispatch limit.
const MAX_THREADS_PER_LAUNCH: usize = 1 << 22;

#[cube]
fn vertex_index(cx: u32, cy: u32, cz: u32, res: u32, mask: u32) -> u32 {
    // `mask == 0` marks a dense level (a hashed level's table has at least 16 entries).
    let last = res - 1;
    let dense = min(cx, last) + min(cy, last) * res + min(cz, last) * res * res;
    let hashed = (cx ^ (cy * 2_654_435_761u32) ^ (cz * 805_459_861u32)) & mask;
    select(mask == 0, dense, hashed)
}

/// The grid coordinate of `x` on a level of `scale`: the base vertex and the fraction.
#[cube]
fn grid_coordinate(x: f32, scale: f32) -> (u32, f32) {
    let p = max(min(x, 1.0f32), 0.0f32) * scale + 0.5f32;
    let g = p.floor();
    (u32::cast_from(g), p - g)
}

#[cube]
fn corner_weight(bit: u32, frac: f32) -> f32 {
    select(bit == 1, frac, 1.0f32 - frac)
}

/// One point's grid cell on one level: the base vertex, the fractions and the level's layout.
#[derive(CubeType)]
struct LevelCell {
    base_x: u32,
    base_y: u32,
    base_z: u32,
    frac_x: f32,
    frac_y: f32,
    frac_z: f32,
    res: u32,
    offset: u32,
    mask: u32,
}

#[cube]
fn level_cell(
    positions: &Tensor<f32>,
    scales: &Tensor<f32>,
    level_info: &Tensor<u32>,
    point: usize,
    level: usize,
) -> LevelCell {
    let scale = scales[level];
    let (base_x, frac_x) = grid_coordinate(positions[point * 3], scale);
    let (base_y, frac_y) = grid_coordinate(positions[point * 3 + 1], scale);
    let (base_z, frac_z) = grid_coordinate(positions[point * 3 + 2], scale);
    LevelCell {
        base_x,
        base_y,
        base_z,
        frac_x,
        frac_y,
        frac_z,
        res: level_info[level * 3],
        offset: level_info[level * 3 + 1],
        mask: level_info[level * 3 + 2],
    }
}

/// Corner `corner` (bit k = +1 along axis k) of the cell: its first table index (entry ·
/// features) and its trilinear weight.
#[cube]
fn cell_corner(cell: &LevelCell, corner: u32, features: usize) -> (usize, f32) {
    let ox = corner & 1;
    let oy = (corner >> 1) & 1;
    let oz = (corner >> 2) & 1;
    let w = corner_weight(ox, cell.frac_x)
        * corner_weight(oy, cell.frac_y)
        * corner_weight(oz, cell.frac_z);
    let entry = cell.offset
        + vertex_index(
            cell.base_x + ox,
            cell.base_y + oy,
            cell.base_z + oz,
            cell.res,
            cell.mask,
        );
    (entry as usize * features, w)
}

#[cube(launch_unchecked)]
fn encode_kernel(
    table: &Tensor<f32>,
    positions: &Tensor<f32>,
    scales: &Tensor<f32>,
    level_info: &Tensor<u32>,
    out: &mut Tensor<f32>,
    first_point: u32,
    points: u32,
    #[comptime] levels: u32,
    #[comptime] features: u32,
) {
    let levels_n = levels as usize;
    let feats = features as usize;
    if ABSOLUTE_POS >= points as usize * levels_n {
        terminate!();
    }
    let level = ABSOLUTE_POS % levels_n;
    let point = first_point as usize + ABSOLUTE_POS / levels_n;
    let cell = level_cell(positions, scales, level_info, point, level);
    let o = (point * levels_n + level) * feats;
    for f in 0..feats {
        out[o + f] = 0.0f32;
    }
    #[unroll]
    for corner in 0..8u32 {
        let (row, w) = cell_corner(&cell, corner, feats);
        for f in 0..feats {
            out[o + f] += w * table[row + f];
        }
    }
}

#[cube(launch_unchecked)]
fn encode_backward_kernel<A: AtomicAddF32>(
    positions: &Tensor<f32>,
    d_out: &Tensor<f32>,
    scales: &Tensor<f32>,
    level_info: &Tensor<u32>,
    grad: &mut Tensor<Atomic<A::Proxy>>,
    first_point: u32,
    points: u32,
    #[comptime] levels: u32,
    #[comptime] features: u32,
) {
    let levels_n = levels as usize;
    let feats = features as usize;
    if ABSOLUTE_POS >= points as usize * levels_n {
        terminate!();
    }
    let level = ABSOLUTE_POS % levels_n;
    let point = first_point as usize + ABSOLUTE_POS / levels_n;
    let o = (point * levels_n + level) * feats;
    let mut any = false;
    for f in 0..feats {
        any = any || d_out[o + f] != 0.0f32;
    }
    if !any {
        terminate!();
    }
    let cell = level_cell(positions, scales, level_info, point, level);
    #[unroll]
    for corner in 0..8u32 {
        let (row, w) = cell_corner(&cell, corner, feats);
        for f in 0..feats {
            let g = w * d_out[o + f];
            if g != 0.0f32 {
                A::add(&mut grad[row + f], g);
            }
        }
    }
}

/// The level layout on the device: scales `[L]` and (res, offset, hash mask or 0) `[L, 3]`.
fn level_arrays(layout: &GridLayout, like: &CubeTensor) -> (CubeTensor, CubeTensor) {
    let scales: Vec<f32> = layout.levels.iter().map(|l| l.scale).collect();
    let info: Vec<u32> = layout
        .levels
        .iter()
        .flat_map(|l| {
            let mask = if l.dense { 0 } else { (l.size - 1) as u32 };
            [l.res, l.offset as u32, mask]
        })
        .collect();
    (
        upload(&like.client, &like.device, [scales.len()], &scales),
        upload(&like.client, &like.device, [info.len()], &info),
    )
}

/// `(first point, points)` of each launch over `n` points.
fn launches(n: usize, levels: usize) -> impl Iterator<Item = (usize, usize)> {
    let per_launch = (MAX_THREADS_PER_LAUNCH / levels).max(1);
    (0..n)
        .step_by(per_launch)
        .map(move |first| (first, per_launch.min(n - first)))
}

fn check_layout(layout: &GridLayout) {
    // The kernels hash with these constants; a change in `hash.rs` must change them too.
    assert_eq!(PRIMES, [1, 2_654_435_761, 805_459_861]);
    assert!(
        layout.params() < u32::MAX as usize,
        "hash table of {} parameters does not fit the kernels' 32-bit indices",
        layout.params()
    );
}

/// `[N, levels · features]` encoding of `positions [N, 3]` with `table [P]`, on the device.
pub fn encode(
    layout: &GridLayout,
    table: FloatTensor<Cube>,
    positions: FloatTensor<Cube>,
) -> FloatTensor<Cube> {
    check_layout(layout);
    let table = into_contiguous(table);
    let positions = into_contiguous(positions);
    let n = positions.meta.shape()[0];
    let levels = layout.levels.len();
    let features = layout.spec.features;
    let out = empty_device_dtype(
        positions.client.clone(),
        positions.device.clone(),
        Shape::new([n, levels * features]),
        DType::F32,
    );
    let (scales, info) = level_arrays(layout, &positions);
    for (first, points) in launches(n, levels) {
        let threads = points * levels;
        let cube_dim = CubeDim::new(&positions.client, threads);
        let cube_count = calculate_cube_count_elemwise(&positions.client, threads, cube_dim);
        // SAFETY: every index the kernel forms is inside its buffer: points < N (checked
        // against `points`), levels and features are the layout's, and table rows come from
        // `vertex_index`, which stays inside each level's `size` entries.
        unsafe {
            encode_kernel::launch_unchecked(
                &positions.client,
                cube_count,
                cube_dim,
                table.clone().into_tensor_arg(),
                positions.clone().into_tensor_arg(),
                scales.clone().into_tensor_arg(),
                info.clone().into_tensor_arg(),
                out.clone().into_tensor_arg(),
                first as u32,
                points as u32,
                levels as u32,
                features as u32,
            );
        }
    }
    out
}

/// The table gradient `[P]` for output gradient `d_out [N, levels · features]`, with the
/// adapter's atomic float add where it has one.
pub fn backward(
    layout: &GridLayout,
    positions: FloatTensor<Cube>,
    d_out: FloatTensor<Cube>,
) -> FloatTensor<Cube> {
    let native = native_float_atomics(&positions.client);
    backward_with(layout, positions, d_out, native)
}

fn backward_with(
    layout: &GridLayout,
    positions: FloatTensor<Cube>,
    d_out: FloatTensor<Cube>,
    native: bool,
) -> FloatTensor<Cube> {
    check_layout(layout);
    let positions = into_contiguous(positions);
    let d_out = into_contiguous(d_out);
    let n = positions.meta.shape()[0];
    let levels = layout.levels.len();
    let features = layout.spec.features;
    let grad = zeros_client(
        positions.client.clone(),
        positions.device.clone(),
        Shape::new([layout.params()]),
        DType::F32,
    );
    let (scales, info) = level_arrays(layout, &positions);
    for (first, points) in launches(n, levels) {
        let threads = points * levels;
        let cube_dim = CubeDim::new(&positions.client, threads);
        let cube_count = calculate_cube_count_elemwise(&positions.client, threads, cube_dim);
        let launch = if native {
            encode_backward_kernel::launch_unchecked::<NativeAdd>
        } else {
            encode_backward_kernel::launch_unchecked::<CasAdd>
        };
        // SAFETY: as in `encode`; the gradient has the table's `params()` `f32` entries (seen as
        // their `u32` bits by the compare-and-swap kernel).
        unsafe {
            launch(
                &positions.client,
                cube_count,
                cube_dim,
                positions.clone().into_tensor_arg(),
                d_out.clone().into_tensor_arg(),
                scales.clone().into_tensor_arg(),
                info.clone().into_tensor_arg(),
                grad.clone().into_tensor_arg(),
                first as u32,
                points as u32,
                levels as u32,
                features as u32,
            );
        }
    }
    grad
}

#[cfg(test)]
mod tests {
    //! The kernels against the CPU ones (`hash.rs`, themselves checked against a dense-grid
    //! reference and finite differences), on whatever adapter `--device gpu` finds: Mesa's
    //! lavapipe on machines without a GPU.
    use std::sync::Arc;

    use burn::tensor::{Tensor, TensorData};
    use rand::{Rng, SeedableRng};

    use crate::compute::tensor_values;
    use crate::field::nerf::hash::{self, GridLayout, GridSpec};
    use crate::field::nerf::op;

    fn gpu() -> burn::tensor::Device {
        crate::compute::test_gpu("hash encoding")
    }

    /// Dense coarse levels and hashed fine ones, 2 features, as the NeRF's grids.
    fn layout() -> Arc<GridLayout> {
        let layout = GridLayout::new(&GridSpec {
            levels: 6,
            features: 2,
            log2_table: 10,
            base_res: 4,
            max_res: 40,
        })
        .unwrap();
        assert!(layout.levels.iter().any(|l| l.dense));
        assert!(layout.levels.iter().any(|l| !l.dense));
        Arc::new(layout)
    }

    fn random(n: usize, lo: f32, hi: f32, seed: u64) -> Vec<f32> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n).map(|_| rng.random_range(lo..hi)).collect()
    }

    /// Points inside the cube, a few outside (clamped) and some on its faces and corners.
    fn positions(n: usize) -> Vec<f32> {
        let mut p = random(3 * n, -0.1, 1.1, 7);
        p[..12].copy_from_slice(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.5, 1.0, 0.25, 0.0]);
        p
    }

    fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    #[test]
    fn forward_matches_the_cpu_kernel() {
        let layout = layout();
        let device = gpu();
        let n = 3000;
        let table = random(layout.params(), -1.0, 1.0, 3);
        let pos = positions(n);
        let expected = hash::forward(&layout, &table, &pos);
        let t = Tensor::<1>::from_data(TensorData::new(table.clone(), [table.len()]), &device);
        let p = Tensor::<2>::from_data(TensorData::new(pos, [n, 3]), &device);
        let out = op::encode(t, p, &layout);
        assert_eq!(out.dims(), [n, layout.out_dim()]);
        let got = tensor_values(out);
        let err = max_abs_diff(&got, &expected);
        eprintln!(
            "hash forward, gpu vs cpu: max |Δ| {err:.2e} over {} values",
            got.len()
        );
        assert!(err < 1e-5, "max |Δ| {err}");
    }

    #[test]
    fn backward_matches_the_cpu_kernel() {
        let layout = layout();
        let device = gpu().autodiff();
        let n = 3000;
        let table = random(layout.params(), -1.0, 1.0, 4);
        let pos = positions(n);
        let mut w = random(n * layout.out_dim(), -1.0, 1.0, 5);
        // Rays that contributed nothing: their zero gradients take the kernel's early exit.
        w[..layout.out_dim() * 10].fill(0.0);
        let expected = hash::backward(&layout, &pos, &w);
        let t = Tensor::<1>::from_data(TensorData::new(table.clone(), [table.len()]), &device)
            .require_grad();
        let p = Tensor::<2>::from_data(TensorData::new(pos, [n, 3]), &device);
        let wt = Tensor::<2>::from_data(TensorData::new(w, [n, layout.out_dim()]), &device);
        let grads = (op::encode(t.clone(), p, &layout) * wt).sum().backward();
        let got = tensor_values(t.grad(&grads).expect("table gradient"));
        // Atomic adds land in any order, so sums of many terms round differently.
        let scale = expected.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let err = max_abs_diff(&got, &expected);
        eprintln!(
            "hash backward, gpu vs cpu: max |Δ| {err:.2e} (largest entry {scale:.2}) over {} entries",
            got.len()
        );
        assert!(err < 1e-5 * scale.max(1.0), "max |Δ| {err}");
        assert!(got.iter().any(|&g| g != 0.0));
    }

    /// Both atomic adds against the CPU kernel, whichever the adapter would choose.
    #[test]
    fn both_atomic_adds_give_the_cpu_gradient() {
        let layout = layout();
        let device = gpu();
        let n = 2000;
        let pos = positions(n);
        let w = random(n * layout.out_dim(), -1.0, 1.0, 6);
        let expected = hash::backward(&layout, &pos, &w);
        let scale = expected.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let burn::backend::DispatchDevice::Cube(cube) = device.as_dispatch() else {
            panic!("not a cube device: {device:?}");
        };
        let client = cube.client();
        let upload = |v: &[f32], shape: [usize; 2]| super::upload(&client, cube, shape, v);
        let native_available = super::native_float_atomics(&client);
        eprintln!("adapter adds f32 atomically: {native_available}");
        for native in [false, true] {
            if native && !native_available {
                continue;
            }
            let p = upload(&pos, [n, 3]);
            let d = upload(&w, [n, layout.out_dim()]);
            let g = super::backward_with(&layout, p, d, native);
            let got: Vec<f32> = burn_cubecl::ops::into_data_sync(g).try_to_vec().unwrap();
            let err = max_abs_diff(&got, &expected);
            eprintln!("native atomics {native}: max |Δ| {err:.2e}");
            assert!(
                err < 1e-5 * scale.max(1.0),
                "native {native}: max |Δ| {err}"
            );
        }
    }

    #[test]
    fn large_batches_split_into_launches() {
        // More (point, level) threads than one launch takes, so the second launch's offset is
        // exercised; a wrong offset leaves the tail of the output unwritten or misplaced.
        let layout = Arc::new(
            GridLayout::new(&GridSpec {
                levels: 2,
                features: 1,
                log2_table: 6,
                base_res: 2,
                max_res: 3,
            })
            .unwrap(),
        );
        let n = super::MAX_THREADS_PER_LAUNCH / 2 + 1000;
        let device = gpu();
        let table = random(layout.params(), -1.0, 1.0, 8);
        let pos = random(3 * n, 0.0, 1.0, 9);
        let expected = hash::forward(&layout, &table, &pos);
        let t = Tensor::<1>::from_data(TensorData::new(table.clone(), [table.len()]), &device);
        let p = Tensor::<2>::from_data(TensorData::new(pos, [n, 3]), &device);
        let got = tensor_values(op::encode(t, p, &layout));
        assert!(max_abs_diff(&got, &expected) < 1e-5);
    }
}
