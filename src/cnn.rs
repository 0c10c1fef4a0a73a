//! The forward convolution and pooling of the pretrained networks homer runs on the CPU
//! (XFeat, LPIPS's AlexNet and VGG, FID's InceptionV3): inference only.
//!
//! Between layers the networks keep their activations pixel-major ([`FeatureMap`], NHWC), the
//! layout in which a convolution is one gemm product `out_channels × pixels` with the output
//! channels contiguous, the layout gemm's microkernel writes natively. burn-flex's convolution
//! (512-pixel tiles, each re-packing the weights, output channels as gemm's row dimension) and
//! an NCHW product with pixels as the rows both measured a half to a third of that on these
//! layer shapes, and turning NCHW into pixel-major and back around every layer cost as much as
//! the products. In this layout a pointwise convolution multiplies the input itself, an im2col
//! row of a pixel is one contiguous copy per kernel row, the bias and ReLU are applied in
//! place, and the pools and the channel concatenation work on contiguous runs of channels.
//! The im2col matrix is kept per thread, so the layers do not map and zero fresh pages for
//! every image. [`Conv2d::forward`] keeps an NCHW tensor interface for XFeat, whose other
//! layers are burn's. Training never comes here: it needs burn's autodiff convolution.

use std::cell::RefCell;

use burn::tensor::{Tensor, TensorData};
use rayon::prelude::*;

/// Below this many multiply-adds a product runs on one thread (thread hand-off costs more).
const PARALLEL_MACS: usize = 1 << 22;

/// Feature maps with fewer output pixels than this share one product across the batch.
const BATCH_BELOW_PIXELS: usize = 4096;

/// Pixels per parallel piece of the elementwise passes.
const PIXEL_BLOCK: usize = 256;

thread_local! {
    /// The im2col matrix of the last convolution on this thread.
    static COLUMNS: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// A batch of feature maps, pixel-major: value `(b, y, x, c)` at `((b·h + y)·w + x)·channels + c`.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMap {
    pub data: Vec<f32>,
    pub n: usize,
    pub h: usize,
    pub w: usize,
    pub channels: usize,
}

impl FeatureMap {
    /// From `n` NCHW images stored in `data`.
    ///
    /// # Panics
    /// When `data` does not hold `n · channels · h · w` values.
    pub fn from_nchw(data: &[f32], n: usize, channels: usize, h: usize, w: usize) -> Self {
        assert_eq!(data.len(), n * channels * h * w, "feature map length");
        let plane = channels * h * w;
        let mut out = vec![0.0f32; data.len()];
        for (src, dst) in data
            .chunks_exact(plane.max(1))
            .zip(out.chunks_exact_mut(plane.max(1)))
        {
            transpose(src, channels, h * w, dst);
        }
        Self {
            data: out,
            n,
            h,
            w,
            channels,
        }
    }

    /// From an NCHW tensor (the networks' input).
    pub fn from_tensor(x: Tensor<4>) -> Self {
        let [n, c, h, w] = x.dims();
        let data = x
            .into_data()
            .try_into_vec::<f32>()
            .expect("the metric and matching networks run in f32");
        Self::from_nchw(&data, n, c, h, w)
    }

    /// The NCHW values.
    pub fn to_nchw(&self) -> Vec<f32> {
        let pixels = self.h * self.w;
        let plane = self.channels * pixels;
        let mut out = vec![0.0f32; self.data.len()];
        for (src, dst) in self
            .data
            .chunks_exact(plane.max(1))
            .zip(out.chunks_exact_mut(plane.max(1)))
        {
            transpose(src, pixels, self.channels, dst);
        }
        out
    }

    /// As an NCHW tensor on `device`.
    pub fn into_tensor(self, device: &burn::tensor::Device) -> Tensor<4> {
        let shape = [self.n, self.channels, self.h, self.w];
        Tensor::from_data(TensorData::new(self.to_nchw(), shape), device)
    }

