//! Inpainting speed and quality. Prints: the built-in PatchMatch inpainter on one view at
//! SPIn-NeRF's working resolution (1008×567); then, per fill mode (per-view, warping
//! propagation, propagation + background from views), PSNR inside the mask against the exact
//! ground truth and seconds per view, on the planar scene (exact homographies) at 1008×567 and
//! 320×240, and on a generated 3D scene with HoMM's estimated masks and homographies.
//! Run: `cargo bench --profile dev --bench inpaint` (or `scripts/eval_inpaint.sh`).

use std::time::Instant;

use homer::image::{Mask, RgbImage};
use homer::inpaint::modes::{format_scores, score_modes};
use homer::inpaint::{InpaintConfig, Inpainter, PatchMatchInpainter, ViewSet};
use homer::synth::planar::{PlanarParams, planar_scene};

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

    let config = InpaintConfig::default();
    for (w, h, views) in [(1008, 567, 8), (320, 240, 12)] {
        let scene = planar_scene(&PlanarParams {
            width: w,
            height: h,
            views,
            ..Default::default()
        });
        let objects: Vec<Vec<Mask>> = scene.masks.iter().map(|m| vec![m.clone()]).collect();
        let set = ViewSet {
            images: &scene.images,
            view_names: &scene.view_names,
            source_index: views / 2,
            object_masks: &objects,
            union_masks: &scene.masks,
            pair_homographies: &scene.pair_homographies,
            geometry: None,
        };
        let scores = score_modes(&set, &scene.truth, &inpainter, &config).expect("score");
        let coverage = scene.masks.iter().map(|m| m.coverage()).sum::<f64>() / views as f64;
        println!(
            "{}",
            format_scores(
                &format!(
                    "planar scene {w}x{h}, {views} views, mask {:.1} % of the frame, exact homographies",
                    100.0 * coverage
                ),
                &scores
            )
        );
    }
    generated_scene(&inpainter, &config);
}

/// A generated 3D scene (ground, wall, one object) through the whole removal: HoMM masks and
/// homographies from the built-in matcher and segmenter, then each fill mode.
fn generated_scene(inpainter: &PatchMatchInpainter, config: &InpaintConfig) {
    use homer::homm::{HommConfig, ObjectPrompt, Prompts, propagate_masks};
    use homer::scene::Split;
    let synth = homer::synth::generate(&homer::synth::SynthConfig {
        views: 16,
        test_views: 0,
        objects: 1,
        seed: 3,
        ..Default::default()
    })
    .expect("generate");
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let source = train.len() / 2;
    let mask = &train[source].union_mask;
    let b = mask.bounding_box().expect("object visible");
    let (cx, cy) = mask.centroid().expect("object visible");
    let prompts = Prompts {
        view: train[source].name.clone(),
        objects: vec![ObjectPrompt {
            bbox: Some([
                b.x0 as f64,
                b.y0 as f64,
                b.x1 as f64 + 1.0,
                b.y1 as f64 + 1.0,
            ]),
            polygon: Vec::new(),
            points: vec![[cx + 0.5, cy + 0.5]],
        }],
        keep_points: Vec::new(),
    };
    let images: Vec<_> = train.iter().map(|v| v.image.clone()).collect();
    let truth: Vec<_> = train.iter().map(|v| v.ground_truth.clone()).collect();
    let names: Vec<_> = train.iter().map(|v| v.name.clone()).collect();
    let masks = propagate_masks(
        &images,
        &names,
        &prompts,
        &homer::models::matcher_builtin::BuiltinMatcher::default(),
        &homer::models::segment_builtin::BuiltinSegmenter::default(),
        &HommConfig::default(),
    )
    .expect("propagate");
    let scores = score_modes(
        &homer::inpaint::view_set(&images, &masks, None),
        &truth,
        inpainter,
        config,
    )
    .expect("score");
    let (w, h) = images[0].dimensions();
    if let Some(dir) = std::env::var_os("HOMER_BENCH_OUT") {
        // Before/after of one view beside the source, for the README.
        let fill = homer::inpaint::fill_views(
            &homer::inpaint::view_set(&images, &masks, None),
            inpainter,
            config,
        )
        .expect("fill");
        let v = source + 1;
        let side = RgbImage::from_fn(2 * w, h, |x, y| {
            if x < w {
                *images[v].get_pixel(x, y)
            } else {
                *fill.images[v].get_pixel(x - w, y)
            }
        });
        let path = std::path::Path::new(&dir).join("inpaint_before_after.png");
        homer::image::save_rgb(&side, &path).expect("save");
        println!("wrote {}", path.display());
    }
    println!(
        "{}",
        format_scores(
            &format!(
                "generated 3D scene {w}x{h}, {} views, HoMM masks and homographies",
                images.len()
            ),
            &scores
        )
    );
}
