//! Time per 1008×567 view (SPIn-NeRF's working size) of the learned models and the built-ins
//! they replace: SAM's encoder (once per view) and one decoder call, the built-in segmenter's
//! preparation and one prompt, MI-GAN in `crop` and `whole` mode and PatchMatch, on a textured
//! image with an ellipse of about SPIn-NeRF's object size (a tenth of the frame). Each figure is
//! the mean of `RUNS` runs after one warm-up. Needs scripts/fetch_models.sh for the learned ones.
//! Run: `cargo bench --profile dev --bench learned`.

use std::time::Instant;

use homer::image::{Mask, RgbImage};
use homer::inpaint::{Inpainter, MiganConfig, MiganInpainter, MiganMode, PatchMatchInpainter};
use homer::models::onnx::SessionOptions;
use homer::models::sam::{SamConfig, SamSegmenter};
use homer::models::segment_builtin::BuiltinSegmenter;
use homer::models::segmenter::{SegmentPrompt, Segmenter};

const RUNS: usize = 3;

fn time<T>(label: &str, mut f: impl FnMut() -> T) {
    std::hint::black_box(f());
    let start = Instant::now();
    for _ in 0..RUNS {
        std::hint::black_box(f());
    }
    println!(
        "{label:<44} {:>8.3} s",
        start.elapsed().as_secs_f64() / RUNS as f64
    );
}

fn main() {
    let (w, h) = (1008u32, 567u32);
    let mask = Mask::from_fn(w, h, |x, y| {
        let (dx, dy) = ((x as f64 - 500.0) / 130.0, (y as f64 - 300.0) / 110.0);
        dx * dx + dy * dy < 1.0
    });
    let img = RgbImage::from_fn(w, h, |x, y| {
        if mask.get(x as i64, y as i64) {
            return image::Rgb([0.8, 0.25, 0.2]);
        }
        let (fx, fy) = (x as f32, y as f32);
        let a = ((fx * 0.11).sin() * (fy * 0.07).cos() + 1.0) * 0.5;
        let b = (((fx + fy) * 0.031).sin() + 1.0) * 0.5;
        image::Rgb([0.3 + 0.4 * a, 0.3 + 0.3 * b, 0.4 + 0.2 * a * b])
    });
    let b = mask.bounding_box().expect("non-empty");
    let prompt = SegmentPrompt {
        positive: vec![[500.5, 300.5]],
        bbox: Some([
            b.x0 as f32,
            b.y0 as f32,
            b.x1 as f32 + 1.0,
            b.y1 as f32 + 1.0,
        ]),
        ..Default::default()
    };
    println!(
        "{w}×{h}, hole {:.1} % of the view, mean of {RUNS} runs",
        100.0 * mask.coverage()
    );
    let session = SessionOptions::default();

    let builtin = BuiltinSegmenter::default();
    time("builtin segmenter: prepare", || {
        builtin.prepare(&img).map(|_| ())
    });
    let prepared = builtin.prepare(&img).expect("prepare");
    time("builtin segmenter: one prompt", || {
        prepared.segment(&prompt)
    });
    drop(prepared);

    match SamSegmenter::open(&SamConfig::default(), &session) {
        Ok(sam) => {
            time("sam: encoder (prepare)", || sam.embed(&img));
            let prepared = sam.prepare(&img).expect("prepare");
            time("sam: decoder (one prompt)", || prepared.segment(&prompt));
            let m = prepared.segment(&prompt).expect("segment");
            println!("sam: IoU of the box + point prompt {:.3}", m.iou(&mask));
        }
        Err(e) => println!("sam not run: {e}"),
    }

    let pm = PatchMatchInpainter::default();
    time("patchmatch", || pm.inpaint(&img, &mask));
    for mode in [MiganMode::Crop, MiganMode::Whole] {
        let config = MiganConfig {
            mode,
            ..Default::default()
        };
        match MiganInpainter::load(&config, &session) {
            Ok(m) => time(&format!("migan ({mode:?})"), || m.inpaint(&img, &mask)),
            Err(e) => println!("migan not run: {e}"),
        }
    }
}
