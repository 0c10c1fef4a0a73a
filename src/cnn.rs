//! The forward convolution of the pretrained networks homer runs on the CPU (XFeat, LPIPS's
//! AlexNet and VGG, FID's InceptionV3): inference only, on `[N, C, H, W]` burn tensors.
//!
//! burn-flex's convolution works in 512-pixel tiles: each tile re-packs the whole weight matrix
//! and hands gemm the output channels (often 32–64) as its row dimension, which measured here at
//! about a third of what gemm reaches. This one builds the im2col matrix of a whole image (rows
//! are input channel × kernel tap, contiguous along the output pixels, so NCHW in and NCHW out
//! without any transpose) and asks gemm for `pixels × out_channels`, the pixels being the long
//! dimension gemm splits across threads. A 1 × 1 convolution uses the input itself as that matrix.
//! Training never comes here: it needs burn's autodiff convolution.

use burn::tensor::{Tensor, TensorData};
use rayon::prelude::*;

/// Below this many multiply-adds a product runs on one thread (thread hand-off costs more).
const PARALLEL_MACS: usize = 1 << 22;

/// Feature maps with fewer output pixels than this share one product across the batch.
const BATCH_BELOW_PIXELS: usize = 4096;

/// A 2D convolution with bias and an optional ReLU (batch norms folded in at load time).
pub struct Conv2d {
    /// OIHW, row-major: output channel, then input channel, kernel row, kernel column.
    weight: Vec<f32>,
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
        Self {
            weight,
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

    /// # Panics
    /// When `x` has another channel count than the weights or is smaller than the kernel.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let device = x.device();
        let [n, c, h, w] = x.dims();
        assert_eq!(c, self.in_channels, "convolution input channels");
        let input = x
            .into_data()
            .try_into_vec::<f32>()
            .expect("the metric and matching networks run in f32");
        let (out, oh, ow) = self.forward_slice(&input, n, h, w);
        Tensor::from_data(
            TensorData::new(out, [n, self.out_channels, oh, ow]),
            &device,
        )
    }

    /// The convolution of `n` NCHW images of `h × w` stored in `input`; returns the NCHW
    /// output and its size.
    pub fn forward_slice(
        &self,
        input: &[f32],
        n: usize,
        h: usize,
        w: usize,
    ) -> (Vec<f32>, usize, usize) {
        let [kh, kw] = self.kernel;
        assert!(
            h + 2 * self.padding[0] >= kh && w + 2 * self.padding[1] >= kw,
            "input {h}×{w} smaller than the {kh}×{kw} kernel"
        );
        assert_eq!(input.len(), n * self.in_channels * h * w, "input length");
        let (oh, ow) = self.output_size(h, w);
        let pixels = oh * ow;
        let taps = self.in_channels * kh * kw;
        let pointwise = kh == 1 && kw == 1 && self.stride == [1, 1] && self.padding == [0, 0];
        let plane = self.in_channels * h * w;
        let out_plane = self.out_channels * pixels;
        let mut out = vec![0.0f32; n * out_plane];
        // Small feature maps (Inception's 17×17 and 8×8 stages) give gemm too few rows to share
        // between threads, so a batch of them goes through one product with the images side by
        // side along the pixel dimension; large ones go one image at a time (less memory).
        let per_product = if pixels < BATCH_BELOW_PIXELS {
            n.max(1)
        } else {
            1
        };
        let mut columns = Vec::new();
        let mut product = Vec::new();
        for (first, out_images) in (0..n)
            .step_by(per_product)
            .zip(out.chunks_mut(per_product * out_plane))
        {
            let count = per_product.min(n - first);
            let images: Vec<&[f32]> = (first..first + count)
                .map(|b| &input[b * plane..(b + 1) * plane])
                .collect();
            let rows = count * pixels;
            let lhs: &[f32] = if pointwise && count == 1 {
                images[0]
            } else {
                columns.resize(taps * rows, 0.0);
                self.im2col(&images, h, w, oh, ow, &mut columns);
                &columns
            };
            let dst: &mut [f32] = if count == 1 {
                out_images
            } else {
                product.resize(self.out_channels * rows, 0.0);
                &mut product
            };
            self.multiply(lhs, dst, rows, taps);
            if count > 1 {
                for (b, out_image) in out_images.chunks_exact_mut(out_plane).enumerate() {
                    for (o, out_row) in out_image.chunks_exact_mut(pixels).enumerate() {
                        let from = o * rows + b * pixels;
                        out_row.copy_from_slice(&product[from..from + pixels]);
                    }
                }
            }
        }
        // Bias and ReLU in one pass over each output channel (gemm accumulating onto a
        // bias-filled output measured slower than overwriting).
        let relu = self.relu;
        out.par_chunks_mut(pixels.max(1))
            .enumerate()
            .for_each(|(row, values)| {
                let b = self
                    .bias
                    .as_ref()
                    .map_or(0.0, |b| b[row % self.out_channels]);
                match (b != 0.0, relu) {
                    (true, true) => values.iter_mut().for_each(|v| *v = (*v + b).max(0.0)),
                    (true, false) => values.iter_mut().for_each(|v| *v += b),
                    (false, true) => values.iter_mut().for_each(|v| *v = v.max(0.0)),
                    (false, false) => {}
                }
            });
        (out, oh, ow)
    }

