//! The tile rasteriser's GPU kernels (CubeCL, burn's `Cube` backend; built with `--features gpu`).
//!
//! These take splats already projected to the screen (`project_gpu.rs` does that with burn
//! tensor operations, differentiated by burn) and do the per-pixel work, which is where a
//! training step spends its time:
//!
//! 1. **Tile lists.** One thread per splat counts the 16×16 tiles its footprint covers (the
//!    same `tile_range` as the CPU rasteriser). The splats are radix-sorted by depth (`sort_gpu`,
//!    stable, so equal depths keep index order), their counts are scanned in that order into
//!    offsets, and one thread per splat writes a (tile, splat) pair per covered tile. A second
//!    stable radix sort over the tile index's bits only then gives the CPU's order exactly (a
//!    global depth sort, ties by index, then binning), so both composite the same splats in the
//!    same order. A last pass marks where each tile's run starts and ends.
//! 2. **Forward.** One 16×16 cube per tile, one thread per pixel: front-to-back alpha
//!    compositing with the CPU's rules (skip α < 1/255, α ≤ 0.99, stop before the transmittance
//!    falls below 1e−4), writing the image, the final transmittance and how many list entries
//!    each pixel walked. The tile's threads load the list into shared memory 256 splats at a
//!    time, together, and the tile stops when all its pixels have.
//! 3. **Backward.** The same threads walk their lists back to front (loaded into shared memory
//!    the same way, from the furthest entry any pixel of the tile reached), recover the
//!    transmittance by division, and add each splat's screen-space gradient (mean, conic,
//!    colour, opacity) with atomic float adds (the adapter's own, or the compare-and-swap loop
//!    of `field/cube.rs`), so the per-splat sums need no second pass.

use burn::backend::Cube;
use burn::backend::tensor::FloatTensor;
use burn::tensor::{DType, Shape};
use burn_cubecl::cubecl::prelude::*;
use burn_cubecl::cubecl::{self, CubeCount, CubeDim};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::{empty_device_dtype, zeros_client};
use burn_cubecl::tensor::CubeTensor;

use crate::compute::cube::{AtomicAddF32, CasAdd, NativeAdd, native_float_atomics, upload};
use crate::field::gs::sort_gpu::{
    bits_below, exclusive_scan, linear, radix_sort_pairs, u32_tensor,
};

use super::constants::{ALPHA_MAX, ALPHA_MIN, T_MIN};
/// The tile side as the kernels index with it.
const TILE: u32 = super::constants::TILE as u32;
/// Splats a forward tile loads into shared memory at a time: one per thread.
const BATCH: usize = (TILE * TILE) as usize;
/// Screen-space gradient entries per splat: mean (2), conic (3), colour (3), opacity (1).
pub const GRAD2D: usize = 9;

/// The inclusive tile rectangle of splat `i`'s footprint, as `tile_range` in `raster.rs`.
#[cube]
fn tile_rect(
    mean2d: &Tensor<f32>,
    radius: f32,
    i: usize,
    tiles_x: u32,
    tiles_y: u32,
) -> (u32, u32, u32, u32) {
    let mx = mean2d[i * 2];
    let my = mean2d[i * 2 + 1];
    let x0 = u32::cast_from(max((mx - radius).floor(), 0.0f32)) / TILE;
    let y0 = u32::cast_from(max((my - radius).floor(), 0.0f32)) / TILE;
    let x1 = min(
        u32::cast_from(max((mx + radius).ceil(), 0.0f32)) / TILE,
        tiles_x - 1,
    );
    let y1 = min(
        u32::cast_from(max((my + radius).ceil(), 0.0f32)) / TILE,
        tiles_y - 1,
    );
    (x0, y0, x1, y1)
}

