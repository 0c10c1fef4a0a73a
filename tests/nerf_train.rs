//! NeRF training end to end on a tiny scene generated here (images rendered from a known random
//! splat model, 64×48): held-out PSNR must rise well above the untrained field's, a resumed run
//! must continue from its checkpoint, and the saved model must render what training produced.

use burn::tensor::Device;
use homer::eval::metrics::psnr_from_mse;
use homer::field::gs::sh;
use homer::field::gs::splats::{SplatInit, Splats, logit};
use homer::field::nerf::NerfConfig;
use homer::field::nerf::model::NerfModel;
use homer::field::nerf::render::render_image;
use homer::scene::{Camera, Pose};
use homer::train::nerf::train_nerf;
use homer::train::{TrainInput, TrainOptions, TrainView};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};

fn ground_truth(rng: &mut impl Rng) -> Splats {
    let mut s = Splats::default();
    for _ in 0..150 {
        let mut c = [[0.0f32; 3]; sh::MAX_COEFFS];
        c[0] = [0; 3].map(|_| sh::rgb_to_dc(rng.random_range(0.05..0.95)));
        s.push(&SplatInit {
            mean: [0; 3].map(|_| rng.random_range(-1.0..1.0)),
            log_scale: [0; 3].map(|_| rng.random_range(-2.0f32..-1.2)),
            quat: [1.0, rng.random_range(-0.5..0.5), 0.0, 0.0],
            opacity_logit: logit(rng.random_range(0.8..0.99)),
            sh: c,
        });
    }
    s
}

fn views(gt: &Splats, count: usize, phase: f64) -> Vec<TrainView> {
    let camera = Camera::pinhole(1, 64, 48, 60.0, 60.0, 32.0, 24.0);
    (0..count)
        .map(|i| {
            let a = phase + i as f64 * std::f64::consts::TAU / count as f64;
            let eye = Point3::new(4.0 * a.cos(), -1.0 + 0.3 * (3.0 * a).sin(), 4.0 * a.sin());
            let pose = Pose::look_at(eye, Point3::origin(), Vector3::new(0.0, -1.0, 0.0));
            let image =
                homer::train::gs::render_image(gt, 0, &camera, &pose, [0.2, 0.3, 0.4]).unwrap();
            TrainView {
                name: format!("v{i:02}.png"),
                image,
                camera: camera.clone(),
                cam_to_world: pose,
                ignore: None,
                filled: None,
                near_far: None,
            }
        })
        .collect()
}

fn held_out_psnr(model: &NerfModel, test: &[TrainView]) -> f64 {
    let (mut mse, mut n) = (0.0, 0.0);
    for v in test {
        let img = render_image(model, &v.camera, &v.cam_to_world, &Device::flex()).unwrap();
        for (a, b) in img.as_raw().iter().zip(v.image.as_raw()) {
            mse += ((a - b) as f64).powi(2);
            n += 1.0;
        }
    }
    psnr_from_mse(mse / n)
}

fn config(steps: u64) -> NerfConfig {
    NerfConfig {
        steps,
        rays_per_batch: 512,
        levels: 8,
        log2_table: 14,
        max_res: 256,
        proposal_log2_table: 12,
        proposal_samples: vec![32, 16],
        field_samples: 16,
        proposal_warmup: 100,
        lr_final: 1e-3,
        checkpoint_every: 0,
        ..NerfConfig::default()
    }
}

/// 24 training views and 3 held-out views of one generated splat scene.
fn scene() -> (TrainInput, Vec<TrainView>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let gt = ground_truth(&mut rng);
    let input = TrainInput {
        views: views(&gt, 24, 0.0),
        points: Vec::new(),
    };
    (input, views(&gt, 3, 0.3))
}