    /// The maps of `parts` (one batch size and one image size) side by side along the channels,
    /// in order (torch's `cat(dim=1)`).
    ///
    /// # Panics
    /// When the parts differ in batch or image size, or there are none.
    pub fn concat_channels(parts: &[FeatureMap]) -> FeatureMap {
        let first = parts
            .first()
            .expect("at least one feature map to concatenate");
        let (n, h, w) = (first.n, first.h, first.w);
        assert!(
            parts.iter().all(|p| (p.n, p.h, p.w) == (n, h, w)),
            "concatenated feature maps differ in size"
        );
        let channels: usize = parts.iter().map(|p| p.channels).sum();
        let mut data = vec![0.0f32; n * h * w * channels];
        data.par_chunks_mut(PIXEL_BLOCK * channels)
            .enumerate()
            .for_each(|(block, piece)| {
                let p0 = block * PIXEL_BLOCK;
                for (i, pixel) in piece.chunks_exact_mut(channels).enumerate() {
                    let mut at = 0;
                    for part in parts {
                        let c = part.channels;
                        let from = (p0 + i) * c;
                        pixel[at..at + c].copy_from_slice(&part.data[from..from + c]);
                        at += c;
                    }
                }
            });
        FeatureMap {
            data,
            n,
            h,
            w,
            channels,
        }
    }

    /// A square `kernel × kernel` pool with `stride` and `padding` (floor rounding of the
    /// output size, as torch without `ceil_mode`): each window's rows are reduced first, then
    /// its columns, both along contiguous runs of channels.
    ///
    /// # Panics
    /// When the padded map is smaller than the kernel or the padding is not below the kernel.
    pub fn pool(&self, kind: PoolKind, kernel: usize, stride: usize, padding: usize) -> Self {
        let (h, w, c) = (self.h, self.w, self.channels);
        assert!(
            kernel > 0 && stride > 0 && padding < kernel,
            "pool geometry"
        );
        assert!(
            h + 2 * padding >= kernel && w + 2 * padding >= kernel,
            "map {h}×{w} smaller than the {kernel}×{kernel} pool"
        );
        let oh = (h + 2 * padding - kernel) / stride + 1;
        let ow = (w + 2 * padding - kernel) / stride + 1;
        // Input rows/columns under output index i: [i·stride − padding, + kernel) in the map.
        let span = |i: usize, len: usize| {
            let start = (i * stride) as isize - padding as isize;
            let lo = start.max(0) as usize;
            let hi = ((start + kernel as isize).max(0) as usize).min(len);
            (lo, hi.max(lo))
        };
        let combine = |a: &mut [f32], b: &[f32]| match kind {
            PoolKind::Max => a.iter_mut().zip(b).for_each(|(a, &b)| *a = a.max(b)),
            PoolKind::AvgExcludePad => a.iter_mut().zip(b).for_each(|(a, &b)| *a += b),
        };
        let mut data = vec![0.0f32; self.n * oh * ow * c];
        data.par_chunks_mut(ow * c)
            .enumerate()
            .for_each(|(row, out_row)| {
                let (b, oy) = (row / oh, row % oh);
                let image = &self.data[b * h * w * c..(b + 1) * h * w * c];
                let (y0, y1) = span(oy, h);
                let mut rows = image[y0 * w * c..(y0 + 1) * w * c].to_vec();
                for y in y0 + 1..y1 {
                    combine(&mut rows, &image[y * w * c..(y + 1) * w * c]);
                }
                for (ox, out) in out_row.chunks_exact_mut(c).enumerate() {
                    let (x0, x1) = span(ox, w);
                    out.copy_from_slice(&rows[x0 * c..(x0 + 1) * c]);
                    for x in x0 + 1..x1 {
                        combine(out, &rows[x * c..(x + 1) * c]);
                    }
                    if kind == PoolKind::AvgExcludePad {
                        let count = ((y1 - y0) * (x1 - x0)) as f32;
                        out.iter_mut().for_each(|v| *v /= count);
                    }
                }
            });
        Self {
            data,
            n: self.n,
            h: oh,
            w: ow,
            channels: c,
        }
    }
}

/// How a pooling window combines the values under it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoolKind {
    /// The largest value; padding never wins (torch's `MaxPool2d`).
    Max,
    /// The mean of the cells inside the map: padding is not counted
    /// (torch's `AvgPool2d(count_include_pad=False)`, and any average pool without padding).
    AvgExcludePad,
}

/// A 2D convolution with bias and an optional ReLU (batch norms folded in at load time).
pub struct Conv2d {
    /// The weights as gemm's left operand: element `(o, t)` at `t·out_channels + o`, the tap
    /// `t` running over kernel row, kernel column, then input channel (the im2col order).
    packed: Vec<f32>,
    bias: Option<Vec<f32>>,
    out_channels: usize,
    in_channels: usize,
    kernel: [usize; 2],
    stride: [usize; 2],
    padding: [usize; 2],
    relu: bool,
}