/// `aux [N, 3]` holds (depth, radius, min_power) per splat; radius 0 = culled.
#[cube(launch_unchecked)]
fn tile_count_kernel(
    mean2d: &Tensor<f32>,
    aux: &Tensor<f32>,
    counts: &mut Tensor<u32>,
    n: u32,
    tiles_x: u32,
    tiles_y: u32,
) {
    let i = ABSOLUTE_POS;
    if i >= n as usize {
        terminate!();
    }
    let radius = aux[i * 3 + 1];
    let mut count = 0u32;
    if radius > 0.0f32 {
        let (x0, y0, x1, y1) = tile_rect(mean2d, radius, i, tiles_x, tiles_y);
        if x1 >= x0 && y1 >= y0 {
            count = (x1 - x0 + 1) * (y1 - y0 + 1);
        }
    }
    counts[i] = count;
}

/// Depth keys for the depth sort: positive floats order as their bits. Culled splats (radius 0,
/// depth possibly negative) cover no tile, so where they sort does not matter.
#[cube(launch_unchecked)]
fn depth_keys_kernel(aux: &Tensor<f32>, keys: &mut Tensor<u32>, index: &mut Tensor<u32>, n: u32) {
    let i = ABSOLUTE_POS;
    if i >= n as usize {
        terminate!();
    }
    keys[i] = aux[i * 3].to_bits();
    index[i] = i as u32;
}

/// `out[r] = values[order[r]]`.
#[cube(launch_unchecked)]
fn gather_u32_kernel(values: &Tensor<u32>, order: &Tensor<u32>, out: &mut Tensor<u32>, n: u32) {
    let r = ABSOLUTE_POS;
    if r >= n as usize {
        terminate!();
    }
    out[r] = values[order[r] as usize];
}

/// One (tile, splat) pair per covered tile, the splats taken in depth order (`order`), each at
/// its offset in that order.
#[cube(launch_unchecked)]
#[allow(clippy::too_many_arguments)]
fn emit_keys_kernel(
    mean2d: &Tensor<f32>,
    aux: &Tensor<f32>,
    order: &Tensor<u32>,
    offsets: &Tensor<u32>,
    key_tile: &mut Tensor<u32>,
    key_splat: &mut Tensor<u32>,
    n: u32,
    tiles_x: u32,
    tiles_y: u32,
) {
    let r = ABSOLUTE_POS;
    if r >= n as usize {
        terminate!();
    }
    let i = order[r] as usize;
    let radius = aux[i * 3 + 1];
    if radius <= 0.0f32 {
        terminate!();
    }
    let (x0, y0, x1, y1) = tile_rect(mean2d, radius, i, tiles_x, tiles_y);
    let mut o = offsets[r] as usize;
    for ty in y0..y1 + 1 {
        for tx in x0..x1 + 1 {
            key_tile[o] = ty * tiles_x + tx;
            key_splat[o] = i as u32;
            o += 1;
        }
    }
}

/// `ranges [tiles, 2]`: the first and one-past-last sorted key of each tile (0, 0 if none).
#[cube(launch_unchecked)]
fn tile_ranges_kernel(key_tile: &Tensor<u32>, ranges: &mut Tensor<u32>, total: u32) {
    let i = ABSOLUTE_POS;
    if i >= total as usize {
        terminate!();
    }
    let t = key_tile[i] as usize;
    if i == 0 || key_tile[i - 1] as usize != t {
        ranges[t * 2] = i as u32;
    }
    if i + 1 == total as usize || key_tile[i + 1] as usize != t {
        ranges[t * 2 + 1] = i as u32 + 1;
    }
}

/// Floats per splat in a shared-memory batch: mean (2), conic (3), colour (3), opacity and the
/// falloff exponent's lower bound.
const BATCH_STRIDE: usize = 10;

