//! The photometric loss `(1 − λ)·L1 + λ·(1 − SSIM)` and its gradient as CubeCL kernels, for
//! burn's `Cube` (wgpu) backend (built with `--features gpu`).
//!
//! The arithmetic is `loss.rs`'s, term for term: the five SSIM moments per channel are blurred
//! by the separable 11-tap Gaussian with zero padding, and the gradient is three more blurs of
//! per-pixel derivatives (the blur is self-adjoint). Written as burn tensor code the same loss
//! is some thirty launches forward, each with its own autodiff node (concatenations, two
//! 15-channel depthwise convolutions, the elementwise SSIM and their backwards); here it is
//! seven kernels and one autodiff node:
//!
//! - forward: the moments' row blur (computing x, y, x², y², xy on the fly, with ignored pixels
//!   taking the target's value), their column blur, the per-pixel SSIM terms and derivatives
//!   with a per-cube sum in shared memory, and one cube that sums the cubes' sums into the loss;
//! - backward: the derivatives' row and column blurs and one kernel that combines them with
//!   the L1 term and the upstream gradient.
//!
//! The two blurs go through device memory rather than a shared-memory tile: a 16×16 tile with
//! its 5-pixel halo holds 26²·15 floats, 40 KB, over WebGPU's 16 KB default for workgroup
//! storage. The sums are a tree in shared memory, then one cube over the per-cube sums, so the
//! loss is deterministic (no atomics).

use burn::backend::Cube;
use burn::backend::tensor::FloatTensor;
use burn::tensor::{DType, Shape};
use burn_cubecl::cubecl::prelude::*;
use burn_cubecl::cubecl::{self, CubeCount, CubeDim};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::empty_device_dtype;
use burn_cubecl::tensor::CubeTensor;

use super::loss::{C1, C2, WINDOW_RADIUS, gaussian_kernel};
use crate::compute::cube::upload;
use crate::field::gs::sort_gpu::linear;

const RADIUS: usize = WINDOW_RADIUS;
const TAPS: usize = 2 * WINDOW_RADIUS + 1;
/// Threads per cube of the sums (and pixels per partial sum).
const SUM_BLOCK: usize = 256;
/// Blurred moments per pixel: μx, μy, E[x²], E[y²], E[xy] for each of 3 channels, plane-major.
const MOMENT_PLANES: usize = 15;
/// Per-pixel derivatives of the loss (before normalisation) with respect to μx, E[x²] and
/// E[xy], per channel, plane-major.
const DERIVATIVE_PLANES: usize = 9;
/// The sums the forward keeps: |x − y|, (x − y)², SSIM, counted pixels.
const SUMS: usize = 4;

/// Whether pixel `p` counts (the mask is `[H, W, 1]`, 1 where it does).
#[cube]
fn counted(valid: &Tensor<f32>, p: usize, #[comptime] masked: bool) -> bool {
    let mut keep = true;
    if masked {
        keep = valid[p] > 0.5f32;
    }
    keep
}

/// Channel `ch` of the image the loss sees at pixel `p`: the render, or the target where the
/// pixel is ignored (so nothing there, not even a neighbour's window, depends on the render).
#[cube]
fn seen(
    render: &Tensor<f32>,
    target: &Tensor<f32>,
    valid: &Tensor<f32>,
    p: usize,
    ch: usize,
    #[comptime] masked: bool,
) -> f32 {
    let mut x = render[p * 3 + ch];
    if !counted(valid, p, masked) {
        x = target[p * 3 + ch];
    }
    x
}

/// The row blur of the five moments of each channel, computed from the images on the fly.
#[cube(launch_unchecked)]
#[allow(clippy::too_many_arguments)]
fn moment_rows_kernel(
    render: &Tensor<f32>,
    target: &Tensor<f32>,
    valid: &Tensor<f32>,
    taps: &Tensor<f32>,
    rows: &mut Tensor<f32>,
    width: u32,
    height: u32,
    #[comptime] masked: bool,
) {
    let p = ABSOLUTE_POS;
    let n = (width * height) as usize;
    if p >= n {
        terminate!();
    }
    let w = width as usize;
    let x = p % w;
    let row_start = p - x;
    for ch in 0..3usize {
        let mut mu_x = 0.0f32;
        let mut mu_y = 0.0f32;
        let mut e_xx = 0.0f32;
        let mut e_yy = 0.0f32;
        let mut e_xy = 0.0f32;
        for k in 0..TAPS {
            // Source column x + k − RADIUS, kept unsigned.
            let shifted = x + k;
            if shifted >= RADIUS && shifted < w + RADIUS {
                let q = row_start + shifted - RADIUS;
                let g = taps[k];
                let xv = seen(render, target, valid, q, ch, masked);
                let yv = target[q * 3 + ch];
                mu_x += g * xv;
                mu_y += g * yv;
                e_xx += g * xv * xv;
                e_yy += g * yv * yv;
                e_xy += g * xv * yv;
            }
        }
        rows[ch * n + p] = mu_x;
        rows[(3 + ch) * n + p] = mu_y;
        rows[(6 + ch) * n + p] = e_xx;
        rows[(9 + ch) * n + p] = e_yy;
        rows[(12 + ch) * n + p] = e_xy;
    }
}