impl Conv2d {
    /// `weight` is OIHW with `shape = [out, in, kernel_h, kernel_w]`.
    ///
    /// # Panics
    /// When `weight` or `bias` does not match `shape` (the loaders check shapes against the
    /// weight files first, so this is a programming error).
    pub fn new(
        weight: Vec<f32>,
        shape: [usize; 4],
        bias: Option<Vec<f32>>,
        stride: [usize; 2],
        padding: [usize; 2],
        relu: bool,
    ) -> Self {
        let [out_channels, in_channels, kh, kw] = shape;
        assert_eq!(weight.len(), out_channels * in_channels * kh * kw);
        if let Some(b) = &bias {
            assert_eq!(b.len(), out_channels);
        }
        assert!(stride[0] > 0 && stride[1] > 0);
        let mut packed = vec![0.0; weight.len()];
        for o in 0..out_channels {
            for ci in 0..in_channels {
                for ky in 0..kh {
                    for kx in 0..kw {
                        let tap = (ky * kw + kx) * in_channels + ci;
                        packed[tap * out_channels + o] =
                            weight[((o * in_channels + ci) * kh + ky) * kw + kx];
                    }
                }
            }
        }
        Self {
            packed,
            bias,
            out_channels,
            in_channels,
            kernel: [kh, kw],
            stride,
            padding,
            relu,
        }
    }

    /// Output size for an input of `h × w`.
    fn output_size(&self, h: usize, w: usize) -> (usize, usize) {
        let size = |n: usize, k: usize, s: usize, p: usize| (n + 2 * p).saturating_sub(k) / s + 1;
        (
            size(h, self.kernel[0], self.stride[0], self.padding[0]),
            size(w, self.kernel[1], self.stride[1], self.padding[1]),
        )
    }

