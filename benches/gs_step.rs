//! Training-step cost of the Gaussian rasteriser against image size and splat count, through
//! the path training uses (the rasteriser and loss custom ops on flex + burn autodiff), with the
//! forward (splats to tensors and the op's render), the loss and the backward (autodiff,
//! including the op's hand-written backward and reading the gradients back) timed apart.
//! The last column is the rasteriser's backward alone, called directly. Random splats fill a
//! unit cube in front of the camera with sizes of a few pixels, like a model mid-training.
//!
//! Run: `cargo bench --bench gs_step` (prints a table; `GS_BENCH_QUICK=1` for one small row;
//! `GS_BENCH_DEVICE=gpu` with `--features gpu`: the step on a wgpu adapter, where the GPU runs
//! asynchronously, so only the step column, which ends when the device has finished its work, is
//! a wall time; the last column stays the CPU rasteriser's).
//! `GS_BENCH_RENDER=1` times rendering instead, at sizes where the tile lists' sort counts: a
//! whole frame through `SplatRenderer` (what `homer render` does), read back, on the device.
//! `GS_BENCH_LOSS=1` times the photometric loss alone, value and gradient read back: the op
//! training uses (hand-written kernels: the CPU ones on flex, the CubeCL ones on a GPU) against
//! the same loss as burn tensor code differentiated by burn.

use std::time::Instant;

use burn::tensor::{Tensor, TensorData};
use homer::compute::{DeviceRequest, select};
use homer::field::gs::raster::{RenderCamera, backward, render};
use homer::field::gs::sh;
use homer::field::gs::splats::{SplatInit, Splats, logit};
use homer::field::gs::tensors::{RasterSettings, SplatTensors};
use homer::scene::{Camera, Pose};
use homer::train::gs::SplatRenderer;
use homer::train::gs::loss::{photometric_loss, photometric_loss_tensor, valid_mask_tensor};
use homer::train::gs::loss_op::photometric_loss_fast;
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};

