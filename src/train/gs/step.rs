//! One training step's forward and backward, through burn.
//!
//! The splat groups become autodiff leaves, the image comes from the rasteriser's custom op
//! (`field::gs::op`), the photometric loss from the loss op (`loss_op`), and `backward()`
//! runs burn's autodiff through both hand-written backwards. The gradients then go
//! back to flat host buffers for the optimiser and densification, which edit the splat set
//! in place (adding and removing splats between steps is simplest there).
//!
//! On a GPU the splat groups stay on the device instead (`resident_loss_and_gradients`, with
//! the trainers' shared `resident::ResidentParams` and its device Adam, and
//! `densify::DeviceStats`): a step reads
//! back only scalars, and the host copy is refreshed when densification edits the set or a
//! checkpoint is written.

use burn::tensor::{Device, Tensor, TensorData};

use super::loss::valid_mask_tensor;
use super::loss_op::photometric_loss_fast;
use crate::compute::{UnsupportedDevice, tensor_values};
use crate::eval::lpips_loss::PerceptualTarget;
use crate::eval::lpips_tensors::LpipsTensors;
use crate::eval::metrics::psnr_from_mse;
use crate::field::gs::raster::{Gradients, RenderCamera};
use crate::field::gs::splats::{Group, Splats};
use crate::field::gs::tensors::{RasterSettings, SplatTensors};
use crate::train::resident::ResidentParams;

/// Per-pixel "ignore" flags (row-major), shared between calls.
pub type IgnoreMask = Option<std::sync::Arc<[bool]>>;

/// A training view's target and mask as tensors, built once per run.
#[derive(Clone, Debug)]
pub struct StepTarget {
    pub camera: RenderCamera,
    /// `[H, W, 3]`.
    pub image: Tensor<3>,
    pub ignore: IgnoreMask,
    /// `[H, W, 1]` 1 where a pixel counts: the mask as the loss op takes it.
    pub valid: Option<Tensor<3>>,
    /// The crop around the view's fill and its LPIPS features, when the fill is trained
    /// perceptually (`gs.mask_loss`).
    pub perceptual: Option<PerceptualTarget>,
    target_values: Vec<f32>,
}

impl StepTarget {
    /// `target` is RGB interleaved, `ignore[p]` drops pixel p.
    pub fn new(
        camera: RenderCamera,
        target: Vec<f32>,
        ignore: Option<Vec<bool>>,
        device: &Device,
    ) -> Self {
        let (h, w) = (camera.height, camera.width);
        let image = Tensor::<3>::from_data(TensorData::new(target.clone(), [h, w, 3]), device);
        let valid = ignore
            .as_ref()
            .map(|ignore| valid_mask_tensor(ignore, w, h, device));
        Self {
            camera,
            image,
            ignore: ignore.map(Into::into),
            valid,
            perceptual: None,
            target_values: target,
        }
    }
}

/// The loss's terms: the photometric loss's SSIM weight, and the LPIPS network with the weight
/// of its term on the views that have a perceptual target.
#[derive(Clone, Copy, Debug)]
pub struct LossTerms<'a> {
    pub ssim_lambda: f32,
    pub perceptual: Option<(&'a LpipsTensors, f32)>,
    /// Weights of the mean opacity and the mean scale over all splats (3DGS-MCMC's
    /// regularisers); 0 leaves a term out.
    pub opacity_reg: f32,
    pub scale_reg: f32,
}

impl LossTerms<'_> {
    /// The photometric loss alone.
    pub fn photometric(ssim_lambda: f32) -> Self {
        Self {
            ssim_lambda,
            perceptual: None,
            opacity_reg: 0.0,
            scale_reg: 0.0,
        }
    }

    /// `loss` plus the regularisers on the splats' opacities and scales, where they are on.
    fn regularised(&self, loss: Tensor<1>, splats: &SplatTensors) -> Tensor<1> {
        let mut loss = loss;
        if self.opacity_reg > 0.0 {
            let opacity = burn::tensor::activation::sigmoid(splats.opacity_logits.clone());
            loss = loss + opacity.mean() * self.opacity_reg;
        }
        if self.scale_reg > 0.0 {
            loss = loss + splats.log_scales.clone().exp().mean() * self.scale_reg;
        }
        loss
    }

    /// The photometric loss of `render` against `target`, plus the LPIPS term where it applies.
    fn loss(&self, render: Tensor<3>, target: &StepTarget) -> Tensor<1> {
        let photometric = photometric_loss_fast(
            render.clone(),
            target.image.clone(),
            target.valid.clone(),
            self.ssim_lambda,
        );
        match (self.perceptual, &target.perceptual) {
            (Some((net, weight)), Some(pt)) => photometric + pt.loss(net, render) * weight,
            _ => photometric,
        }
    }
}