    /// The convolution of an NCHW tensor (for networks whose other layers are burn's).
    ///
    /// # Panics
    /// When `x` has another channel count than the weights or is smaller than the kernel.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let device = x.device();
        self.apply(&FeatureMap::from_tensor(x)).into_tensor(&device)
    }

    /// The convolution of a pixel-major batch.
    ///
    /// # Panics
    /// When `x` has another channel count than the weights or is smaller than the kernel.
    pub fn apply(&self, x: &FeatureMap) -> FeatureMap {
        let (n, h, w) = (x.n, x.h, x.w);
        let [kh, kw] = self.kernel;
        assert_eq!(x.channels, self.in_channels, "convolution input channels");
        assert!(
            h + 2 * self.padding[0] >= kh && w + 2 * self.padding[1] >= kw,
            "input {h}×{w} smaller than the {kh}×{kw} kernel"
        );
        let (oh, ow) = self.output_size(h, w);
        let pixels = oh * ow;
        let taps = self.in_channels * kh * kw;
        let pointwise = kh == 1 && kw == 1 && self.stride == [1, 1] && self.padding == [0, 0];
        let plane = self.in_channels * h * w;
        let out_plane = self.out_channels * pixels;
        let mut out = vec![0.0f32; n * out_plane];
        // Small maps (Inception's 17×17 and 8×8 stages) give gemm too few columns to share
        // between threads, so a batch of them goes through one product, the images side by side
        // along the pixels; large ones go one image at a time (a smaller im2col matrix).
        let per_product = if pixels < BATCH_BELOW_PIXELS {
            n.max(1)
        } else {
            1
        };
        COLUMNS.with_borrow_mut(|columns| {
            for (first, product) in (0..n)
                .step_by(per_product)
                .zip(out.chunks_mut(per_product * out_plane))
            {
                let count = per_product.min(n - first);
                let images = &x.data[first * plane..(first + count) * plane];
                let rhs: &[f32] = if pointwise {
                    images
                } else {
                    resize_scratch(columns, count * pixels * taps);
                    for (image, dst) in images
                        .chunks_exact(plane)
                        .zip(columns.chunks_exact_mut(pixels * taps))
                    {
                        self.im2col(image, h, w, ow, dst);
                    }
                    columns
                };
                self.multiply(rhs, product, count * pixels, taps);
            }
        });
        self.bias_and_relu(&mut out);
        FeatureMap {
            data: out,
            n,
            h: oh,
            w: ow,
            channels: self.out_channels,
        }
    }

    /// `product[o + p·out_channels] = Σ_t packed[o, t] · rhs[t + p·taps]` for `cols` pixels.
    fn multiply(&self, rhs: &[f32], product: &mut [f32], cols: usize, taps: usize) {
        let rows = self.out_channels;
        assert!(rhs.len() >= cols * taps && product.len() >= cols * rows);
        let macs = rows * cols * taps;
        let parallelism = if macs >= PARALLEL_MACS {
            gemm::Parallelism::Rayon(0)
        } else {
            gemm::Parallelism::None
        };
        // SAFETY: the lengths were checked above for exactly these strides, `product` is a
        // unique borrow not aliased by the operands, and gemm overwrites it (read_dst = false).
        unsafe {
            gemm::gemm(
                rows,
                cols,
                taps,
                product.as_mut_ptr(),
                rows as isize,
                1,
                false,
                self.packed.as_ptr(),
                rows as isize,
                1,
                rhs.as_ptr(),
                taps as isize,
                1,
                1.0,
                1.0,
                false,
                false,
                false,
                parallelism,
            );
        }
    }

    /// The bias and ReLU, in place on a pixel-major product (gemm accumulating onto a
    /// bias-filled output measured slower than this pass).
    fn bias_and_relu(&self, out: &mut [f32]) {
        let relu = self.relu;
        let channels = self.out_channels;
        let zeros;
        let bias = match &self.bias {
            Some(b) => b.as_slice(),
            None if relu => {
                zeros = vec![0.0; channels];
                &zeros
            }
            None => return,
        };
        out.par_chunks_mut(PIXEL_BLOCK * channels)
            .for_each(|piece| {
                for pixel in piece.chunks_exact_mut(channels) {
                    for (v, &b) in pixel.iter_mut().zip(bias) {
                        let x = *v + b;
                        *v = if relu { x.max(0.0) } else { x };
                    }
                }
            });
    }

    /// Fills `columns` (one row of `taps` values per output pixel: kernel row, kernel column,
    /// input channel) from a pixel-major image: each kernel row of a pixel is one contiguous
    /// run of the input, zero where it leaves the image.
    fn im2col(&self, image: &[f32], h: usize, w: usize, ow: usize, columns: &mut [f32]) {
        let [kh, kw] = self.kernel;
        let [sy, sx] = self.stride;
        let [py, px] = self.padding;
        let c = self.in_channels;
        let taps = c * kh * kw;
        columns
            .par_chunks_mut(taps * ow)
            .enumerate()
            .for_each(|(oy, out_row)| {
                for (ox, pixel) in out_row.chunks_exact_mut(taps).enumerate() {
                    // Kernel columns whose tap lands inside the row: ox·sx + kx − px ∈ [0, w).
                    let x0 = (ox * sx) as isize - px as isize;
                    let kx_first = (-x0).clamp(0, kw as isize) as usize;
                    let kx_end = (w as isize - x0).clamp(kx_first as isize, kw as isize) as usize;
                    for (ky, kernel_row) in pixel.chunks_exact_mut(kw * c).enumerate() {
                        let iy = (oy * sy + ky) as isize - py as isize;
                        if iy < 0 || iy >= h as isize || kx_first == kx_end {
                            kernel_row.fill(0.0);
                            continue;
                        }
                        kernel_row[..kx_first * c].fill(0.0);
                        kernel_row[kx_end * c..].fill(0.0);
                        let start = (iy as usize * w + (x0 + kx_first as isize) as usize) * c;
                        kernel_row[kx_first * c..kx_end * c]
                            .copy_from_slice(&image[start..start + (kx_end - kx_first) * c]);
                    }
                }
            });
    }
}

/// Grows a scratch buffer without initialising what the next step overwrites anyway.
fn resize_scratch(buffer: &mut Vec<f32>, len: usize) {
    if buffer.len() < len {
        buffer.resize(len, 0.0);
    }
    buffer.truncate(len);
}