/// Copies splat `g` into entry `local` of a shared-memory batch.
#[cube]
#[allow(clippy::too_many_arguments)]
fn load_batch_entry(
    mean2d: &Tensor<f32>,
    conic: &Tensor<f32>,
    color: &Tensor<f32>,
    opacity: &Tensor<f32>,
    aux: &Tensor<f32>,
    g: usize,
    batch: &mut Shared<[f32]>,
    local: usize,
) {
    let o = local * BATCH_STRIDE;
    batch[o] = mean2d[g * 2];
    batch[o + 1] = mean2d[g * 2 + 1];
    batch[o + 2] = conic[g * 3];
    batch[o + 3] = conic[g * 3 + 1];
    batch[o + 4] = conic[g * 3 + 2];
    batch[o + 5] = color[g * 3];
    batch[o + 6] = color[g * 3 + 1];
    batch[o + 7] = color[g * 3 + 2];
    batch[o + 8] = opacity[g];
    batch[o + 9] = aux[g * 3 + 2];
}

/// Batch entry `j`'s Gaussian falloff exponent at a pixel centre, and the offsets from its mean.
#[cube]
fn batch_power(batch: &Shared<[f32]>, j: usize, fx: f32, fy: f32) -> (f32, f32, f32) {
    let o = j * BATCH_STRIDE;
    let dx = fx - batch[o];
    let dy = fy - batch[o + 1];
    let a = batch[o + 2];
    let b = batch[o + 3];
    let c = batch[o + 4];
    (-0.5f32 * (a * dx * dx + c * dy * dy) - b * dx * dy, dx, dy)
}

/// One thread per pixel of a 16×16 tile. The tile's threads load its list in batches of 256
/// splats into shared memory together, so each splat is read from device memory once per tile
/// instead of once per pixel, and stop when every pixel's transmittance has run out.
#[cube(launch_unchecked)]
fn forward_kernel(
    mean2d: &Tensor<f32>,
    conic: &Tensor<f32>,
    color: &Tensor<f32>,
    opacity: &Tensor<f32>,
    aux: &Tensor<f32>,
    sorted_splats: &Tensor<u32>,
    ranges: &Tensor<u32>,
    background: &Tensor<f32>,
    image: &mut Tensor<f32>,
    final_t: &mut Tensor<f32>,
    n_walked: &mut Tensor<u32>,
    width: u32,
    height: u32,
    tiles_x: u32,
) {
    let mut batch = Shared::<[f32]>::new_slice(BATCH * BATCH_STRIDE);
    let mut bounds = Shared::<[u32]>::new_slice(2usize);
    let finished = Shared::<[Atomic<u32>]>::new_slice(1usize);
    let px = CUBE_POS_X * TILE + UNIT_POS_X;
    let py = CUBE_POS_Y * TILE + UNIT_POS_Y;
    let local = (UNIT_POS_Y * TILE + UNIT_POS_X) as usize;
    if local == 0 {
        let tile = (CUBE_POS_Y * tiles_x + CUBE_POS_X) as usize;
        bounds[0] = ranges[tile * 2];
        bounds[1] = ranges[tile * 2 + 1];
        finished[0].store(0u32);
    }
    sync_cube();
    // Read through the uniform load, so the batch loop's barriers sit in uniform control flow
    // (WGSL requires it; every thread sees the same bounds anyway).
    let start = workgroup_uniform_load(&bounds[0]) as usize;
    let end = workgroup_uniform_load(&bounds[1]) as usize;
    // Pixels past the image's edge help load the batches but composite nothing.
    let mut done = px >= width || py >= height;
    if done {
        finished[0].fetch_add(1u32);
    }
    let fx = f32::cast_from(px) + 0.5f32;
    let fy = f32::cast_from(py) + 0.5f32;
    let mut t = 1.0f32;
    let mut r = 0.0f32;
    let mut gr = 0.0f32;
    let mut b = 0.0f32;
    let mut walked = 0u32;
    let mut batch_start = start;
    loop {
        if batch_start >= end {
            break;
        }
        let k = batch_start + local;
        if k < end {
            let g = sorted_splats[k] as usize;
            load_batch_entry(mean2d, conic, color, opacity, aux, g, &mut batch, local);
        }
        sync_cube();
        if !done {
            let count = min(end - batch_start, BATCH);
            for j in 0..count {
                let (power, _dx, _dy) = batch_power(&batch, j, fx, fy);
                walked = (batch_start + j - start) as u32 + 1;
                if power <= 0.0f32 && power >= batch[j * BATCH_STRIDE + 9] {
                    let alpha = min(batch[j * BATCH_STRIDE + 8] * power.exp(), ALPHA_MAX);
                    if alpha >= ALPHA_MIN {
                        let next_t = t * (1.0f32 - alpha);
                        if next_t < T_MIN {
                            walked -= 1;
                            done = true;
                            break;
                        }
                        let w = alpha * t;
                        r += batch[j * BATCH_STRIDE + 5] * w;
                        gr += batch[j * BATCH_STRIDE + 6] * w;
                        b += batch[j * BATCH_STRIDE + 7] * w;
                        t = next_t;
                    }
                }
            }
            if done {
                finished[0].fetch_add(1u32);
            }
        }
        batch_start += BATCH;
        // A barrier too: no thread loads the next batch while another still reads this one.
        if workgroup_uniform_load_atomic(&finished[0]) == BATCH as u32 {
            break;
        }
    }
    if px < width && py < height {
        let pix = (py * width + px) as usize;
        image[pix * 3] = r + t * background[0];
        image[pix * 3 + 1] = gr + t * background[1];
        image[pix * 3 + 2] = b + t * background[2];
        final_t[pix] = t;
        n_walked[pix] = walked;
    }
}

