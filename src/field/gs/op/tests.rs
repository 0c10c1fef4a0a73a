//! The op against the rasteriser it wraps, and the whole chain (op → burn loss) against
//! central finite differences.

use super::*;
use crate::compute::tensor_values as values;
use crate::field::gs::raster::RenderCamera;
use crate::field::gs::raster::tests::{smooth_scene, test_camera};
use crate::field::gs::sh;
use crate::field::gs::splats::Group;
use crate::train::loss::photometric_loss_tensor;
use burn::tensor::Device;
use rand::{Rng, SeedableRng};

fn settings(degree: u32) -> RasterSettings {
    let (cam, pose) = test_camera(24, 20, 20.0);
    RasterSettings {
        camera: RenderCamera::new(&cam, &pose).unwrap(),
        sh_degree: degree,
        background: [0.3, 0.2, 0.6],
    }
}

#[test]
fn forward_is_the_rasterisers_image() {
    let splats = smooth_scene(3);
    let s = settings(3);
    let device = Device::flex();
    let tensors = SplatTensors::from_splats(&splats, &device, false).unwrap();
    let image = tensors.render(&s);
    assert_eq!(image.dims(), [20, 24, 3]);
    let direct = raster::render(&splats, &s.camera, 3, s.background);
    assert_eq!(values(image), direct.image);
}

#[test]
fn backward_is_the_rasterisers_backward_and_the_probe_carries_densify_statistics() {
    let splats = smooth_scene(3);
    let s = settings(3);
    let device = Device::flex();
    let tensors = SplatTensors::from_splats(&splats, &device, true).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let weights: Vec<f32> = (0..20 * 24 * 3)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let w = Tensor::<3>::from_data(
        TensorData::new(weights.clone(), [20, 24, 3]),
        &device.clone().autodiff(),
    );
    let loss = (tensors.render(&s) * w).sum();
    let grads = loss.backward();
    let direct = raster::backward(
        &splats,
        &s.camera,
        &raster::render(&splats, &s.camera, 3, s.background),
        &weights,
    );
    assert!(tensors.means.grad(&grads).is_some() && tensors.probe.grad(&grads).is_some());
    let read = tensors.gradients(&grads);
    let got = &read.data;
    for (group, (got, want)) in Group::ALL.iter().zip(got.iter().zip(&direct.data)) {
        assert_eq!(got, want, "group {}", group.name());
    }
    assert_eq!(read.mean2d_norm, direct.mean2d_norm);
    assert_eq!(read.visible, direct.visible);
    assert_eq!(read.radius2d, direct.radius2d);
    assert!(direct.visible.iter().all(|&v| v));
    assert!(direct.mean2d_norm.iter().any(|&v| v > 0.0));
}

/// The training objective as training builds it: the op, then the burn loss with a mask.
fn objective(splats: &Splats, s: &RasterSettings, target: &[f32], valid: &[f32]) -> f64 {
    let device = Device::flex();
    let tensors = SplatTensors::from_splats(splats, &device, false).unwrap();
    let (h, w) = (s.camera.height, s.camera.width);
    let target = Tensor::<3>::from_data(TensorData::new(target.to_vec(), [h, w, 3]), &device);
    let valid = Tensor::<3>::from_data(TensorData::new(valid.to_vec(), [h, w, 1]), &device);
    let loss = photometric_loss_tensor(tensors.render(s), target, Some(valid), 0.2);
    values(loss)[0] as f64
}

#[test]
fn op_and_loss_chain_matches_finite_differences() {
    let degree = 3;
    let splats = smooth_scene(degree);
    let s = settings(degree);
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
