//! End-to-end training on a scene generated here: ground-truth images are rendered from a known
//! random splat model, so the target is exactly representable and held-out views measure
//! generalisation, not the renderer's bias.

use homer::eval::metrics::psnr_from_mse;
use homer::field::gs::sh;
use homer::field::gs::splats::{SplatInit, Splats, logit};
use homer::scene::{Camera, Pose};
use homer::train::gs::{GsConfig, render_image, train_gs};
use homer::train::{TrainInput, TrainOptions, TrainView};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};

fn ground_truth(rng: &mut impl Rng) -> Splats {
    let mut s = Splats::default();
    for _ in 0..250 {
        let mut c = [[0.0f32; 3]; sh::MAX_COEFFS];
        c[0] = [0; 3].map(|_| sh::rgb_to_dc(rng.random_range(0.05..0.95)));
        s.push(&SplatInit {
            mean: [0; 3].map(|_| rng.random_range(-1.0..1.0)),
            log_scale: [0; 3].map(|_| rng.random_range(-2.8f32..-1.6)),
            quat: [
                1.0,
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                0.0,
            ],
            opacity_logit: logit(rng.random_range(0.6..0.95)),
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
            let image = render_image(gt, 0, &camera, &pose, [0.0; 3]).unwrap();
            TrainView {
                name: format!("v{i:02}.png"),
                image,
                camera: camera.clone(),
                cam_to_world: pose,
                ignore: None,
                filled: None,
                near_far: Some((2.5, 5.5)),
            }
        })
        .collect()
}

fn held_out_psnr(model: &Splats, test: &[TrainView]) -> f64 {
    let mut mse = 0.0;
    let mut n = 0.0;
    for v in test {
        let img = render_image(model, 0, &v.camera, &v.cam_to_world, [0.0; 3]).unwrap();
        for (a, b) in img.as_raw().iter().zip(v.image.as_raw()) {
            mse += ((a - b) as f64).powi(2);
            n += 1.0;
        }
    }
    psnr_from_mse(mse / n)
}

/// 12 training views of a seeded ground truth, and 4 held-out views between them.
fn scene() -> (TrainInput, Vec<TrainView>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let gt = ground_truth(&mut rng);
    let input = TrainInput {
        views: views(&gt, 12, 0.0),
        points: Vec::new(),
    };
    (input, views(&gt, 4, 0.4))
}

fn config(steps: u64) -> GsConfig {
    GsConfig {
        steps,
        sh_degree: 0,
        init_random_count: 1500,
        max_splats: 4000,
        refine_start: 100,
        refine_every: 50,
        refine_stop: 250,
        reset_every: 0,
        checkpoint_every: 0,
        lr_means: 1.6e-3,
        // The intervals above are absolute steps, the same for every run length used here.
        schedule_steps: 0,
        ..GsConfig::default()
    }
}

fn psnr_on(model: &Splats, views: &[TrainView]) -> f64 {
    held_out_psnr(model, views)
}

/// A run exactly one opacity-reset interval long: before the schedule fix the reset fired
/// after the last step and the model came out transparent (fern: 5.83 dB held-out after a
/// 3000-step run whose training PSNR was 27.5 dB). Now the model written is an optimised one,
/// so held-out PSNR stays near the training views' PSNR.
#[test]
fn a_run_one_reset_interval_long_ends_on_an_optimised_model() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
    let gt = ground_truth(&mut rng);
    let train = views(&gt, 12, 0.0);
    let test = views(&gt, 4, 0.4);
    let input = TrainInput {
        views: train.clone(),
        points: Vec::new(),
    };
    for (name, cfg) in [
        (
            "absolute",
            GsConfig {
                reset_every: 300,
                ..config(300)
            },
        ),
        (
            "scaled",
            GsConfig {
                schedule_steps: 300,
                reset_every: 300,
                ..config(300)
            },
        ),
    ] {
        let trained = train_gs(&input, &cfg, &TrainOptions::default()).unwrap();
        let (train_psnr, test_psnr) = (
            psnr_on(&trained.splats, &train),
            held_out_psnr(&trained.splats, &test),
        );
        eprintln!("{name}: training views {train_psnr:.2} dB, held-out {test_psnr:.2} dB");
        assert!(
            train_psnr > 20.0,
            "{name}: training PSNR {train_psnr:.2} dB"
        );
        assert!(
            test_psnr > train_psnr - 4.0,
            "{name}: held-out {test_psnr:.2} dB vs training {train_psnr:.2} dB"
        );
        let max_opacity = (0..trained.splats.len())
            .map(|i| trained.splats.opacity(i))
            .fold(0.0f32, f32::max);
        assert!(max_opacity > 0.5, "{name}: the model is transparent");
    }
}