/// The forward's threads again, walking their lists back to front. The tile's threads load the
/// list into shared memory together, 256 entries at a time from the furthest any of its pixels
/// walked, and each pixel skips the entries past its own walk.
#[cube(launch_unchecked)]
fn backward_kernel<A: AtomicAddF32>(
    mean2d: &Tensor<f32>,
    conic: &Tensor<f32>,
    color: &Tensor<f32>,
    opacity: &Tensor<f32>,
    aux: &Tensor<f32>,
    sorted_splats: &Tensor<u32>,
    ranges: &Tensor<u32>,
    background: &Tensor<f32>,
    final_t: &Tensor<f32>,
    n_walked: &Tensor<u32>,
    d_image: &Tensor<f32>,
    grad2d: &mut Tensor<Atomic<A::Proxy>>,
    width: u32,
    height: u32,
    tiles_x: u32,
) {
    let mut batch_splat = Shared::<[u32]>::new_slice(BATCH);
    let mut batch = Shared::<[f32]>::new_slice(BATCH * BATCH_STRIDE);
    let mut bounds = Shared::<[u32]>::new_slice(1usize);
    let furthest = Shared::<[Atomic<u32>]>::new_slice(1usize);
    let px = CUBE_POS_X * TILE + UNIT_POS_X;
    let py = CUBE_POS_Y * TILE + UNIT_POS_Y;
    let local = (UNIT_POS_Y * TILE + UNIT_POS_X) as usize;
    if local == 0 {
        bounds[0] = ranges[(CUBE_POS_Y * tiles_x + CUBE_POS_X) as usize * 2];
        furthest[0].store(0u32);
    }
    sync_cube();
    let start = workgroup_uniform_load(&bounds[0]) as usize;
    // Pixels off the image or without gradient walk nothing but help load the batches.
    let mut my_end = start;
    let mut dr = 0.0f32;
    let mut dg = 0.0f32;
    let mut db = 0.0f32;
    let mut t_after = 1.0f32;
    if px < width && py < height {
        let pix = (py * width + px) as usize;
        dr = d_image[pix * 3];
        dg = d_image[pix * 3 + 1];
        db = d_image[pix * 3 + 2];
        if dr != 0.0f32 || dg != 0.0f32 || db != 0.0f32 {
            my_end = start + n_walked[pix] as usize;
            t_after = final_t[pix];
        }
    }
    furthest[0].fetch_max(my_end as u32);
    let end = workgroup_uniform_load_atomic(&furthest[0]) as usize;
    let fx = f32::cast_from(px) + 0.5f32;
    let fy = f32::cast_from(py) + 0.5f32;
    // Colour of everything behind the current splat, normalised by the transmittance in
    // front of it; starts as the background.
    let mut behind_r = background[0];
    let mut behind_g = background[1];
    let mut behind_b = background[2];
    let mut batch_end = end;
    loop {
        if batch_end <= start {
            break;
        }
        let mut batch_start = start;
        if batch_end - start > BATCH {
            batch_start = batch_end - BATCH;
        }
        let k = batch_start + local;
        if k < batch_end {
            let g = sorted_splats[k] as usize;
            batch_splat[local] = g as u32;
            load_batch_entry(mean2d, conic, color, opacity, aux, g, &mut batch, local);
        }
        sync_cube();
        let mut j = batch_end - batch_start;
        loop {
            if j == 0 {
                break;
            }
            j -= 1;
            if batch_start + j < my_end {
                let (power, dx, dy) = batch_power(&batch, j, fx, fy);
                if power <= 0.0f32 && power >= batch[j * BATCH_STRIDE + 9] {
                    let gauss = power.exp();
                    let raw_alpha = batch[j * BATCH_STRIDE + 8] * gauss;
                    let alpha = min(raw_alpha, ALPHA_MAX);
                    if alpha >= ALPHA_MIN {
                        let t_before = t_after / (1.0f32 - alpha);
                        let weight = alpha * t_before;
                        let cr = batch[j * BATCH_STRIDE + 5];
                        let cg = batch[j * BATCH_STRIDE + 6];
                        let cb = batch[j * BATCH_STRIDE + 7];
                        let o = batch_splat[j] as usize * 9;
                        A::add(&mut grad2d[o + 5], weight * dr);
                        A::add(&mut grad2d[o + 6], weight * dg);
                        A::add(&mut grad2d[o + 7], weight * db);
                        let d_alpha =
                            ((cr - behind_r) * dr + (cg - behind_g) * dg + (cb - behind_b) * db)
                                * t_before;
                        behind_r = alpha * cr + (1.0f32 - alpha) * behind_r;
                        behind_g = alpha * cg + (1.0f32 - alpha) * behind_g;
                        behind_b = alpha * cb + (1.0f32 - alpha) * behind_b;
                        t_after = t_before;
                        // A clamped α passes no gradient to opacity or shape.
                        if raw_alpha < ALPHA_MAX {
                            A::add(&mut grad2d[o + 8], gauss * d_alpha);
                            let d_power = alpha * d_alpha;
                            let a = batch[j * BATCH_STRIDE + 2];
                            let b = batch[j * BATCH_STRIDE + 3];
                            let c = batch[j * BATCH_STRIDE + 4];
                            A::add(&mut grad2d[o], d_power * (a * dx + b * dy));
                            A::add(&mut grad2d[o + 1], d_power * (b * dx + c * dy));
                            A::add(&mut grad2d[o + 2], d_power * (-0.5f32 * dx * dx));
                            A::add(&mut grad2d[o + 3], d_power * (-dx * dy));
                            A::add(&mut grad2d[o + 4], d_power * (-0.5f32 * dy * dy));
                        }
                    }
                }
            }
        }
        batch_end = batch_start;
        // No thread loads the next batch while another still reads this one.
        sync_cube();
    }
}

