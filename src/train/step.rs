//! One training step's forward and backward, through burn.
//!
//! The splat groups become autodiff leaves, the image comes from the rasteriser's custom op
//! (`field::gs::op`), the photometric loss from the loss op (`loss_op`), and `backward()`
//! runs burn's autodiff through both hand-written backwards. The gradients then go
//! back to flat host buffers for the optimiser and densification, which edit the splat set
//! in place (adding and removing splats between steps is simplest there).

use burn::tensor::{Device, Tensor, TensorData};

use super::loss::psnr_from_mse;
use super::loss_op::{IgnoreMask, photometric_loss_fast};
use crate::field::gs::op::{RasterSettings, SplatTensors, UnsupportedDevice, tensor_values};
use crate::field::gs::raster::{Gradients, RenderCamera};
use crate::field::gs::splats::Splats;

/// A training view's target and mask as tensors, built once per run.
#[derive(Clone, Debug)]
pub struct StepTarget {
    pub camera: RenderCamera,
    /// `[H, W, 3]`.
    pub image: Tensor<3>,
    pub ignore: IgnoreMask,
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
        Self {
            camera,
            image,
            ignore: ignore.map(Into::into),
            target_values: target,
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
    ssim_lambda: f32,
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
    let loss = photometric_loss_fast(
        render,
        target.image.clone(),
        target.ignore.clone(),
        ssim_lambda,
    );
    let loss_value = tensor_values(loss.clone().detach())[0];
    let grads = leaves.gradients(&loss.backward());
    Ok(StepOutput {
        loss: loss_value,
        psnr: masked_psnr(&rendered, target),
        grads,
    })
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
    use crate::field::gs::splats::Group;
    use crate::train::loss::photometric_loss;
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
        let out = loss_and_gradients(&splats, &st, 3, bg, 0.2, &device).unwrap();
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
}
