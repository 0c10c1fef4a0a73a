//! The GPU renderer against the CPU rasteriser (`raster.rs`, itself checked against a
//! brute-force reference and finite differences), on whatever adapter `--device gpu` finds:
//! Mesa's lavapipe on machines without a GPU.

use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};

use crate::compute::tensor_values;
use crate::field::gs::raster::tests::{random_splats, test_camera};
use crate::field::gs::raster::{self, RenderCamera};
use crate::field::gs::sh;
use crate::field::gs::splats::{Group, SplatInit, Splats, logit};
use crate::field::gs::tensors::{RasterSettings, SplatTensors};

fn gpu() -> Device {
    crate::compute::test_gpu("splat rasteriser")
}

/// A camera whose image is no multiple of the tile size.
fn settings() -> RasterSettings {
    let (cam, pose) = test_camera(70, 45, 60.0);
    RasterSettings {
        camera: RenderCamera::new(&cam, &pose).unwrap(),
        sh_degree: 3,
        background: [0.3, 0.2, 0.6],
    }
}

/// `n` random splats, plus ones behind the camera, far off the image, nearly transparent and
/// huge, which the projection must cull or clamp as the CPU does.
fn scene(n: usize, seed: u64) -> Splats {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut s = random_splats(&mut rng, n, (-3.5, -1.2), (0.05, 0.98), 3);
    let mut sh_c = [[0.0f32; 3]; sh::MAX_COEFFS];
    sh_c[0] = [sh::rgb_to_dc(0.7), sh::rgb_to_dc(0.2), sh::rgb_to_dc(0.4)];
    for (mean, log_scale, opacity) in [
        ([0.0, 0.0, -6.0], -1.0, 0.9),  // behind the camera (it sits at z = −4)
        ([9.0, 0.0, 0.0], -1.0, 0.9),   // off the image, inside the widened frustum clamp
        ([0.0, 40.0, 1.0], 0.5, 0.9),   // far outside: the Jacobian's clamp applies
        ([0.1, 0.1, 0.0], -1.0, 0.002), // below 1/255
        ([0.0, 0.1, 0.5], 0.2, 0.6),    // larger than the image
    ] {
        s.push(&SplatInit {
            mean,
            log_scale: [log_scale, log_scale - 0.3, log_scale + 0.2],
            quat: [0.9, 0.1, -0.2, 0.3],
            opacity_logit: logit(opacity),
            sh: sh_c,
        });
    }
    s
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// ‖a − b‖ / ‖b‖.
fn relative_error(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
    let norm: f64 = b.iter().map(|y| (*y as f64).powi(2)).sum();
    (diff / norm.max(1e-30)).sqrt()
}

#[test]
fn forward_matches_the_cpu_rasteriser() {
    let s = settings();
    for (n, seed) in [(300, 1), (3000, 2)] {
        let splats = scene(n, seed);
        let want = raster::render(&splats, &s.camera, s.sh_degree, s.background);
        let tensors = SplatTensors::from_splats(&splats, &gpu(), false).unwrap();
        let image = tensors.render(&s);
        assert_eq!(image.dims(), [45, 70, 3]);
        let got = tensor_values(image);
        let err = max_abs_diff(&got, &want.image);
        let mean: f32 = got
            .iter()
            .zip(&want.image)
            .map(|(a, b)| (a - b).abs())
            .sum::<f32>()
            / got.len() as f32;
        eprintln!(
            "splat forward, gpu vs cpu, {} splats ({} visible): max |Δ| {err:.2e}, mean {mean:.2e}",
            splats.len(),
            want.visible_count()
        );
        assert!(err < 1e-5, "max |Δ| {err}");
        assert!(mean < 1e-6, "mean |Δ| {mean}");
        // The larger scene's lists span several of the forward's 256-splat batches, and its
        // pixels turn opaque before their lists end (the walk stops early).
        let (longest_list, furthest_walk) = want.longest_list_and_walk();
        eprintln!("longest tile list {longest_list}, furthest walk {furthest_walk}");
        if n == 3000 {
            assert!(longest_list > 2 * 256, "longest list {longest_list}");
            assert!((furthest_walk as usize) < longest_list);
        }
    }
}

#[test]
fn every_gradient_group_and_the_densify_statistics_match_the_cpu() {
    let s = settings();
    let splats = scene(1500, 3);
    let (h, w) = (s.camera.height, s.camera.width);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    let mut weights: Vec<f32> = (0..h * w * 3)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    // Pixels with no gradient take the backward kernel's early exit.
    weights[..w * 3 * 2].fill(0.0);
    let fwd = raster::render(&splats, &s.camera, s.sh_degree, s.background);
    // The GPU kernels walk the lists 256 entries at a time: some pixel must walk past one batch.
    let (longest_list, furthest_walk) = fwd.longest_list_and_walk();
    eprintln!("longest tile list {longest_list}, furthest walk {furthest_walk}");
    assert!(furthest_walk > 256, "furthest walk {furthest_walk}");
    let want = raster::backward(&splats, &s.camera, &fwd, &weights);
    let device = gpu();
    let tensors = SplatTensors::from_splats(&splats, &device, true).unwrap();
    let wt = Tensor::<3>::from_data(TensorData::new(weights, [h, w, 3]), &device.autodiff());
    let grads = (tensors.render(&s) * wt).sum().backward();
    let got = tensors.gradients(&grads);
    for group in Group::ALL {
        let (g, e) = (got.group(group), want.group(group));
        let rel = relative_error(g, e);
        eprintln!(
            "splat backward {}: ‖Δ‖/‖cpu‖ {rel:.2e}, max |Δ| {:.2e}",
            group.name(),
            max_abs_diff(g, e)
        );
        assert!(rel < 1e-4, "group {}: relative error {rel}", group.name());
        assert!(
            e.iter().any(|&v| v != 0.0),
            "group {} is all zero",
            group.name()
        );
    }
    let rel = relative_error(&got.mean2d_norm, &want.mean2d_norm);
    eprintln!("densify statistic ‖∂L/∂μ₂‖: ‖Δ‖/‖cpu‖ {rel:.2e}");
    assert!(rel < 1e-4);
    assert_eq!(got.visible, want.visible);
    assert!(max_abs_diff(&got.radius2d, &want.radius2d) <= 1.0 / 70.0 + 1e-6);
    assert!(got.all_finite());
    // The culled extras (behind, off the image, transparent) get nothing.
    let n = splats.len();
    for i in [n - 5, n - 4, n - 2] {
        assert!(!want.visible[i]);
        assert_eq!(&got.group(Group::Means)[i * 3..i * 3 + 3], &[0.0; 3]);
    }
}

#[test]
fn both_atomic_adds_give_the_same_screen_gradients() {
    use crate::field::gs::raster_gpu;
    let s = settings();
    let splats = scene(800, 5);
    let device = gpu();
    let tensors = SplatTensors::from_splats(&splats, &device, false).unwrap();
    let screen = super::project(&tensors, &s);
    let frame = raster_gpu::Frame {
        width: s.camera.width,
        height: s.camera.height,
    };
    let burn::backend::DispatchDevice::Cube(cube) = device.as_dispatch() else {
        panic!("not a cube device: {device:?}");
    };
    let client = cube.client();
    let upload = |values: Vec<f32>, shape: Vec<usize>| {
        crate::compute::cube::upload(&client, cube, shape, &values)
    };
    let n = splats.len();
    let on_screen = raster_gpu::ScreenSplats::new(
        upload(tensor_values(screen.mean2d), vec![n, 2]),
        upload(tensor_values(screen.conic), vec![n, 3]),
        upload(tensor_values(screen.color), vec![n, 3]),
        upload(tensor_values(screen.opacity), vec![n]),
        upload(tensor_values(screen.aux), vec![n, 3]),
    );
    let (_, fwd) = raster_gpu::forward(&on_screen, frame, s.background);
    assert!(fwd.intersections > splats.len());
    let mut rng = rand_pcg::Pcg64::seed_from_u64(6);
    let weights: Vec<f32> = (0..frame.width * frame.height * 3)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let d_image = upload(weights, vec![frame.height, frame.width, 3]);
    let native_available = crate::compute::cube::native_float_atomics(&on_screen.aux.client);
    eprintln!("adapter adds f32 atomically: {native_available}");
    let run = |native: bool| {
        let g = raster_gpu::backward_with(&on_screen, &fwd, d_image.clone(), native);
        [g.mean2d, g.conic, g.color, g.opacity, g.probe].map(|t| {
            burn_cubecl::ops::into_data_sync(t)
                .try_to_vec::<f32>()
                .unwrap()
        })
    };
    let cas = run(false);
    assert!(cas[0].iter().any(|&v| v != 0.0));
    if native_available {
        let native = run(true);
        for (a, b) in native.iter().zip(&cas) {
            let rel = relative_error(a, b);
            eprintln!("native vs compare-and-swap: ‖Δ‖/‖·‖ {rel:.2e}");
            assert!(rel < 1e-5);
        }
    }
}