#[test]
fn training_improves_held_out_psnr_and_resumes_from_a_checkpoint() {
    let (input, test) = scene();
    let opts = TrainOptions::default();
    let initial = train_gs(&input, &config(0), &opts).unwrap();
    let psnr0 = held_out_psnr(&initial.splats, &test);
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("checkpoint.bin");
    let first = train_gs(
        &input,
        &config(150),
        &TrainOptions {
            checkpoint: Some(ck.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(first.steps_done, 150);
    let resumed = train_gs(
        &input,
        &config(300),
        &TrainOptions {
            checkpoint: Some(ck.clone()),
            resume: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(resumed.resumed_from, Some(150));
    assert_eq!(resumed.steps_done, 300);
    let psnr_mid = held_out_psnr(&first.splats, &test);
    let psnr1 = held_out_psnr(&resumed.splats, &test);
    eprintln!(
        "held-out PSNR: initial {psnr0:.2} dB, 150 steps {psnr_mid:.2} dB, 300 steps (resumed) {psnr1:.2} dB, {} splats",
        resumed.splats.len()
    );
    // A random initialisation coloured by its pixels sits around 12–15 dB here; fitting the
    // scene must gain a lot more than noise-level differences between held-out views.
    assert!(
        psnr1 > psnr0 + 6.0,
        "initial {psnr0:.2} dB, final {psnr1:.2} dB"
    );
    // The resumed half keeps improving rather than restarting from scratch.
    assert!(
        psnr1 > psnr_mid,
        "150 steps {psnr_mid:.2} dB, resumed to 300 {psnr1:.2} dB"
    );
}

/// The same splat training on a wgpu adapter (lavapipe where there is no GPU) reaches the CPU's
/// PSNR band: the projection, the tile lists, the forward and backward kernels and the loss on
/// the device agree with flex closely enough that the optimisation, densification included,
/// follows the same course.
#[cfg(feature = "gpu")]
#[test]
fn splat_training_on_the_gpu_matches_the_cpu() {
    use homer::compute::{ComputeDevice, DeviceRequest, select};
    let (input, test) = scene();
    let gpu = select(DeviceRequest::Gpu).expect("a wgpu adapter");
    let steps = 300;
    let run = |device: ComputeDevice| {
        let opts = TrainOptions {
            device,
            ..Default::default()
        };
        train_gs(&input, &config(steps), &opts).unwrap()
    };
    let on_gpu = run(gpu.clone());
    let on_cpu = run(ComputeDevice::cpu());
    let psnr_gpu = held_out_psnr(&on_gpu.splats, &test);
    let psnr_cpu = held_out_psnr(&on_cpu.splats, &test);
    eprintln!(
        "{steps} steps: held-out PSNR {psnr_cpu:.2} dB on the CPU ({} splats, {:.3} s/step), \
         {psnr_gpu:.2} dB on {} ({} splats, {:.3} s/step)",
        on_cpu.splats.len(),
        on_cpu.seconds / steps as f64,
        gpu.description,
        on_gpu.splats.len(),
        on_gpu.seconds / steps as f64
    );
    assert!(psnr_gpu > 20.0, "gpu {psnr_gpu:.2} dB");
    // Growth needs the densification statistics, which the GPU run gathers on the device.
    let initial = config(steps).init_random_count;
    assert!(
        on_gpu.splats.len() > initial,
        "the gpu run never grew past its {initial} initial splats"
    );
    assert!(
        (psnr_gpu - psnr_cpu).abs() < 1.0,
        "cpu {psnr_cpu:.2} dB, gpu {psnr_gpu:.2} dB"
    );
}