/// Splits `grad2d [N, 9]` into the four parameter gradients and the densification probe's
/// (‖∂L/∂μ₂‖ in NDC units, radius / larger image side), as `raster::backward` reports them.
#[cube(launch_unchecked)]
fn split_gradients_kernel(
    grad2d: &Tensor<f32>,
    aux: &Tensor<f32>,
    d_mean2d: &mut Tensor<f32>,
    d_conic: &mut Tensor<f32>,
    d_color: &mut Tensor<f32>,
    d_opacity: &mut Tensor<f32>,
    probe: &mut Tensor<f32>,
    n: u32,
    half_width: f32,
    half_height: f32,
    side: f32,
) {
    let i = ABSOLUTE_POS;
    if i >= n as usize {
        terminate!();
    }
    let o = i * 9;
    d_mean2d[i * 2] = grad2d[o];
    d_mean2d[i * 2 + 1] = grad2d[o + 1];
    d_conic[i * 3] = grad2d[o + 2];
    d_conic[i * 3 + 1] = grad2d[o + 3];
    d_conic[i * 3 + 2] = grad2d[o + 4];
    d_color[i * 3] = grad2d[o + 5];
    d_color[i * 3 + 1] = grad2d[o + 6];
    d_color[i * 3 + 2] = grad2d[o + 7];
    d_opacity[i] = grad2d[o + 8];
    let gx = grad2d[o] * half_width;
    let gy = grad2d[o + 1] * half_height;
    probe[i * 2] = (gx * gx + gy * gy).sqrt();
    probe[i * 2 + 1] = max(aux[i * 3 + 1], 0.0f32) / side;
}

