//! NeRF training-step cost against rays per batch, through `train_nerf` itself (sampling,
//! proposal fields, field, losses, burn autodiff with the hash op's backward, Adam), with the
//! forward, backward and optimiser timed apart, for the default (nerfacto) and fast presets.
//! Steps 1–10 always update the proposal fields (nerfacto's rule), so these are the dearer
//! steps; later steps skip the proposals' backward on most steps. The last columns time the
//! main hash grid's forward and backward kernels alone for that batch's field samples.
//!
//! Run: `cargo bench --profile dev --bench nerf_step` (`NERF_BENCH_QUICK=1`: fast preset only;
//! `NERF_BENCH_DEVICE=gpu` with `--features gpu`: the whole step on a wgpu adapter; the kernel
//! columns stay the CPU kernels').

use std::time::Instant;

use homer::compute::{DeviceRequest, select};
use homer::field::nerf::NerfConfig;
use homer::field::nerf::hash::{self, GridLayout, GridSpec};
use homer::image::RgbImage;
use homer::scene::{Camera, Pose};
use homer::train::nerf::train_nerf;
use homer::train::{TrainInput, TrainOptions, TrainView};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};

fn input() -> TrainInput {
    let camera = Camera::pinhole(1, 160, 120, 150.0, 150.0, 80.0, 60.0);
    let views = (0..8)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 8.0;
            let eye = Point3::new(4.0 * a.cos(), -1.0, 4.0 * a.sin());
            let mut image = RgbImage::new(160, 120);
            for (x, y, p) in image.enumerate_pixels_mut() {
                *p = ::image::Rgb([x as f32 / 160.0, y as f32 / 120.0, 0.5]);
            }
            TrainView {
                name: format!("v{i}.png"),
                image,
                camera: camera.clone(),
                cam_to_world: Pose::look_at(eye, Point3::origin(), Vector3::new(0.0, -1.0, 0.0)),
                ignore: None,
                filled: None,
                near_far: None,
            }
        })
        .collect();
    TrainInput {
        views,
        points: Vec::new(),
    }
}

fn fast() -> NerfConfig {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml"))
        .expect("configs/fast.toml");
    let mut value: toml::Value = toml::from_str(&text).expect("fast.toml parses");
    let nerf = value
        .as_table_mut()
        .and_then(|t| t.remove("nerf"))
        .expect("[nerf] in fast.toml");
    let mut cfg = toml::Value::try_from(NerfConfig::default()).unwrap();
    if let (Some(c), Some(n)) = (cfg.as_table_mut(), nerf.as_table()) {
        for (k, v) in n {
            c.insert(k.clone(), v.clone());
        }
    }
    cfg.try_into().expect("valid nerf config")
}

fn main() {
    // As the binary does (src/memory.rs).
    homer::memory::keep_large_buffers();
    let quick = std::env::var_os("NERF_BENCH_QUICK").is_some();
    let input = input();
    let request = match std::env::var("NERF_BENCH_DEVICE").as_deref() {
        Ok("gpu") => DeviceRequest::Gpu,
        Ok("auto") => DeviceRequest::Auto,
        _ => DeviceRequest::Cpu,
    };
    let device = select(request).expect("the requested device");
    println!("device: {}", device.description);
    let opts = TrainOptions {
        device,
        ..Default::default()
    };
    let presets: Vec<(&str, NerfConfig)> = if quick {
        vec![("fast", fast())]
    } else {
        vec![("fast", fast()), ("default", NerfConfig::default())]
    };
    println!("preset   rays  s/step  forward  backward  Adam | hash fwd  hash bwd (field samples)");
    for (name, base) in presets {
        let layout = GridLayout::new(&GridSpec {
            levels: base.levels,
            features: base.features_per_level,
            log2_table: base.log2_table,
            base_res: base.base_res,
            max_res: base.max_res,
        })
        .unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
        let table = hash::init_table(&layout, &mut rng);
        for rays in [512usize, 1024, 2048, 4096] {
            let cfg = NerfConfig {
                steps: 6,
                rays_per_batch: rays,
                checkpoint_every: 0,
                ..base.clone()
            };
            let t = train_nerf(&input, &cfg, &opts).expect("training runs");
            let n = rays * cfg.field_samples;
            let pos: Vec<f32> = (0..n * 3).map(|_| rng.random_range(0.3..0.7)).collect();
            let t0 = Instant::now();
            let out = hash::forward(&layout, &table, &pos);
            let t1 = Instant::now();
            let _ = hash::backward(&layout, &pos, &out);
            let t2 = Instant::now();
            let st = &t.step_times;
            println!(
                "{name:8} {rays:5}  {:.3}   {:.3}    {:.3}     {:.3} | {:.3}     {:.3}",
                t.seconds / 6.0,
                st.sample_and_forward,
                st.backward,
                st.optimizer,
                (t1 - t0).as_secs_f64(),
                (t2 - t1).as_secs_f64()
            );
        }
    }
}
