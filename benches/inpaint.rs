//! Inpainting speed at SPIn-NeRF's working resolution (1008×567): the built-in PatchMatch
//! inpainter on one view, and the multi-view fill per view.
//! Run: `cargo bench --bench inpaint` (prints seconds per view).

use std::time::Instant;

use homer::image::{Mask, RgbImage};
use homer::inpaint::{Inpainter, PatchMatchInpainter};

fn textured(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let (fx, fy) = (x as f32, y as f32);
        let a = ((fx * 0.11).sin() * (fy * 0.07).cos() + 1.0) * 0.5;
        let b = (((fx + fy) * 0.031).sin() + 1.0) * 0.5;
        let bricks = if (x / 24 + (y / 12) % 2 * 12 / 24) % 2 == 0 {
            0.15
        } else {
            0.0
        };
        image::Rgb([0.3 + 0.4 * a + bricks, 0.3 + 0.3 * b, 0.4 + 0.2 * a * b])
    })
}

fn main() {
    let (w, h) = (1008, 567);
    let img = textured(w, h);
    // An ellipse of about SPIn-NeRF's object size (a tenth of the frame).
    let mask = Mask::from_fn(w, h, |x, y| {
        let (dx, dy) = ((x as f64 - 500.0) / 130.0, (y as f64 - 300.0) / 110.0);
        dx * dx + dy * dy < 1.0
    });
    let inpainter = PatchMatchInpainter::default();
    let runs = 3;
    let start = Instant::now();
    for _ in 0..runs {
        std::hint::black_box(inpainter.inpaint(&img, &mask).expect("inpaint"));
    }
    let per = start.elapsed().as_secs_f64() / runs as f64;
    if let Some(dir) = std::env::var_os("HOMER_BENCH_OUT") {
        let dir = std::path::PathBuf::from(dir);
        let out = inpainter.inpaint(&img, &mask).expect("inpaint");
        homer::image::save_rgb(&out, &dir.join("patchmatch_after.png")).expect("save");
        homer::image::save_mask(&mask, &dir.join("patchmatch_mask.png")).expect("save");
    }
    println!(
        "patchmatch {w}x{h}, hole {} px ({:.1} %): {per:.3} s per view",
        mask.count(),
        100.0 * mask.coverage()
    );
}
