//! End-to-end training on a scene generated here: ground-truth images are rendered from a known
//! random splat model, so the target is exactly representable and held-out views measure
//! generalisation, not the renderer's bias.

use homer::field::gs::sh;
use homer::field::gs::splats::{SplatInit, Splats, logit};
use homer::scene::{Camera, Pose};
use homer::train::{
    GsConfig, TrainInput, TrainOptions, TrainView, loss::psnr_from_mse, render_image, train_gs,
};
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
        ..GsConfig::default()
    }
}

#[test]
fn training_improves_held_out_psnr_and_resumes_from_a_checkpoint() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let gt = ground_truth(&mut rng);
    let input = TrainInput {
        views: views(&gt, 12, 0.0),
        points: Vec::new(),
    };
    let test = views(&gt, 4, 0.4);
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
            show_progress: false,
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