/// `dst[j·rows + i] = src[i·cols + j]` for a `rows × cols` row-major `src`, in 16 × 16 tiles
/// (both sides touched a cache line at a time) with tile rows shared between threads.
fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    const TILE: usize = 16;
    if rows == 0 || cols == 0 {
        return;
    }
    // Each task owns TILE output rows (TILE source columns), all source rows.
    dst.par_chunks_mut(TILE * rows)
        .enumerate()
        .for_each(|(block, out_rows)| {
            let j0 = block * TILE;
            let nj = out_rows.len() / rows;
            let mut tile = [[0.0f32; TILE]; TILE];
            for i0 in (0..rows).step_by(TILE) {
                let ni = TILE.min(rows - i0);
                for (di, tile_row) in tile.iter_mut().enumerate().take(ni) {
                    let at = (i0 + di) * cols + j0;
                    tile_row[..nj].copy_from_slice(&src[at..at + nj]);
                }
                for dj in 0..nj {
                    let row = &mut out_rows[dj * rows + i0..dj * rows + i0 + ni];
                    for (di, v) in row.iter_mut().enumerate() {
                        *v = tile[di][dj];
                    }
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, one output value at a time, from the OIHW weights `conv` was made from.
    fn direct(
        conv: &Conv2d,
        weight: &[f32],
        input: &[f32],
        n: usize,
        h: usize,
        w: usize,
    ) -> Vec<f32> {
        let (oh, ow) = conv.output_size(h, w);
        let [kh, kw] = conv.kernel;
        let mut out = vec![0.0; n * conv.out_channels * oh * ow];
        for b in 0..n {
            for o in 0..conv.out_channels {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let mut acc = conv.bias.as_ref().map_or(0.0, |b| b[o]) as f64;
                        for ci in 0..conv.in_channels {
                            for ky in 0..kh {
                                for kx in 0..kw {
                                    let iy = (oy * conv.stride[0] + ky) as isize
                                        - conv.padding[0] as isize;
                                    let ix = (ox * conv.stride[1] + kx) as isize
                                        - conv.padding[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                        continue;
                                    }
                                    let x = input[((b * conv.in_channels + ci) * h + iy as usize)
                                        * w
                                        + ix as usize];
                                    let wt =
                                        weight[((o * conv.in_channels + ci) * kh + ky) * kw + kx];
                                    acc += (x * wt) as f64;
                                }
                            }
                        }
                        if conv.relu {
                            acc = acc.max(0.0);
                        }
                        out[((b * conv.out_channels + o) * oh + oy) * ow + ox] = acc as f32;
                    }
                }
            }
        }
        out
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let x = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8;
                (x % 2000) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    #[allow(clippy::too_many_arguments)]
    fn check(
        shape: [usize; 4],
        stride: [usize; 2],
        padding: [usize; 2],
        bias: bool,
        relu: bool,
        n: usize,
        h: usize,
        w: usize,
    ) {
        let [o, c, kh, kw] = shape;
        let weight = values(o * c * kh * kw, 7);
        let conv = Conv2d::new(
            weight.clone(),
            shape,
            bias.then(|| values(o, 11)),
            stride,
            padding,
            relu,
        );
        let input = values(n * c * h * w, 3);
        let map = conv.apply(&FeatureMap::from_nchw(&input, n, c, h, w));
        let (oh, ow) = (map.h, map.w);
        let fast = map.to_nchw();
        let slow = direct(&conv, &weight, &input, n, h, w);
        assert_eq!(fast.len(), slow.len());
        assert_eq!(fast.len(), n * o * oh * ow);
        for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
            assert!(
                (a - b).abs() <= 1e-4 * (1.0 + b.abs()),
                "{shape:?} s{stride:?} p{padding:?}: value {i}: {a} vs {b}"
            );
        }
    }

    #[test]
    fn matches_the_definition_for_the_layer_kinds_the_networks_use() {
        // AlexNet's first layer (11×11 stride 4 pad 2), a 3×3 same conv, strided valid 3×3,
        // Inception's 1×7 / 7×1 factorised kernels, a pointwise conv, and a layer big enough
        // to take gemm's threaded path.
        check([5, 3, 11, 11], [4, 4], [2, 2], true, true, 2, 37, 29);
        check([4, 3, 3, 3], [1, 1], [1, 1], true, false, 1, 9, 13);
        check([6, 4, 3, 3], [2, 2], [0, 0], false, true, 2, 15, 12);
        check([3, 4, 1, 7], [1, 1], [0, 3], true, true, 1, 8, 10);
        check([3, 4, 7, 1], [1, 1], [3, 0], true, true, 1, 10, 8);
        check([8, 5, 1, 1], [1, 1], [0, 0], true, true, 3, 6, 7);
        check([32, 16, 3, 3], [1, 1], [1, 1], true, true, 1, 48, 40);
        // Several small images through one product (pointwise and 3×3), and a batch of large
        // ones that goes one image at a time.
        check([6, 5, 1, 1], [1, 1], [0, 0], true, false, 4, 9, 11);
        check([7, 3, 3, 3], [2, 2], [1, 1], true, true, 3, 17, 17);
        check([2, 2, 3, 3], [1, 1], [1, 1], false, false, 2, 70, 65);
    }

    #[test]
    fn forward_keeps_the_tensor_layout() {
        let device = burn::tensor::Device::flex();
        let weight = values(2 * 3 * 9, 5);
        let conv = Conv2d::new(weight.clone(), [2, 3, 3, 3], None, [1, 1], [1, 1], false);
        let input = values(3 * 4 * 5, 9);
        let x = Tensor::<4>::from_data(TensorData::new(input.clone(), [1, 3, 4, 5]), &device);
        let y = conv.forward(x);
        assert_eq!(y.dims(), [1, 2, 4, 5]);
        let got = y.into_data().try_into_vec::<f32>().unwrap();
        let want = direct(&conv, &weight, &input, 1, 4, 5);
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn layouts_round_trip_and_concatenate_like_torch_cat() {
        // Sizes that are not multiples of the transpose's 16 × 16 tiles.
        let (n, h, w) = (2, 5, 7);
        let a = values(n * 3 * h * w, 1);
        let b = values(n * 17 * h * w, 2);
        let ma = FeatureMap::from_nchw(&a, n, 3, h, w);
        let mb = FeatureMap::from_nchw(&b, n, 17, h, w);
        assert_eq!(ma.to_nchw(), a);
        assert_eq!(
            ma.data[((h + 2) * w + 3) * 3 + 2],
            a[((3 + 2) * h + 2) * w + 3]
        );
        let cat = FeatureMap::concat_channels(&[ma, mb]).to_nchw();
        let plane = h * w;
        for img in 0..n {
            let got = &cat[img * 20 * plane..(img + 1) * 20 * plane];
            assert_eq!(
                &got[..3 * plane],
                &a[img * 3 * plane..(img + 1) * 3 * plane]
            );
            assert_eq!(
                &got[3 * plane..],
                &b[img * 17 * plane..(img + 1) * 17 * plane]
            );
        }
    }

    #[test]
    fn pools_match_burn_for_the_networks_window_shapes() {
        use burn::tensor::module::{avg_pool2d, max_pool2d};
        use burn::tensor::ops::{AvgPoolOptions, MaxPoolOptions};
        let device = burn::tensor::Device::flex();
        // AlexNet/Inception's 3/2 max pool, VGG's 2/2, Inception's 3/1 pad 1 average pool
        // (padding not counted) and its whole-map average, XFeat's 4×4 average.
        for (kind, k, s, p, h, w) in [
            (PoolKind::Max, 3, 2, 0, 15, 12),
            (PoolKind::Max, 2, 2, 0, 9, 8),
            (PoolKind::Max, 3, 1, 1, 7, 9),
            (PoolKind::AvgExcludePad, 3, 1, 1, 7, 9),
            (PoolKind::AvgExcludePad, 8, 8, 0, 8, 8),
            (PoolKind::AvgExcludePad, 4, 4, 0, 13, 16),
        ] {
            let input = values(2 * 3 * h * w, 17);
            let x = Tensor::<4>::from_data(TensorData::new(input, [2, 3, h, w]), &device);
            let want = match kind {
                PoolKind::Max => max_pool2d(
                    x.clone(),
                    MaxPoolOptions::new([k, k])
                        .with_stride([s, s])
                        .with_padding([p, p]),
                ),
                PoolKind::AvgExcludePad => avg_pool2d(
                    x.clone(),
                    AvgPoolOptions::new([k, k])
                        .with_stride([s, s])
                        .with_padding([p, p])
                        .with_count_include_pad(false),
                ),
            };
            let got = FeatureMap::from_tensor(x)
                .pool(kind, k, s, p)
                .into_tensor(&device);
            assert_eq!(got.dims(), want.dims(), "{kind:?} {k}/{s}/{p} on {h}×{w}");
            let got = got.into_data().try_into_vec::<f32>().unwrap();
            let want = want.into_data().try_into_vec::<f32>().unwrap();
            for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (a - b).abs() < 1e-6,
                    "{kind:?} {k}/{s}/{p}: value {i}: {a} vs {b}"
                );
            }
        }
    }
}