/// The image size and tile grid of a render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
}

impl Frame {
    fn tiles_x(&self) -> usize {
        self.width.div_ceil(TILE as usize)
    }
    fn tiles_y(&self) -> usize {
        self.height.div_ceil(TILE as usize)
    }
    fn tiles(&self) -> usize {
        self.tiles_x() * self.tiles_y()
    }
}

/// The splats on the screen, as the forward and backward kernels read them. All contiguous.
#[derive(Clone, Debug)]
pub struct ScreenSplats {
    /// `[N, 2]` pixel coordinates of the means.
    pub mean2d: CubeTensor,
    /// `[N, 3]` inverse 2D covariance (a, b, c).
    pub conic: CubeTensor,
    /// `[N, 3]` colour after the clamp at zero.
    pub color: CubeTensor,
    /// `[N]` opacity after the sigmoid.
    pub opacity: CubeTensor,
    /// `[N, 3]` depth, footprint radius in pixels (0 = culled) and `ln(1/(255·opacity))`.
    pub aux: CubeTensor,
}

impl ScreenSplats {
    pub fn new(
        mean2d: CubeTensor,
        conic: CubeTensor,
        color: CubeTensor,
        opacity: CubeTensor,
        aux: CubeTensor,
    ) -> Self {
        Self {
            mean2d: into_contiguous(mean2d),
            conic: into_contiguous(conic),
            color: into_contiguous(color),
            opacity: into_contiguous(opacity),
            aux: into_contiguous(aux),
        }
    }

    fn len(&self) -> usize {
        self.opacity.meta.shape()[0]
    }
}

/// What the backward needs from a forward: the sorted lists and each pixel's walk.
#[derive(Clone, Debug)]
pub struct ForwardState {
    pub frame: Frame,
    sorted_splats: CubeTensor,
    ranges: CubeTensor,
    background: CubeTensor,
    final_t: CubeTensor,
    n_walked: CubeTensor,
    /// Tile-list entries over all tiles.
    pub intersections: usize,
}

fn f32_tensor(like: &CubeTensor, shape: Vec<usize>) -> CubeTensor {
    empty_device_dtype(
        like.client.clone(),
        like.device.clone(),
        Shape::from(shape),
        DType::F32,
    )
}