fn splats(n: usize, rng: &mut impl Rng) -> Splats {
    let mut s = Splats::default();
    for _ in 0..n {
        let mut c = [[0.0f32; 3]; sh::MAX_COEFFS];
        for (k, v) in c.iter_mut().enumerate() {
            *v = [0; 3].map(|_| {
                if k == 0 {
                    rng.random_range(-1.0..1.0)
                } else {
                    rng.random_range(-0.05..0.05)
                }
            });
        }
        s.push(&SplatInit {
            mean: [0; 3].map(|_| rng.random_range(-1.0..1.0)),
            log_scale: [0; 3].map(|_| rng.random_range(-4.5f32..-3.0)),
            quat: [0; 4].map(|_| rng.random_range(-1.0..1.0)),
            opacity_logit: logit(rng.random_range(0.1..0.9)),
            sh: c,
        });
    }
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    // As the binary does (src/memory.rs).
    homer::memory::keep_large_buffers();
    let quick = std::env::var("GS_BENCH_QUICK").is_ok();
    let sizes: &[(u32, u32)] = if quick {
        &[(160, 120)]
    } else {
        &[(160, 120), (320, 240), (504, 378)]
    };
    let counts: &[usize] = if quick {
        &[2_000]
    } else {
        &[2_000, 20_000, 100_000]
    };
    let reps = if quick { 3 } else { 5 };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    let request = match std::env::var("GS_BENCH_DEVICE").as_deref() {
        Ok("gpu") => DeviceRequest::Gpu,
        Ok("auto") => DeviceRequest::Auto,
        _ => DeviceRequest::Cpu,
    };
    let compute = select(request).expect("the requested device");
    println!("device: {}", compute.description);
    println!("threads: {}", rayon::current_num_threads());
    let device = compute.device;
    if std::env::var("GS_BENCH_RENDER").is_ok() {
        render_table(&device, reps, &mut rng);
        return;
    }
    if std::env::var("GS_BENCH_LOSS").is_ok() {
        loss_table(&device, reps, &mut rng);
        return;
    }
    println!(
        "| image | splats | forward ms | loss ms | backward ms | step ms | raster backward alone ms |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let ad = device.clone().autodiff();
    for &(w, h) in sizes {
        let (camera, pose) = bench_camera(w, h);
        let rc = RenderCamera::new(&camera, &pose).expect("pinhole camera");
        let target: Vec<f32> = (0..(w * h * 3) as usize)
            .map(|_| rng.random::<f32>())
            .collect();
        for &n in counts {
            let model = splats(n, &mut rng);
            let (mut tf, mut tl, mut tb, mut tr) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let target_t = Tensor::<3>::from_data(
                TensorData::new(target.clone(), [h as usize, w as usize, 3]),
                &ad,
            );
            let settings = RasterSettings {
                camera: rc.clone(),
                sh_degree: 3,
                background: [0.0; 3],
            };
            for _ in 0..reps {
                let t0 = Instant::now();
                let leaves =
                    SplatTensors::from_splats(&model, &device, true).expect("a rasteriser device");
                let image = leaves.render(&settings);
                let t1 = Instant::now();
                let loss = photometric_loss_fast(image, target_t.clone(), None, 0.2);
                let t2 = Instant::now();
                let grads = loss.backward();
                let means = leaves.means.grad(&grads).map(|g| g.into_data());
                let sh_rest = leaves.sh_rest.grad(&grads).map(|g| g.into_data());
                // On a GPU a read-back's bytes can arrive after `into_data` returns.
                device.sync().expect("the device finishes its work");
                let t3 = Instant::now();
                std::hint::black_box((means, sh_rest));
                let fwd = render(&model, &rc, 3, [0.0; 3]);
                let reference =
                    photometric_loss(&fwd.image, &target, None, w as usize, h as usize, 0.2);
                let t4 = Instant::now();
                std::hint::black_box(backward(&model, &rc, &fwd, &reference.d_render));
                let t5 = Instant::now();
                tf.push((t1 - t0).as_secs_f64() * 1e3);
                tl.push((t2 - t1).as_secs_f64() * 1e3);
                tb.push((t3 - t2).as_secs_f64() * 1e3);
                tr.push((t5 - t4).as_secs_f64() * 1e3);
            }
            let (f, l, b, r) = (median(tf), median(tl), median(tb), median(tr));
            println!(
                "| {w}×{h} | {n} | {f:.1} | {l:.1} | {b:.1} | {:.1} | {r:.1} |",
                f + l + b
            );
        }
    }
}

/// A pinhole camera 3.5 units in front of the splats' unit cube, looking at it.
fn bench_camera(w: u32, h: u32) -> (Camera, Pose) {
    let camera = Camera::pinhole(
        1,
        w,
        h,
        0.9 * w as f64,
        0.9 * w as f64,
        w as f64 / 2.0,
        h as f64 / 2.0,
    );
    let pose = Pose::look_at(
        Point3::new(0.0, 0.0, -3.5),
        Point3::origin(),
        Vector3::new(0.0, -1.0, 0.0),
    );
    (camera, pose)
}

/// Whole-frame render times (median of `reps`, the first render not counted: it uploads the
/// splats and, on a GPU, compiles the kernels).
fn render_table(device: &burn::tensor::Device, reps: usize, rng: &mut impl Rng) {
    println!("| image | splats | render ms |");
    println!("| --- | --- | --- |");
    for (w, h, n) in [
        (504, 378, 30_000),
        (1008, 567, 30_000),
        (1008, 567, 200_000),
    ] {
        let model = splats(n, rng);
        let (camera, pose) = bench_camera(w, h);
        let renderer = SplatRenderer::new(&model, 3, device);
        let mut times = Vec::new();
        for rep in 0..=reps {
            let t0 = Instant::now();
            let image = renderer.render(&camera, &pose, [0.0; 3]).expect("a render");
            std::hint::black_box(image);
            if rep > 0 {
                times.push(t0.elapsed().as_secs_f64() * 1e3);
            }
        }
        println!("| {w}×{h} | {n} | {:.1} |", median(times));
    }
}

/// Loss value and gradient times, the mean of `reps` calls after one warm-up call, each on a
/// fresh render, with a mask that drops a tenth of the pixels, as removal runs have. The calls
/// are timed together, each ending when the device has finished its work.
fn loss_table(device: &burn::tensor::Device, reps: usize, rng: &mut impl Rng) {
    println!("| image | op (hand-written kernels) ms | burn tensor code ms |");
    println!("| --- | --- | --- |");
    let ad = device.clone().autodiff();
    for (w, h) in [(504usize, 378usize), (1008, 567)] {
        let target: Vec<f32> = (0..w * h * 3).map(|_| rng.random::<f32>()).collect();
        let target = Tensor::<3>::from_data(TensorData::new(target, [h, w, 3]), device);
        let ignore: Vec<bool> = (0..w * h).map(|p| p % w < w / 10).collect();
        let valid = valid_mask_tensor(&ignore, w, h, device);
        let renders: Vec<Tensor<3>> = (0..=reps)
            .map(|_| {
                let x: Vec<f32> = (0..w * h * 3).map(|_| rng.random::<f32>()).collect();
                Tensor::<3>::from_data(TensorData::new(x, [h, w, 3]), &ad).require_grad()
            })
            .collect();
        let call = |render: &Tensor<3>, fast: bool| {
            let valid = Some(valid.clone());
            let loss = if fast {
                photometric_loss_fast(render.clone(), target.clone(), valid, 0.2)
            } else {
                photometric_loss_tensor(render.clone(), target.clone(), valid, 0.2)
            };
            std::hint::black_box(render.grad(&loss.backward()).map(|g| g.into_data()));
            // A read-back's bytes can arrive after `into_data` returns; wait for the device.
            device.sync().expect("the device finishes its work");
        };
        let time = |fast: bool| {
            call(&renders[0], fast);
            let t0 = Instant::now();
            for render in &renders[1..] {
                call(render, fast);
            }
            t0.elapsed().as_secs_f64() * 1e3 / reps as f64
        };
        let (op, tensor) = (time(true), time(false));
        println!("| {w}×{h} | {op:.1} | {tensor:.1} |");
    }
}
