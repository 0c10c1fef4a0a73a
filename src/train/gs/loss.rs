//! The photometric loss of 3DGS, `(1 − λ)·L1 + λ·(1 − SSIM)`, with its gradient with respect to
//! the rendered image written by hand (the rasteriser's backward takes it from there).
//!
//! SSIM uses the usual 11×11 Gaussian window (σ = 1.5) with zero padding, C1 = 0.01², C2 = 0.03²,
//! per channel. Writing `s` in terms of the five blurred moments μx, μy, E[x²], E[y²], E[xy]
//! makes the gradient three more blurs: the blur is self-adjoint (symmetric kernel, zero
//! padding), so ∂L/∂x = G∗(∂s/∂μx) + 2x·G∗(∂s/∂E[x²]) + y·G∗(∂s/∂E[xy]).
//! Ignored pixels (mask set) contribute neither L1 nor an SSIM term and receive no gradient.

use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;

use crate::eval::metrics::psnr_from_mse;

pub(crate) const WINDOW_RADIUS: usize = 5;
const SIGMA: f32 = 1.5;
pub(crate) const C1: f32 = 0.01 * 0.01;
pub(crate) const C2: f32 = 0.03 * 0.03;

pub(crate) fn gaussian_kernel() -> [f32; 2 * WINDOW_RADIUS + 1] {
    let mut k = [0.0f32; 2 * WINDOW_RADIUS + 1];
    for (i, v) in k.iter_mut().enumerate() {
        let d = i as f32 - WINDOW_RADIUS as f32;
        *v = (-d * d / (2.0 * SIGMA * SIGMA)).exp();
    }
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

/// Separable Gaussian blur of one plane with zero padding. The horizontal pass has a
/// branch-free interior; the vertical pass adds whole shifted rows, which the compiler
/// vectorises — the loss is otherwise the most expensive part of a step on small models.
fn blur(plane: &[f32], w: usize, h: usize, kernel: &[f32]) -> Vec<f32> {
    let r = WINDOW_RADIUS;
    let mut tmp = vec![0.0f32; w * h];
    for (src, dst) in plane.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        for (x, out) in dst.iter_mut().enumerate() {
            if x >= r && x + r < w {
                let window = &src[x - r..=x + r];
                *out = window.iter().zip(kernel).map(|(a, k)| a * k).sum();
            } else {
                let mut s = 0.0;
                for (k, kv) in kernel.iter().enumerate() {
                    let xx = x as isize + k as isize - r as isize;
                    if xx >= 0 && (xx as usize) < w {
                        s += kv * src[xx as usize];
                    }
                }
                *out = s;
            }
        }
    }
    let mut out = vec![0.0f32; w * h];
    for (y, dst) in out.chunks_exact_mut(w).enumerate() {
        for (k, kv) in kernel.iter().enumerate() {
            let yy = y as isize + k as isize - r as isize;
            if yy < 0 || yy as usize >= h {
                continue;
            }
            let src = &tmp[yy as usize * w..(yy as usize + 1) * w];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += kv * s;
            }
        }
    }
    out
}

/// Loss value and pieces, plus ∂loss/∂render in the render's layout (RGB interleaved).
#[derive(Clone, Debug)]
pub struct LossOutput {
    pub loss: f32,
    pub l1: f32,
    pub ssim: f32,
    /// PSNR of the render over the pixels that count (images in [0, 1]).
    pub psnr: f32,
    pub d_render: Vec<f32>,
}