/// The tile lists of `splats` for `frame`: sorted splat indices and `[tiles, 2]` ranges.
fn tile_lists(splats: &ScreenSplats, frame: Frame) -> (CubeTensor, CubeTensor, usize) {
    let n = splats.len();
    let like = &splats.aux;
    let client = &like.client;
    let (tx, ty) = (frame.tiles_x() as u32, frame.tiles_y() as u32);
    let counts = u32_tensor(like, vec![n.max(1)], true);
    let depth_keys = u32_tensor(like, vec![n.max(1)], false);
    let index = u32_tensor(like, vec![n.max(1)], false);
    let (count, dim) = linear(client, n);
    // SAFETY: thread i < n reads row i of mean2d and aux and writes entry i of its outputs.
    unsafe {
        tile_count_kernel::launch_unchecked(
            client,
            count.clone(),
            dim,
            splats.mean2d.clone().into_tensor_arg(),
            splats.aux.clone().into_tensor_arg(),
            counts.clone().into_tensor_arg(),
            n as u32,
            tx,
            ty,
        );
        depth_keys_kernel::launch_unchecked(
            client,
            count.clone(),
            dim,
            splats.aux.clone().into_tensor_arg(),
            depth_keys.clone().into_tensor_arg(),
            index.clone().into_tensor_arg(),
            n as u32,
        );
    }
    let (_, order) = radix_sort_pairs(depth_keys, index, n, 32);
    let counts_in_order = u32_tensor(like, vec![n.max(1)], true);
    // SAFETY: `order` is a permutation of [0, n); thread r < n writes entry r.
    unsafe {
        gather_u32_kernel::launch_unchecked(
            client,
            count.clone(),
            dim,
            counts.into_tensor_arg(),
            order.clone().into_tensor_arg(),
            counts_in_order.clone().into_tensor_arg(),
            n as u32,
        );
    }
    let (offsets, total) = exclusive_scan(&counts_in_order, n);
    let key_tile = u32_tensor(like, vec![total.max(1)], false);
    let key_splat = u32_tensor(like, vec![total.max(1)], false);
    // SAFETY: the splat of rank r writes entries [offsets[r], offsets[r] + its count), inside
    // `total`.
    unsafe {
        emit_keys_kernel::launch_unchecked(
            client,
            count,
            dim,
            splats.mean2d.clone().into_tensor_arg(),
            splats.aux.clone().into_tensor_arg(),
            order.into_tensor_arg(),
            offsets.into_tensor_arg(),
            key_tile.clone().into_tensor_arg(),
            key_splat.clone().into_tensor_arg(),
            n as u32,
            tx,
            ty,
        );
    }
    let (key_tile, sorted_splats) =
        radix_sort_pairs(key_tile, key_splat, total, bits_below(frame.tiles()));
    let ranges = u32_tensor(like, vec![frame.tiles() * 2], true);
    if total > 0 {
        let (count, dim) = linear(client, total);
        // SAFETY: entries below `total` hold real tiles (< tiles).
        unsafe {
            tile_ranges_kernel::launch_unchecked(
                client,
                count,
                dim,
                key_tile.into_tensor_arg(),
                ranges.clone().into_tensor_arg(),
                total as u32,
            );
        }
    }
    (sorted_splats, ranges, total)
}

fn pixel_launch(frame: Frame) -> (CubeCount, CubeDim) {
    (
        CubeCount::Static(frame.tiles_x() as u32, frame.tiles_y() as u32, 1),
        CubeDim::new_2d(TILE, TILE),
    )
}

/// Renders `[H, W, 3]` over `background`, and what the backward needs.
pub fn forward(
    splats: &ScreenSplats,
    frame: Frame,
    background: [f32; 3],
) -> (FloatTensor<Cube>, ForwardState) {
    let like = &splats.aux;
    let client = &like.client;
    let (sorted_splats, ranges, intersections) = tile_lists(splats, frame);
    let (w, h) = (frame.width, frame.height);
    let image = f32_tensor(like, vec![h, w, 3]);
    let final_t = f32_tensor(like, vec![h * w]);
    let n_walked = u32_tensor(like, vec![h * w], false);
    let background = upload(&like.client, &like.device, [3], &background);
    let (count, dim) = pixel_launch(frame);
    // SAFETY: pixel threads inside the image read their tile's range of `sorted_splats`, whose
    // entries are splat indices < N, and write their own pixel.
    unsafe {
        forward_kernel::launch_unchecked(
            client,
            count,
            dim,
            splats.mean2d.clone().into_tensor_arg(),
            splats.conic.clone().into_tensor_arg(),
            splats.color.clone().into_tensor_arg(),
            splats.opacity.clone().into_tensor_arg(),
            splats.aux.clone().into_tensor_arg(),
            sorted_splats.clone().into_tensor_arg(),
            ranges.clone().into_tensor_arg(),
            background.clone().into_tensor_arg(),
            image.clone().into_tensor_arg(),
            final_t.clone().into_tensor_arg(),
            n_walked.clone().into_tensor_arg(),
            w as u32,
            h as u32,
            frame.tiles_x() as u32,
        );
    }
    (
        image,
        ForwardState {
            frame,
            sorted_splats,
            ranges,
            background,
            final_t,
            n_walked,
            intersections,
        },
    )
}