/// A step's scalar results and the gradients of every group.
#[derive(Clone, Debug)]
pub struct StepOutput {
    pub loss: f32,
    /// PSNR of the render over the pixels that count.
    pub psnr: f32,
    pub grads: Gradients,
}

/// Renders `splats` for `target`'s camera, scores it and differentiates the loss.
pub fn loss_and_gradients(
    splats: &Splats,
    target: &StepTarget,
    sh_degree: u32,
    background: [f32; 3],
    terms: LossTerms<'_>,
    device: &Device,
) -> Result<StepOutput, UnsupportedDevice> {
    let leaves = SplatTensors::from_splats(splats, device, true)?;
    let settings = RasterSettings {
        camera: target.camera.clone(),
        sh_degree,
        background,
    };
    let render = leaves.render(&settings);
    let rendered = tensor_values(render.clone().detach());
    let loss = terms.regularised(terms.loss(render, target), &leaves);
    let loss_value = tensor_values(loss.clone().detach())[0];
    let grads = leaves.gradients(&loss.backward());
    Ok(StepOutput {
        loss: loss_value,
        psnr: masked_psnr(&rendered, target),
        grads,
    })
}

/// A step on parameters that stay on the device (`ResidentParams`, GPU runs): what comes back
/// to the host is the loss, the PSNR and one finiteness flag; the gradients stay on the device
/// for its Adam and the densification statistics for `densify::DeviceStats`.
pub struct ResidentStep {
    pub loss: f32,
    pub psnr: f32,
    /// Whether the loss and every gradient are finite.
    pub finite: bool,
    /// Per group, as the flat `[N · stride]` parameter tensors.
    pub grads: Vec<Option<Tensor<1>>>,
    /// `[N, 2]`: the probe's (‖∂L/∂μ₂‖, radius) per splat, on the device.
    pub densify_probe: Tensor<2>,
}

/// [`loss_and_gradients`] on the device-resident splat groups of `params` (`n` splats, group
/// order as `Group::ALL`).
pub fn resident_loss_and_gradients(
    params: &ResidentParams,
    n: usize,
    target: &StepTarget,
    sh_degree: u32,
    background: [f32; 3],
    terms: LossTerms<'_>,
    device: &Device,
) -> ResidentStep {
    let leaves = params.leaves(|_| true);
    let ad = device.clone().autodiff();
    let shaped = |i: usize| {
        let stride = Group::ALL[i].stride();
        leaves[i].clone().reshape([n, stride])
    };
    let tensors = SplatTensors {
        means: shaped(0),
        log_scales: shaped(1),
        quats: shaped(2),
        opacity_logits: leaves[3].clone(),
        sh_dc: shaped(4),
        sh_rest: shaped(5),
        probe: Tensor::<2>::zeros([n, 2], &ad).require_grad(),
    };
    let settings = RasterSettings {
        camera: target.camera.clone(),
        sh_degree,
        background,
    };
    let render = tensors.render(&settings);
    let squared = (render.clone().detach() - target.image.clone()).powi_scalar(2);
    let mse = match &target.valid {
        Some(v) => (squared * v.clone()).sum() / (v.clone().sum() * 3.0).clamp_min(1.0),
        None => squared.mean(),
    };
    let loss = terms.regularised(terms.loss(render, target), &tensors);
    let loss_value = loss.clone().detach().inner();
    let grads = loss.backward();
    let group_grads: Vec<Option<Tensor<1>>> = leaves.iter().map(|l| l.grad(&grads)).collect();
    let flag = ResidentParams::non_finite_probe(&group_grads, device);
    let scalars = tensor_values(Tensor::cat(vec![loss_value, mse.inner(), flag], 0));
    let densify_probe = tensors
        .probe
        .grad(&grads)
        .unwrap_or_else(|| Tensor::<2>::zeros([n, 2], device));
    ResidentStep {
        loss: scalars[0],
        psnr: psnr_from_mse(scalars[1] as f64) as f32,
        finite: scalars[0].is_finite() && scalars[2].is_finite(),
        grads: group_grads,
        densify_probe,
    }
}