/// `render` and `target` are RGB interleaved `w × h` images; `ignore[p]` drops pixel p.
pub fn photometric_loss(
    render: &[f32],
    target: &[f32],
    ignore: Option<&[bool]>,
    w: usize,
    h: usize,
    ssim_lambda: f32,
) -> LossOutput {
    let n_pix = w * h;
    let valid = |p: usize| ignore.is_none_or(|m| !m[p]);
    let n_valid = (0..n_pix).filter(|&p| valid(p)).count().max(1) as f32;
    let norm = 1.0 / (3.0 * n_valid);
    let kernel = gaussian_kernel();
    struct Channel {
        l1: f64,
        sq: f64,
        ssim: f64,
        grad: Vec<f32>,
    }
    let channels: Vec<Channel> = (0..3)
        .into_par_iter()
        .map(|ch| {
            // Ignored pixels take the target's value, so nothing there (not even through the
            // SSIM window of a neighbour) depends on the render.
            let x: Vec<f32> = (0..n_pix)
                .map(|p| {
                    if valid(p) {
                        render[p * 3 + ch]
                    } else {
                        target[p * 3 + ch]
                    }
                })
                .collect();
            let y: Vec<f32> = (0..n_pix).map(|p| target[p * 3 + ch]).collect();
            let xx: Vec<f32> = x.iter().map(|v| v * v).collect();
            let yy: Vec<f32> = y.iter().map(|v| v * v).collect();
            let xy: Vec<f32> = x.iter().zip(&y).map(|(a, b)| a * b).collect();
            let mu_x = blur(&x, w, h, &kernel);
            let mu_y = blur(&y, w, h, &kernel);
            let e_xx = blur(&xx, w, h, &kernel);
            let e_yy = blur(&yy, w, h, &kernel);
            let e_xy = blur(&xy, w, h, &kernel);
            let mut d_mu = vec![0.0f32; n_pix];
            let mut d_exx = vec![0.0f32; n_pix];
            let mut d_exy = vec![0.0f32; n_pix];
            let mut grad = vec![0.0f32; n_pix];
            let (mut l1, mut sq, mut ssim) = (0.0f64, 0.0f64, 0.0f64);
            let ds = -ssim_lambda * norm; // ∂loss/∂s_p for a counted pixel
            for p in 0..n_pix {
                if !valid(p) {
                    continue;
                }
                let diff = x[p] - y[p];
                l1 += diff.abs() as f64;
                sq += (diff * diff) as f64;
                grad[p] = (1.0 - ssim_lambda) * norm * diff.signum();
                let (mx, my) = (mu_x[p], mu_y[p]);
                let a1 = 2.0 * mx * my + C1;
                let a2 = 2.0 * (e_xy[p] - mx * my) + C2;
                let b1 = mx * mx + my * my + C1;
                let b2 = (e_xx[p] - mx * mx) + (e_yy[p] - my * my) + C2;
                let s = a1 * a2 / (b1 * b2);
                ssim += s as f64;
                let dmu = (2.0 * my * a2 - 2.0 * my * a1) / (b1 * b2)
                    - s * (2.0 * mx / b1 - 2.0 * mx / b2);
                d_mu[p] = ds * dmu;
                d_exx[p] = ds * (-s / b2);
                d_exy[p] = ds * (2.0 * a1 / (b1 * b2));
            }
            let g_mu = blur(&d_mu, w, h, &kernel);
            let g_exx = blur(&d_exx, w, h, &kernel);
            let g_exy = blur(&d_exy, w, h, &kernel);
            for p in 0..n_pix {
                if valid(p) {
                    grad[p] += g_mu[p] + 2.0 * x[p] * g_exx[p] + y[p] * g_exy[p];
                }
            }
            Channel { l1, sq, ssim, grad }
        })
        .collect();
    let denom = 3.0 * n_valid as f64;
    let l1 = channels.iter().map(|c| c.l1).sum::<f64>() / denom;
    let mse = channels.iter().map(|c| c.sq).sum::<f64>() / denom;
    let ssim = channels.iter().map(|c| c.ssim).sum::<f64>() / denom;
    let mut d_render = vec![0.0f32; n_pix * 3];
    for (ch, c) in channels.iter().enumerate() {
        for p in 0..n_pix {
            d_render[p * 3 + ch] = c.grad[p];
        }
    }
    let lambda = ssim_lambda as f64;
    LossOutput {
        loss: ((1.0 - lambda) * l1 + lambda * (1.0 - ssim)) as f32,
        l1: l1 as f32,
        ssim: ssim as f32,
        psnr: psnr_from_mse(mse) as f32,
        d_render,
    }
}

/// `[H, W, 1]`: 1 where a pixel counts, 0 where `ignore` drops it (the mask
/// `photometric_loss_tensor` takes).
pub fn valid_mask_tensor(
    ignore: &[bool],
    width: usize,
    height: usize,
    device: &Device,
) -> Tensor<3> {
    let flags: Vec<f32> = ignore.iter().map(|&i| if i { 0.0 } else { 1.0 }).collect();
    Tensor::<3>::from_data(TensorData::new(flags, [height, width, 1]), device)
}

/// The same loss in burn tensor operations, for training through burn's autodiff: `render`
/// and `target` are `[H, W, 3]`, `valid` is `[H, W, 1]` with 1 where a pixel counts (`None`:
/// all count). Returns the scalar loss; its gradient is burn's, checked in the tests against
/// the hand-written [`photometric_loss`] above and against finite differences.
///
/// The five SSIM moments are blurred by one depthwise separable convolution over 15 channels
/// (11 + 11 taps instead of 121), with zero padding like the hand-written version.
pub fn photometric_loss_tensor(
    render: Tensor<3>,
    target: Tensor<3>,
    valid: Option<Tensor<3>>,
    ssim_lambda: f32,
) -> Tensor<1> {
    let [h, w, _] = render.dims();
    let device = render.device();
    let (x, n_valid) = match &valid {
        // Ignored pixels take the target's value, so nothing there (not even through the
        // SSIM window of a neighbour) depends on the render.
        Some(v) => (
            render.clone() * v.clone() + target.clone() * (v.clone().neg() + 1.0),
            v.clone().sum(),
        ),
        None => (
            render.clone(),
            Tensor::<1>::from_floats([(w * h) as f32], &device),
        ),
    };
    let denom = n_valid.clamp_min(1.0) * 3.0;
    let l1 = (x.clone() - target.clone()).abs().sum() / denom.clone();
    let to_nchw = |t: Tensor<3>| t.permute([2, 0, 1]).unsqueeze::<4>();
    let (xc, yc) = (to_nchw(x), to_nchw(target));
    let stacked = Tensor::cat(
        vec![
            xc.clone(),
            yc.clone(),
            xc.clone() * xc.clone(),
            yc.clone() * yc.clone(),
            xc * yc,
        ],
        1,
    );
    let blurred = separable_blur(stacked, &device);
    let moment = |k: usize| blurred.clone().narrow(1, 3 * k, 3);
    let (mu_x, mu_y, e_xx, e_yy, e_xy) = (moment(0), moment(1), moment(2), moment(3), moment(4));
    let mu_xy = mu_x.clone() * mu_y.clone();
    let mu_xx = mu_x.clone() * mu_x;
    let mu_yy = mu_y.clone() * mu_y;
    let a1 = mu_xy.clone() * 2.0 + C1;
    let a2 = (e_xy - mu_xy) * 2.0 + C2;
    let b1 = mu_xx.clone() + mu_yy.clone() + C1;
    let b2 = (e_xx - mu_xx) + (e_yy - mu_yy) + C2;
    let ssim_map = (a1 * a2) / (b1 * b2);
    let ssim_sum = match valid {
        Some(v) => (ssim_map * v.permute([2, 0, 1]).unsqueeze::<4>()).sum(),
        None => ssim_map.sum(),
    };
    let ssim = ssim_sum / denom;
    l1 * (1.0 - ssim_lambda) + (ssim.neg() + 1.0) * ssim_lambda
}