/// The blur of `planes` planes of `width × height` along their rows or, with `along_columns`,
/// their columns: one thread per value.
#[cube(launch_unchecked)]
fn blur_kernel(
    input: &Tensor<f32>,
    taps: &Tensor<f32>,
    output: &mut Tensor<f32>,
    width: u32,
    height: u32,
    planes: u32,
    #[comptime] along_columns: bool,
) {
    let i = ABSOLUTE_POS;
    let n = (width * height) as usize;
    if i >= n * planes as usize {
        terminate!();
    }
    let w = width as usize;
    let p = i % n;
    let y = p / w;
    // Where the value sits along the line it is blurred along, the line's length and stride.
    let mut position = p - y * w;
    let mut length = w;
    let mut stride = 1usize;
    if along_columns {
        position = y;
        length = height as usize;
        stride = w;
    }
    let line_start = i - position * stride;
    let mut acc = 0.0f32;
    for k in 0..TAPS {
        // Source position + k − RADIUS, kept unsigned.
        let shifted = position + k;
        if shifted >= RADIUS && shifted < length + RADIUS {
            acc += taps[k] * input[line_start + (shifted - RADIUS) * stride];
        }
    }
    output[i] = acc;
}

/// Adds the upper half of each of the `SUMS` shared arrays onto the lower one, down to entry 0.
/// Every thread of the cube calls it, so its barriers are uniform.
#[cube]
fn sum_in_shared(sums: &mut Shared<[f32]>, t: usize) {
    sync_cube();
    #[unroll]
    for level in 1..9u32 {
        let stride = SUM_BLOCK >> level;
        if t < stride {
            for k in 0..SUMS {
                sums[k * SUM_BLOCK + t] += sums[k * SUM_BLOCK + t + stride];
            }
        }
        sync_cube();
    }
}

/// Per pixel: the SSIM of each channel from the blurred moments, the loss's derivatives with
/// respect to the moments (times −λ; normalised in the backward), and per cube the sums of
/// |x − y|, (x − y)², SSIM and counted pixels into `partials [cubes, SUMS]`.
#[cube(launch_unchecked)]
#[allow(clippy::too_many_arguments)]
fn ssim_terms_kernel(
    moments: &Tensor<f32>,
    render: &Tensor<f32>,
    target: &Tensor<f32>,
    valid: &Tensor<f32>,
    derivatives: &mut Tensor<f32>,
    partials: &mut Tensor<f32>,
    pixels: u32,
    ssim_lambda: f32,
    #[comptime] masked: bool,
) {
    let mut sums = Shared::<[f32]>::new_slice(SUMS * SUM_BLOCK);
    let t = UNIT_POS_X as usize;
    let p = CUBE_POS * SUM_BLOCK + t;
    let n = pixels as usize;
    let mut l1 = 0.0f32;
    let mut sq = 0.0f32;
    let mut ssim = 0.0f32;
    let mut count = 0.0f32;
    if p < n {
        let keep = counted(valid, p, masked);
        if keep {
            count = 1.0f32;
        }
        for ch in 0..3usize {
            let mut d_mu = 0.0f32;
            let mut d_exx = 0.0f32;
            let mut d_exy = 0.0f32;
            if keep {
                let diff = render[p * 3 + ch] - target[p * 3 + ch];
                l1 += diff.abs();
                sq += diff * diff;
                let mx = moments[ch * n + p];
                let my = moments[(3 + ch) * n + p];
                let a1 = 2.0f32 * mx * my + C1;
                let a2 = 2.0f32 * (moments[(12 + ch) * n + p] - mx * my) + C2;
                let b1 = mx * mx + my * my + C1;
                let b2 = (moments[(6 + ch) * n + p] - mx * mx)
                    + (moments[(9 + ch) * n + p] - my * my)
                    + C2;
                let s = a1 * a2 / (b1 * b2);
                ssim += s;
                let dmu = (2.0f32 * my * a2 - 2.0f32 * my * a1) / (b1 * b2)
                    - s * (2.0f32 * mx / b1 - 2.0f32 * mx / b2);
                d_mu = -ssim_lambda * dmu;
                d_exx = ssim_lambda * s / b2;
                d_exy = -ssim_lambda * 2.0f32 * a1 / (b1 * b2);
            }
            derivatives[ch * n + p] = d_mu;
            derivatives[(3 + ch) * n + p] = d_exx;
            derivatives[(6 + ch) * n + p] = d_exy;
        }
    }
    sums[t] = l1;
    sums[SUM_BLOCK + t] = sq;
    sums[2 * SUM_BLOCK + t] = ssim;
    sums[3 * SUM_BLOCK + t] = count;
    sum_in_shared(&mut sums, t);
    if t == 0 {
        for k in 0..SUMS {
            partials[CUBE_POS * SUMS + k] = sums[k * SUM_BLOCK];
        }
    }
}

