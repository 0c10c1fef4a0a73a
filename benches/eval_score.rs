//! Time to score a SPIn-NeRF-sized test set with the whole protocol: 40 views at 1008×567,
//! PSNR/SSIM/LPIPS (AlexNet) on the full image and inside each view's mask box, FID/KID over the
//! set for full images and box crops. The views are generated (textured images, a render that
//! differs inside a 240×180 box), so only the cost is measured, not the values.
//!
//! Run: `cargo bench --profile dev --bench eval_score` (needs scripts/setup.sh's weights);
//! `EVAL_BENCH_VIEWS=N` for another view count.

use std::time::Instant;

use homer::eval::{EvalConfig, PerceptualModels, ViewPair, score_views};
use homer::image::{Mask, RgbImage};

fn main() {
    let n: usize = std::env::var("EVAL_BENCH_VIEWS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(40);
    let (w, h) = (1008u32, 567u32);
    let mut gts = Vec::new();
    let mut renders = Vec::new();
    let mut masks = Vec::new();
    for i in 0..n {
        let k = i as f32 * 0.37;
        let gt = RgbImage::from_fn(w, h, |x, y| {
            let (xf, yf) = (x as f32, y as f32);
            ::image::Rgb([
                0.5 + 0.4 * (xf * 0.02 + k).sin() * (yf * 0.015).cos(),
                ((x / 24 + y / 24) % 2) as f32 * 0.5 + 0.2,
                (xf + yf) / (w + h) as f32,
            ])
        });
        let (x0, y0) = (300 + (i as u32 * 7) % 200, 150 + (i as u32 * 5) % 150);
        let inside = |x: u32, y: u32| (x0..x0 + 240).contains(&x) && (y0..y0 + 180).contains(&y);
        let mut render = gt.clone();
        for (x, y, p) in render.enumerate_pixels_mut() {
            if inside(x, y) {
                p.0 = [p.0[1] * 0.8, p.0[2], 0.3];
            }
        }
        masks.push(Mask::from_fn(w, h, inside));
        gts.push(gt);
        renders.push(render);
    }
    let t = Instant::now();
    let models =
        PerceptualModels::load(&EvalConfig::default()).expect("loading the metric networks");
    let load = t.elapsed().as_secs_f64();
    if models.lpips.is_none() || models.inception.is_none() {
        eprintln!("weights missing: {:?}", models.absent);
        std::process::exit(1);
    }
    let views: Vec<ViewPair> = (0..n)
        .map(|i| ViewPair {
            name: "view",
            render: &renders[i],
            gt: &gts[i],
            mask: Some(&masks[i]),
        })
        .collect();
    let t = Instant::now();
    let s = score_views(&views, &models, false).expect("scoring");
    let total = t.elapsed().as_secs_f64();
    println!(
        "{n} views at {w}x{h}: loading the networks {load:.1} s; scoring {total:.1} s = PSNR/SSIM {:.1} s + LPIPS {:.1} s (full + box) + FID/KID {:.1} s ({} full images + {} box crops through Inception)",
        s.seconds.psnr_ssim,
        s.seconds.lpips,
        s.seconds.fid,
        2 * n,
        2 * n
    );
    println!(
        "LPIPS + FID: {:.1} s; rayon threads {}",
        s.seconds.lpips + s.seconds.fid,
        rayon::current_num_threads()
    );
}