fn separable_blur(x: Tensor<4>, device: &Device) -> Tensor<4> {
    let channels = x.dims()[1];
    let taps = 2 * WINDOW_RADIUS + 1;
    let kernel = gaussian_kernel();
    let repeated: Vec<f32> = (0..channels).flat_map(|_| kernel).collect();
    let vertical = Tensor::<4>::from_data(
        TensorData::new(repeated.clone(), [channels, 1, taps, 1]),
        device,
    );
    let horizontal =
        Tensor::<4>::from_data(TensorData::new(repeated, [channels, 1, 1, taps]), device);
    let r = WINDOW_RADIUS;
    let x = conv2d(
        x,
        vertical,
        None,
        ConvOptions::new([1, 1], [r, 0], [1, 1], channels),
    );
    conv2d(
        x,
        horizontal,
        None,
        ConvOptions::new([1, 1], [0, r], [1, 1], channels),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_image(rng: &mut impl Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(0.05..0.95)).collect()
    }

    #[test]
    fn identical_images_have_zero_loss() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let img = random_image(&mut rng, 20 * 15 * 3);
        let out = photometric_loss(&img, &img, None, 20, 15, 0.2);
        assert!(out.loss.abs() < 1e-5 && (out.ssim - 1.0).abs() < 1e-5);
        assert_eq!(out.psnr, f32::INFINITY);
    }

    #[test]
    fn gradient_matches_finite_differences_with_a_mask() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
        let (w, h) = (14, 11);
        let x = random_image(&mut rng, w * h * 3);
        let y = random_image(&mut rng, w * h * 3);
        let ignore: Vec<bool> = (0..w * h).map(|p| p % 7 == 3).collect();
        let out = photometric_loss(&x, &y, Some(&ignore), w, h, 0.2);
        let eps = 1e-3;
        for idx in (0..x.len()).step_by(5) {
            let mut xp = x.clone();
            xp[idx] += eps;
            let mut xm = x.clone();
            xm[idx] -= eps;
            let lp = photometric_loss(&xp, &y, Some(&ignore), w, h, 0.2).loss;
            let lm = photometric_loss(&xm, &y, Some(&ignore), w, h, 0.2).loss;
            let fd = (lp - lm) / (2.0 * eps);
            let an = out.d_render[idx];
            assert!(
                (fd - an).abs() < 3e-5 + 0.03 * an.abs(),
                "pixel value {idx}: analytic {an}, fd {fd}"
            );
            if ignore[idx / 3] {
                assert_eq!(an, 0.0);
            }
        }
    }

    #[test]
    fn blur_matches_a_direct_two_dimensional_sum() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let (w, h) = (17, 13);
        let img = random_image(&mut rng, w * h);
        let k = gaussian_kernel();
        let fast = blur(&img, w, h, &k);
        let r = WINDOW_RADIUS as isize;
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut s = 0.0;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (xx, yy) = (x + dx, y + dy);
                        if xx >= 0 && yy >= 0 && xx < w as isize && yy < h as isize {
                            s += k[(dx + r) as usize]
                                * k[(dy + r) as usize]
                                * img[yy as usize * w + xx as usize];
                        }
                    }
                }
                assert!((fast[y as usize * w + x as usize] - s).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn psnr_of_known_error() {
        // A uniform error of 0.1 is an MSE of 0.01: 20 dB.
        let x = vec![0.5f32; 8 * 8 * 3];
        let y = vec![0.6f32; 8 * 8 * 3];
        let out = photometric_loss(&x, &y, None, 8, 8, 0.2);
        assert!((out.psnr - 20.0).abs() < 1e-3, "{}", out.psnr);
        assert!((out.l1 - 0.1).abs() < 1e-5);
    }
}