/// One cube: adds the per-cube sums into `totals [SUMS]` and writes the loss `[1]`.
#[cube(launch_unchecked)]
fn total_loss_kernel(
    partials: &Tensor<f32>,
    totals: &mut Tensor<f32>,
    loss: &mut Tensor<f32>,
    cubes: u32,
    ssim_lambda: f32,
) {
    let mut sums = Shared::<[f32]>::new_slice(SUMS * SUM_BLOCK);
    let t = UNIT_POS_X as usize;
    for k in 0..SUMS {
        let mut acc = 0.0f32;
        let mut c = t;
        while c < cubes as usize {
            acc += partials[c * SUMS + k];
            c += SUM_BLOCK;
        }
        sums[k * SUM_BLOCK + t] = acc;
    }
    sum_in_shared(&mut sums, t);
    if t == 0 {
        for k in 0..SUMS {
            totals[k] = sums[k * SUM_BLOCK];
        }
        let denom = 3.0f32 * max(sums[3 * SUM_BLOCK], 1.0f32);
        loss[0] = (1.0f32 - ssim_lambda) * sums[0] / denom
            + ssim_lambda * (1.0f32 - sums[2 * SUM_BLOCK] / denom);
    }
}

/// ∂loss/∂render from the blurred derivatives, the L1 term and the upstream gradient `[1]`.
#[cube(launch_unchecked)]
#[allow(clippy::too_many_arguments)]
fn combine_gradient_kernel(
    render: &Tensor<f32>,
    target: &Tensor<f32>,
    valid: &Tensor<f32>,
    blurred: &Tensor<f32>,
    totals: &Tensor<f32>,
    upstream: &Tensor<f32>,
    d_render: &mut Tensor<f32>,
    pixels: u32,
    ssim_lambda: f32,
    #[comptime] masked: bool,
) {
    let p = ABSOLUTE_POS;
    let n = pixels as usize;
    if p >= n {
        terminate!();
    }
    let keep = counted(valid, p, masked);
    let scale = upstream[0] / (3.0f32 * max(totals[3], 1.0f32));
    for ch in 0..3usize {
        let mut g = 0.0f32;
        if keep {
            let x = render[p * 3 + ch];
            let y = target[p * 3 + ch];
            let mut sign = 1.0f32;
            if x - y < 0.0f32 {
                sign = -1.0f32;
            }
            g = scale
                * ((1.0f32 - ssim_lambda) * sign
                    + blurred[ch * n + p]
                    + 2.0f32 * x * blurred[(3 + ch) * n + p]
                    + y * blurred[(6 + ch) * n + p]);
        }
        d_render[p * 3 + ch] = g;
    }
}

fn f32_tensor(like: &CubeTensor, shape: Vec<usize>) -> CubeTensor {
    empty_device_dtype(
        like.client.clone(),
        like.device.clone(),
        Shape::from(shape),
        DType::F32,
    )
}

/// What the backward needs from the forward.
#[derive(Clone, Debug)]
pub struct LossState {
    render: CubeTensor,
    target: CubeTensor,
    /// The `[H, W, 1]` mask, or a one-element stand-in when every pixel counts.
    valid: CubeTensor,
    masked: bool,
    taps: CubeTensor,
    derivatives: CubeTensor,
    /// `[SUMS]`: |x − y|, (x − y)², SSIM, counted pixels.
    totals: CubeTensor,
    width: usize,
    height: usize,
    ssim_lambda: f32,
}