fn masked_psnr(rendered: &[f32], target: &StepTarget) -> f32 {
    let (mut sq, mut count) = (0.0f64, 0usize);
    for (p, (r, t)) in rendered
        .chunks_exact(3)
        .zip(target.target_values.chunks_exact(3))
        .enumerate()
    {
        if target.ignore.as_ref().is_none_or(|m| !m[p]) {
            for ch in 0..3 {
                let d = (r[ch] - t[ch]) as f64;
                sq += d * d;
            }
            count += 3;
        }
    }
    psnr_from_mse(sq / count.max(1) as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::gs::raster::{self, tests::smooth_scene, tests::test_camera};
    use crate::field::gs::sh;
    use crate::field::gs::splats::Group;
    use crate::train::adam::AdamState;
    use crate::train::gs::loss::{photometric_loss, photometric_loss_tensor};
    use rand::{Rng, SeedableRng};

    #[test]
    fn burn_step_matches_the_hand_written_loss_and_backward() {
        let splats = smooth_scene(3);
        let (cam, pose) = test_camera(24, 20, 20.0);
        let camera = RenderCamera::new(&cam, &pose).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        let target: Vec<f32> = (0..24 * 20 * 3)
            .map(|_| rng.random_range(0.1..0.9))
            .collect();
        let ignore: Vec<bool> = (0..24 * 20).map(|p| p % 9 == 2).collect();
        let device = Device::flex();
        let st = StepTarget::new(
            camera.clone(),
            target.clone(),
            Some(ignore.clone()),
            &device.clone().autodiff(),
        );
        let bg = [0.1, 0.2, 0.3];
        let out =
            loss_and_gradients(&splats, &st, 3, bg, LossTerms::photometric(0.2), &device).unwrap();
        let fwd = raster::render(&splats, &camera, 3, bg);
        let reference = photometric_loss(&fwd.image, &target, Some(&ignore), 24, 20, 0.2);
        assert!(
            (out.loss - reference.loss).abs() < 1e-5,
            "{} vs {}",
            out.loss,
            reference.loss
        );
        assert!((out.psnr - reference.psnr).abs() < 1e-3);
        let want = raster::backward(&splats, &camera, &fwd, &reference.d_render);
        for g in Group::ALL {
            let (a, b) = (out.grads.group(g), want.group(g));
            let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            for (x, y) in a.iter().zip(b) {
                assert!(
                    (x - y).abs() <= 1e-4 * scale + 1e-7,
                    "{}: {x} vs {y}",
                    g.name()
                );
            }
        }
        assert_eq!(out.grads.visible, want.visible);
    }

    /// The regularisers add their analytic gradients to the photometric loss's: λ σ(1 − σ) / N
    /// per opacity logit, λ e^s / 3N per log-scale (N splats), and touch no other group.
    #[test]
    fn opacity_and_scale_regularisers_add_their_gradients() {
        let splats = smooth_scene(3);
        let (cam, pose) = test_camera(24, 20, 20.0);
        let camera = RenderCamera::new(&cam, &pose).unwrap();
        let target: Vec<f32> = (0..24 * 20 * 3).map(|i| (i % 7) as f32 / 7.0).collect();
        let device = Device::flex();
        let st = StepTarget::new(camera, target, None, &device.clone().autodiff());
        let bg = [0.0; 3];
        let plain = LossTerms::photometric(0.2);
        let (lo, ls) = (0.3f32, 0.7f32);
        let terms = LossTerms {
            opacity_reg: lo,
            scale_reg: ls,
            ..plain
        };
        let a = loss_and_gradients(&splats, &st, 3, bg, plain, &device).unwrap();
        let b = loss_and_gradients(&splats, &st, 3, bg, terms, &device).unwrap();
        let n = splats.len() as f32;
        let logits = splats.group(Group::OpacityLogits);
        let sigmoid = |x: f32| 1.0 / (1.0 + (-x).exp());
        let mean_opacity = logits.iter().map(|&x| sigmoid(x)).sum::<f32>() / n;
        let log_scales = splats.group(Group::LogScales);
        let mean_scale = log_scales.iter().map(|s| s.exp()).sum::<f32>() / (3.0 * n);
        let want_loss = a.loss + lo * mean_opacity + ls * mean_scale;
        assert!(
            (b.loss - want_loss).abs() < 1e-5,
            "{} vs {want_loss}",
            b.loss
        );
        for g in Group::ALL {
            let (ga, gb) = (a.grads.group(g), b.grads.group(g));
            for (i, (x, y)) in ga.iter().zip(gb).enumerate() {
                let extra = match g {
                    Group::OpacityLogits => {
                        let s = sigmoid(logits[i]);
                        lo * s * (1.0 - s) / n
                    }
                    Group::LogScales => ls * log_scales[i].exp() / (3.0 * n),
                    _ => 0.0,
                };
                assert!(
                    (y - x - extra).abs() < 1e-5 * (1.0 + extra.abs()),
                    "{} [{i}]: {y} − {x} vs {extra}",
                    g.name()
                );
            }
        }
    }

    /// The device-resident step (here on flex, where every build can run it; on lavapipe in the
    /// GPU training test) gives the host step's loss, PSNR, gradients and densification
    /// statistics, and its device Adam the host Adam's update.
    #[test]
    fn resident_step_matches_the_host_step() {
        let splats = smooth_scene(3);
        let (cam, pose) = test_camera(24, 20, 20.0);
        let camera = RenderCamera::new(&cam, &pose).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let target: Vec<f32> = (0..24 * 20 * 3)
            .map(|_| rng.random_range(0.1..0.9))
            .collect();
        let ignore: Vec<bool> = (0..24 * 20).map(|p| p % 7 == 3).collect();
        let device = Device::flex();
        let st = StepTarget::new(camera, target, Some(ignore), &device.clone().autodiff());
        let bg = [0.1, 0.2, 0.3];
        let host =
            loss_and_gradients(&splats, &st, 3, bg, LossTerms::photometric(0.2), &device).unwrap();
        let state = AdamState::zeros(&splats.data, 1e-15);
        let mut params = ResidentParams::upload(&splats.data, &state, &device);
        let out = resident_loss_and_gradients(
            &params,
            splats.len(),
            &st,
            3,
            bg,
            LossTerms::photometric(0.2),
            &device,
        );
        assert!(out.finite);
        assert!(
            (out.loss - host.loss).abs() < 1e-5,
            "{} vs {}",
            out.loss,
            host.loss
        );
        assert!(
            (out.psnr - host.psnr).abs() < 1e-3,
            "{} vs {}",
            out.psnr,
            host.psnr
        );
        let probe = tensor_values(out.densify_probe.clone());
        let radius2d: Vec<f32> = probe.iter().skip(1).step_by(2).copied().collect();
        assert_eq!(radius2d, host.grads.radius2d);
        for (a, b) in probe.iter().step_by(2).zip(&host.grads.mean2d_norm) {
            assert!((a - b).abs() <= 1e-4 * b.abs() + 1e-7, "{a} vs {b}");
        }
        let lrs = [0.01, 0.005, 0.001, 0.05, 0.0025, 0.000125];
        // Adam's first step is ±lr wherever a gradient is not ~0, so the host update is fed the
        // device's gradients: a sign flip of a rounding-sized gradient would be no error.
        let mut device_grads: crate::field::gs::splats::GroupData = Default::default();
        for (i, g) in out.grads.iter().enumerate() {
            let g = g.clone().expect("every group gets a gradient");
            let want = host.grads.group(Group::ALL[i]);
            let got = tensor_values(g.clone());
            let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "{}", Group::ALL[i].name());
            for (x, y) in got.iter().zip(want) {
                assert!(
                    (x - y).abs() <= 1e-4 * scale + 1e-7,
                    "{}: {x} vs {y}",
                    Group::ALL[i].name()
                );
            }
            device_grads[i] = got;
            params.step(i, g, lrs[i], 1e-15);
        }
        let mut host_splats = splats.clone();
        let mut host_adam = state.clone();
        host_adam.step(&mut host_splats.data, &device_grads, &lrs);
        let mut moved = splats.clone();
        let mut moved_state = state.clone();
        params.download(&mut moved.data, &mut moved_state);
        assert_eq!(moved_state.t, vec![1; 6]);
        for (a, b) in moved
            .data
            .iter()
            .flatten()
            .zip(host_splats.data.iter().flatten())
        {
            assert!((a - b).abs() < 1e-5, "parameter {a} vs {b}");
        }
    }

    /// The training objective as training builds it: the op, then the burn loss with a mask.
    fn objective(splats: &Splats, s: &RasterSettings, target: &[f32], valid: &[f32]) -> f64 {
        let device = Device::flex();
        let tensors = SplatTensors::from_splats(splats, &device, false).unwrap();
        let (h, w) = (s.camera.height, s.camera.width);
        let target = Tensor::<3>::from_data(TensorData::new(target.to_vec(), [h, w, 3]), &device);
        let valid = Tensor::<3>::from_data(TensorData::new(valid.to_vec(), [h, w, 1]), &device);
        let loss = photometric_loss_tensor(tensors.render(s), target, Some(valid), 0.2);
        tensor_values(loss)[0] as f64
    }

    #[test]
    fn op_and_loss_chain_matches_finite_differences() {
        let degree = 3;
        let splats = smooth_scene(degree);
        let (cam, pose) = test_camera(24, 20, 20.0);
        let s = RasterSettings {
            camera: RenderCamera::new(&cam, &pose).unwrap(),
            sh_degree: degree,
            background: [0.3, 0.2, 0.6],
        };
        let (h, w) = (s.camera.height, s.camera.width);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let target: Vec<f32> = (0..h * w * 3).map(|_| rng.random_range(0.1..0.9)).collect();
        let valid: Vec<f32> = (0..h * w)
            .map(|p| if p % 11 == 4 { 0.0 } else { 1.0 })
            .collect();
        let device = Device::flex();
        let tensors = SplatTensors::from_splats(&splats, &device, true).unwrap();
        let ad = device.clone().autodiff();
        let target_t = Tensor::<3>::from_data(TensorData::new(target.clone(), [h, w, 3]), &ad);
        let valid_t = Tensor::<3>::from_data(TensorData::new(valid.clone(), [h, w, 1]), &ad);
        let loss = photometric_loss_tensor(tensors.render(&s), target_t, Some(valid_t), 0.2);
        let grads = loss.backward();
        let analytic = tensors.gradients(&grads).data;
        let eps = 1e-3f32;
        let mut checked = 0;
        for (gi, group) in Group::ALL.iter().enumerate() {
            let used = if *group == Group::ShRest {
                sh::num_coeffs(degree) * 3 - 3
            } else {
                group.stride()
            };
            for i in 0..splats.len() {
                for k in (0..used).step_by(2) {
                    let idx = i * group.stride() + k;
                    let mut plus = splats.clone();
                    plus.group_mut(*group)[idx] += eps;
                    let mut minus = splats.clone();
                    minus.group_mut(*group)[idx] -= eps;
                    let fd = ((objective(&plus, &s, &target, &valid)
                        - objective(&minus, &s, &target, &valid))
                        / (2.0 * eps as f64)) as f32;
                    let an = analytic[gi][idx];
                    let scale = fd.abs().max(an.abs());
                    assert!(
                        (fd - an).abs() <= 2e-4 + 3e-2 * scale,
                        "{} splat {i} component {k}: analytic {an}, finite difference {fd}",
                        group.name()
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 100, "{checked}");
    }
}