#[test]
fn nerf_training_fits_held_out_views_and_resumes() {
    let (input, test) = scene();
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("checkpoint.bin");
    let untrained = train_nerf(&input, &config(0), &TrainOptions::default()).unwrap();
    let psnr0 = held_out_psnr(&untrained.model, &test);
    let first = train_nerf(
        &input,
        &config(150),
        &TrainOptions {
            checkpoint: Some(ck.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(first.steps_done, 150);
    // Asked for another frame on resume, the field keeps the one it was trained in.
    let mut resume_config = config(300);
    resume_config.center = homer::field::nerf::sampler::Center::Focus;
    let resumed = train_nerf(
        &input,
        &resume_config,
        &TrainOptions {
            checkpoint: Some(ck.clone()),
            resume: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(resumed.resumed_from, Some(150));
    assert_eq!(resumed.steps_done, 300);
    // (The checkpoint's JSON header may round the last bit of the rotation.)
    let (a, b) = (&resumed.model.norm, &first.model.norm);
    assert_eq!((a.center, a.scale), (b.center, b.scale));
    assert!(
        a.rotation
            .iter()
            .zip(&b.rotation)
            .all(|(x, y)| (x - y).abs() < 1e-12)
    );
    assert_eq!(resumed.model.config.center, first.model.config.center);
    let psnr_mid = held_out_psnr(&first.model, &test);
    let psnr1 = held_out_psnr(&resumed.model, &test);
    eprintln!(
        "held-out PSNR: untrained {psnr0:.2} dB, 150 steps {psnr_mid:.2} dB, 300 steps (resumed) \
         {psnr1:.2} dB; {:.3} s/step (forward {:.3}, backward {:.3}, Adam {:.3})",
        resumed.seconds / 150.0,
        resumed.step_times.sample_and_forward,
        resumed.step_times.backward,
        resumed.step_times.optimizer
    );
    // Measured: untrained 15.5 dB, 150 steps 24.1 dB, resumed to 300 steps 28.1 dB.
    assert!(psnr1 > 24.0, "final {psnr1:.2} dB");
    assert!(
        psnr1 > psnr0 + 8.0,
        "untrained {psnr0:.2} dB, final {psnr1:.2} dB"
    );
    // The resumed half keeps improving rather than restarting from scratch.
    assert!(
        psnr1 > psnr_mid + 1.0,
        "150 steps {psnr_mid:.2} dB, resumed {psnr1:.2} dB"
    );
    // The model file renders exactly what the trained parameters do.
    let path = dir.path().join("model");
    resumed.model.save(&path).unwrap();
    let loaded = NerfModel::load(&path).unwrap();
    let cpu = Device::flex();
    let a = render_image(&loaded, &test[0].camera, &test[0].cam_to_world, &cpu).unwrap();
    let b = render_image(&resumed.model, &test[0].camera, &test[0].cam_to_world, &cpu).unwrap();
    assert_eq!(a.as_raw(), b.as_raw());
}

/// The same training on a wgpu adapter (lavapipe where there is no GPU) reaches the CPU's
/// PSNR band: the hash-encoding kernels, the MLPs and the renderer on the device agree with
/// flex closely enough that the optimisation follows the same course.
#[cfg(feature = "gpu")]
#[test]
fn nerf_training_on_the_gpu_matches_the_cpu() {
    use homer::compute::{ComputeDevice, DeviceRequest, select};
    let (input, test) = scene();
    let gpu = select(DeviceRequest::Gpu).expect("a wgpu adapter");
    let run = |device: ComputeDevice| {
        let opts = TrainOptions {
            device,
            ..Default::default()
        };
        train_nerf(&input, &config(150), &opts).unwrap()
    };
    let on_gpu = run(gpu.clone());
    let on_cpu = run(ComputeDevice::cpu());
    let psnr_gpu = held_out_psnr(&on_gpu.model, &test);
    let psnr_cpu = held_out_psnr(&on_cpu.model, &test);
    eprintln!(
        "150 steps: held-out PSNR {psnr_cpu:.2} dB on the CPU ({:.3} s/step), {psnr_gpu:.2} dB on {} \
         ({:.3} s/step)",
        on_cpu.seconds / 150.0,
        gpu.description,
        on_gpu.seconds / 150.0
    );
    assert!(psnr_gpu > 20.0, "gpu {psnr_gpu:.2} dB");
    assert!(
        (psnr_gpu - psnr_cpu).abs() < 1.0,
        "cpu {psnr_cpu:.2} dB, gpu {psnr_gpu:.2} dB"
    );
    // Rendering on the device gives the CPU's image up to rounding.
    let v = &test[0];
    let a = render_image(&on_gpu.model, &v.camera, &v.cam_to_world, &gpu.device).unwrap();
    let b = render_image(&on_gpu.model, &v.camera, &v.cam_to_world, &Device::flex()).unwrap();
    let max_diff = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(max_diff <= 2.0 / 255.0, "render differs by {max_diff}");
}

/// A checkpoint written from the device-resident parameters (GPU run) resumes on the CPU and
/// keeps improving: the host copy made for it carries the trained state and the Adam moments.
#[cfg(feature = "gpu")]
#[test]
fn a_gpu_checkpoint_resumes_on_the_cpu() {
    use homer::compute::{ComputeDevice, DeviceRequest, select};
    let (input, test) = scene();
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("checkpoint.bin");
    let gpu = select(DeviceRequest::Gpu).expect("a wgpu adapter");
    let first = train_nerf(
        &input,
        &config(100),
        &TrainOptions {
            checkpoint: Some(ck.clone()),
            device: gpu,
            ..Default::default()
        },
    )
    .unwrap();
    let resumed = train_nerf(
        &input,
        &config(200),
        &TrainOptions {
            checkpoint: Some(ck),
            resume: true,
            device: ComputeDevice::cpu(),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(resumed.resumed_from, Some(100));
    let psnr_gpu = held_out_psnr(&first.model, &test);
    let psnr_resumed = held_out_psnr(&resumed.model, &test);
    eprintln!(
        "100 steps on the GPU {psnr_gpu:.2} dB, resumed to 200 on the CPU {psnr_resumed:.2} dB"
    );
    assert!(psnr_gpu > 20.0, "gpu {psnr_gpu:.2} dB");
    assert!(
        psnr_resumed > psnr_gpu + 1.0,
        "gpu {psnr_gpu:.2} dB, resumed {psnr_resumed:.2} dB"
    );
}