/// The loss `[1]` of `render` against `target` (both `[H, W, 3]`) over the pixels `valid`
/// (`[H, W, 1]`, 1 where a pixel counts) keeps, and what [`backward`] needs.
pub fn forward(
    render: FloatTensor<Cube>,
    target: FloatTensor<Cube>,
    valid: Option<FloatTensor<Cube>>,
    ssim_lambda: f32,
) -> (FloatTensor<Cube>, LossState) {
    let render = into_contiguous(render);
    let target = into_contiguous(target);
    let shape = render.meta.shape().to_vec();
    let (height, width) = (shape[0], shape[1]);
    let n = width * height;
    let client = &render.client;
    let masked = valid.is_some();
    let valid = match valid {
        Some(v) => into_contiguous(v),
        None => f32_tensor(&render, vec![1]),
    };
    let taps = upload(client, &render.device, [TAPS], &gaussian_kernel());
    let rows = f32_tensor(&render, vec![MOMENT_PLANES * n.max(1)]);
    let moments = f32_tensor(&render, vec![MOMENT_PLANES * n.max(1)]);
    let derivatives = f32_tensor(&render, vec![DERIVATIVE_PLANES * n.max(1)]);
    let cubes = n.div_ceil(SUM_BLOCK).max(1);
    let partials = f32_tensor(&render, vec![cubes * SUMS]);
    let totals = f32_tensor(&render, vec![SUMS]);
    let loss = f32_tensor(&render, vec![1]);
    let (pixel_count, pixel_dim) = linear(client, n);
    let (plane_count, plane_dim) = linear(client, n * MOMENT_PLANES);
    // SAFETY: thread p < n reads pixel p's row neighbours (clipped to the row) and writes
    // entry p of each plane; the column blur likewise within its plane; the terms kernel's
    // cube c writes partial row c < cubes; the total's one cube writes `SUMS` + 1 values.
    unsafe {
        moment_rows_kernel::launch_unchecked(
            client,
            pixel_count.clone(),
            pixel_dim,
            render.clone().into_tensor_arg(),
            target.clone().into_tensor_arg(),
            valid.clone().into_tensor_arg(),
            taps.clone().into_tensor_arg(),
            rows.clone().into_tensor_arg(),
            width as u32,
            height as u32,
            masked,
        );
        blur_kernel::launch_unchecked(
            client,
            plane_count,
            plane_dim,
            rows.into_tensor_arg(),
            taps.clone().into_tensor_arg(),
            moments.clone().into_tensor_arg(),
            width as u32,
            height as u32,
            MOMENT_PLANES as u32,
            true,
        );
        ssim_terms_kernel::launch_unchecked(
            client,
            CubeCount::Static(cubes as u32, 1, 1),
            CubeDim::new_1d(SUM_BLOCK as u32),
            moments.into_tensor_arg(),
            render.clone().into_tensor_arg(),
            target.clone().into_tensor_arg(),
            valid.clone().into_tensor_arg(),
            derivatives.clone().into_tensor_arg(),
            partials.clone().into_tensor_arg(),
            n as u32,
            ssim_lambda,
            masked,
        );
        total_loss_kernel::launch_unchecked(
            client,
            CubeCount::Static(1, 1, 1),
            CubeDim::new_1d(SUM_BLOCK as u32),
            partials.into_tensor_arg(),
            totals.clone().into_tensor_arg(),
            loss.clone().into_tensor_arg(),
            cubes as u32,
            ssim_lambda,
        );
    }
    (
        loss,
        LossState {
            render,
            target,
            valid,
            masked,
            taps,
            derivatives,
            totals,
            width,
            height,
            ssim_lambda,
        },
    )
}

/// ∂loss/∂render `[H, W, 3]` for the upstream gradient `[1]` of the loss.
pub fn backward(state: &LossState, upstream: FloatTensor<Cube>) -> FloatTensor<Cube> {
    let upstream = into_contiguous(upstream);
    let (width, height) = (state.width, state.height);
    let n = width * height;
    let like = &state.render;
    let client = &like.client;
    let rows = f32_tensor(like, vec![DERIVATIVE_PLANES * n.max(1)]);
    let blurred = f32_tensor(like, vec![DERIVATIVE_PLANES * n.max(1)]);
    let d_render = f32_tensor(like, vec![height, width, 3]);
    let (plane_count, plane_dim) = linear(client, n * DERIVATIVE_PLANES);
    let (pixel_count, pixel_dim) = linear(client, n);
    // SAFETY: as in `forward`: every thread reads inside its plane and writes its own entry.
    unsafe {
        for (input, output, along_columns) in
            [(&state.derivatives, &rows, false), (&rows, &blurred, true)]
        {
            blur_kernel::launch_unchecked(
                client,
                plane_count.clone(),
                plane_dim,
                input.clone().into_tensor_arg(),
                state.taps.clone().into_tensor_arg(),
                output.clone().into_tensor_arg(),
                width as u32,
                height as u32,
                DERIVATIVE_PLANES as u32,
                along_columns,
            );
        }
        combine_gradient_kernel::launch_unchecked(
            client,
            pixel_count,
            pixel_dim,
            state.render.clone().into_tensor_arg(),
            state.target.clone().into_tensor_arg(),
            state.valid.clone().into_tensor_arg(),
            blurred.into_tensor_arg(),
            state.totals.clone().into_tensor_arg(),
            upstream.into_tensor_arg(),
            d_render.clone().into_tensor_arg(),
            n as u32,
            state.ssim_lambda,
            state.masked,
        );
    }
    d_render
}