    /// `dst[p, o] = Σ_t lhs[p, t] · weight[o, t]` for `rows` pixels, with `dst` and `lhs` stored
    /// channel-major (element `(p, t)` at `t·rows + p`) and the weights row-major by output
    /// channel.
    fn multiply(&self, lhs: &[f32], dst: &mut [f32], rows: usize, taps: usize) {
        assert!(lhs.len() >= rows * taps && dst.len() >= rows * self.out_channels);
        let macs = rows * self.out_channels * taps;
        let parallelism = if macs >= PARALLEL_MACS {
            gemm::Parallelism::Rayon(0)
        } else {
            gemm::Parallelism::None
        };
        // SAFETY: the lengths were checked above for exactly these strides, `dst` is a unique
        // borrow not aliased by the operands, and gemm overwrites it (read_dst = false).
        unsafe {
            gemm::gemm(
                rows,
                self.out_channels,
                taps,
                dst.as_mut_ptr(),
                rows as isize,
                1,
                false,
                lhs.as_ptr(),
                rows as isize,
                1,
                self.weight.as_ptr(),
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

    /// Fills `columns` (taps × (images · pixels)): row `(ci, ky, kx)` holds, for every output
    /// pixel of each image in turn, the input value under that kernel tap (zero in the padding).
    fn im2col(
        &self,
        images: &[&[f32]],
        h: usize,
        w: usize,
        oh: usize,
        ow: usize,
        columns: &mut [f32],
    ) {
        let [kh, kw] = self.kernel;
        let [sy, sx] = self.stride;
        let [py, px] = self.padding;
        let pixels = oh * ow;
        columns
            .par_chunks_mut(images.len() * pixels)
            .enumerate()
            .for_each(|(tap, row)| {
                let ci = tap / (kh * kw);
                let ky = (tap / kw) % kh;
                let kx = tap % kw;
                for (image, row) in images.iter().zip(row.chunks_exact_mut(pixels)) {
                    let channel = &image[ci * h * w..(ci + 1) * h * w];
                    for (oy, out_row) in row.chunks_exact_mut(ow).enumerate() {
                        let iy = (oy * sy + ky) as isize - py as isize;
                        if iy < 0 || iy >= h as isize {
                            out_row.fill(0.0);
                            continue;
                        }
                        let src = &channel[iy as usize * w..(iy as usize + 1) * w];
                        // Output columns whose tap lands inside the row: ox·sx + kx − px ∈ [0, w).
                        let first = px.saturating_sub(kx).div_ceil(sx).min(ow);
                        let end = if w + px > kx {
                            ((w + px - kx - 1) / sx + 1).clamp(first, ow)
                        } else {
                            first
                        };
                        out_row[..first].fill(0.0);
                        out_row[end..].fill(0.0);
                        if end == first {
                            continue;
                        }
                        let start = first * sx + kx - px;
                        if sx == 1 {
                            out_row[first..end].copy_from_slice(&src[start..start + end - first]);
                        } else {
                            for (v, &x) in out_row[first..end]
                                .iter_mut()
                                .zip(src[start..].iter().step_by(sx))
                            {
                                *v = x;
                            }
                        }
                    }
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, one output value at a time.
    fn direct(conv: &Conv2d, input: &[f32], n: usize, h: usize, w: usize) -> Vec<f32> {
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
                                    let wt = conv.weight
                                        [((o * conv.in_channels + ci) * kh + ky) * kw + kx];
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
        let conv = Conv2d::new(
            values(o * c * kh * kw, 7),
            shape,
            bias.then(|| values(o, 11)),
            stride,
            padding,
            relu,
        );
        let input = values(n * c * h * w, 3);
        let (fast, oh, ow) = conv.forward_slice(&input, n, h, w);
        let slow = direct(&conv, &input, n, h, w);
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
        let conv = Conv2d::new(
            values(2 * 3 * 9, 5),
            [2, 3, 3, 3],
            None,
            [1, 1],
            [1, 1],
            false,
        );
        let input = values(3 * 4 * 5, 9);
        let x = Tensor::<4>::from_data(TensorData::new(input.clone(), [1, 3, 4, 5]), &device);
        let y = conv.forward(x);
        assert_eq!(y.dims(), [1, 2, 4, 5]);
        let got = y.into_data().try_into_vec::<f32>().unwrap();
        let want = direct(&conv, &input, 1, 4, 5);
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-5);
        }
    }
}