/// The screen-space gradients of a render.
#[derive(Clone, Debug)]
pub struct ScreenGradients {
    pub mean2d: CubeTensor,
    pub conic: CubeTensor,
    pub color: CubeTensor,
    pub opacity: CubeTensor,
    /// `[N, 2]`: (‖∂L/∂μ₂‖ in NDC units, radius as a fraction of the larger image side).
    pub probe: CubeTensor,
}

/// Gradients of the loss for `d_image = ∂L/∂image`, with the adapter's atomic float add
/// where it has one.
pub fn backward(splats: &ScreenSplats, fwd: &ForwardState, d_image: CubeTensor) -> ScreenGradients {
    let native = native_float_atomics(&splats.aux.client);
    backward_with(splats, fwd, d_image, native)
}

pub(crate) fn backward_with(
    splats: &ScreenSplats,
    fwd: &ForwardState,
    d_image: CubeTensor,
    native: bool,
) -> ScreenGradients {
    let d_image = into_contiguous(d_image);
    let like = &splats.aux;
    let client = &like.client;
    let n = splats.len();
    let grad2d = zeros_client(
        client.clone(),
        like.device.clone(),
        Shape::new([n.max(1) * GRAD2D]),
        DType::F32,
    );
    let frame = fwd.frame;
    let (count, dim) = pixel_launch(frame);
    let launch = if native {
        backward_kernel::launch_unchecked::<NativeAdd>
    } else {
        backward_kernel::launch_unchecked::<CasAdd>
    };
    // SAFETY: as in `forward`; the gradient rows are splat indices < N, 9 entries each.
    unsafe {
        launch(
            client,
            count,
            dim,
            splats.mean2d.clone().into_tensor_arg(),
            splats.conic.clone().into_tensor_arg(),
            splats.color.clone().into_tensor_arg(),
            splats.opacity.clone().into_tensor_arg(),
            splats.aux.clone().into_tensor_arg(),
            fwd.sorted_splats.clone().into_tensor_arg(),
            fwd.ranges.clone().into_tensor_arg(),
            fwd.background.clone().into_tensor_arg(),
            fwd.final_t.clone().into_tensor_arg(),
            fwd.n_walked.clone().into_tensor_arg(),
            d_image.into_tensor_arg(),
            grad2d.clone().into_tensor_arg(),
            frame.width as u32,
            frame.height as u32,
            frame.tiles_x() as u32,
        );
    }
    let out = ScreenGradients {
        mean2d: f32_tensor(like, vec![n, 2]),
        conic: f32_tensor(like, vec![n, 3]),
        color: f32_tensor(like, vec![n, 3]),
        opacity: f32_tensor(like, vec![n]),
        probe: f32_tensor(like, vec![n, 2]),
    };
    if n > 0 {
        let (count, dim) = linear(client, n);
        // SAFETY: thread i < n reads row i of grad2d and aux and writes row i of each output.
        unsafe {
            split_gradients_kernel::launch_unchecked(
                client,
                count,
                dim,
                grad2d.into_tensor_arg(),
                splats.aux.clone().into_tensor_arg(),
                out.mean2d.clone().into_tensor_arg(),
                out.conic.clone().into_tensor_arg(),
                out.color.clone().into_tensor_arg(),
                out.opacity.clone().into_tensor_arg(),
                out.probe.clone().into_tensor_arg(),
                n as u32,
                0.5 * frame.width as f32,
                0.5 * frame.height as f32,
                frame.width.max(frame.height).max(1) as f32,
            );
        }
    }
    out
}
