//! The op against the rasteriser it wraps (the whole chain, op → burn loss, against central
//! finite differences is the training step's test, `train::gs::step`).

use super::*;
use crate::compute::tensor_values as values;
use crate::field::gs::raster::RenderCamera;
use crate::field::gs::raster::tests::{smooth_scene, test_camera};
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
