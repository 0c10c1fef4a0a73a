//! How close homer's own points come to a scene's COLMAP points (issue 14): triangulates the
//! scene's training views with a few settings of `[points]` and, in four training views, compares
//! each point's depth with that of the COLMAP point projecting nearest to it (within 2 px).
//! Prints the point count, the share with a COLMAP neighbour, and the median and 90th
//! percentile of the relative depth difference, per setting.
//!
//! Run: `cargo bench --profile dev --bench points_accuracy` (fern at images_8 by default;
//! `POINTS_SCENE=DIR POINTS_IMAGES=FOLDER` for another scene with points).

use std::time::Instant;

use homer::config::Config;
use homer::models::onnx::SessionOptions;
use homer::points::{PointsConfig, PosedImage, triangulate_views};
use homer::scene::{LoadOptions, Scene};
use homer::train::scene_input;
use nalgebra::Point3;

const NEIGHBOUR_PX: f64 = 2.0;

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Pixel and depth of `p` in a training view, when it lands inside the image in front.
fn project(view: &homer::train::TrainView, p: [f32; 3]) -> Option<([f64; 2], f64)> {
    let c = view
        .cam_to_world
        .world_to_camera(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
    let (u, v) = view.camera.project_pinhole(&c)?;
    let (w, h) = (view.camera.width as f64, view.camera.height as f64);
    (u >= 0.0 && v >= 0.0 && u < w && v < h).then_some(([u, v], c.z))
}

fn main() -> anyhow::Result<()> {
    let root = std::env::var("POINTS_SCENE").unwrap_or_else(|_| "../shared/data/llff_fern".into());
    let images = std::env::var("POINTS_IMAGES").unwrap_or_else(|_| "images_8".into());
    let scene = Scene::load(
        std::path::Path::new(&root),
        &LoadOptions {
            image_folder: Some(images),
        },
    )?;
    let input = scene_input::train_input(&scene, Default::default())?;
    anyhow::ensure!(
        !input.points.is_empty(),
        "{root} has no sparse points to compare with"
    );
    let config = Config::default();
    let session = SessionOptions {
        library: config.homm.onnx_library.clone(),
        threads: 0,
    };
    let views: Vec<PosedImage> = input.views.iter().map(PosedImage::from).collect();
    let probe_views: Vec<usize> = (0..4).map(|k| k * (views.len() - 1) / 3).collect();
    // The COLMAP points' pixels and depths in each probe view.
    let reference: Vec<Vec<([f64; 2], f64)>> = probe_views
        .iter()
        .map(|&v| {
            input
                .points
                .iter()
                .filter_map(|(p, _)| project(&input.views[v], *p))
                .collect()
        })
        .collect();
    println!(
        "{root}: {} training views, {} COLMAP points; depths compared in views {probe_views:?}",
        views.len(),
        input.points.len()
    );
    let base = config.points.clone();
    let settings: Vec<(&str, PointsConfig)> = vec![
        (
            "matcher keypoints",
            PointsConfig {
                refine_search_px: 0.0,
                ..base.clone()
            },
        ),
        (
            "refined, all kept",
            PointsConfig {
                refine_drop_unconfirmed: false,
                ..base.clone()
            },
        ),
        ("refined (default)", base.clone()),
    ];
    println!(
        "{:24} {:>7} {:>7} {:>8} {:>9} {:>9} {:>7} {:>6}",
        "setting", "points", "track", "reproj", "near 2px", "median %", "p90 %", "s"
    );
    for (name, cfg) in settings {
        let built = homer::pipeline::models::build_points_matcher(&cfg, &config.homm, &session)?;
        let started = Instant::now();
        let out = triangulate_views(&views, built.matcher.as_ref(), &cfg, false)?;
        let seconds = started.elapsed().as_secs_f64();
        let mut rel = Vec::new();
        let mut seen = 0usize;
        for (k, &v) in probe_views.iter().enumerate() {
            for (p, _) in &out.points {
                let Some((px, depth)) = project(&input.views[v], *p) else {
                    continue;
                };
                seen += 1;
                let nearest = reference[k]
                    .iter()
                    .map(|(q, d)| ((q[0] - px[0]).powi(2) + (q[1] - px[1]).powi(2), *d))
                    .filter(|(d2, _)| *d2 <= NEIGHBOUR_PX * NEIGHBOUR_PX)
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some((_, d)) = nearest {
                    rel.push((depth - d).abs() / d);
                }
            }
        }
        let s = &out.stats;
        println!(
            "{name:24} {:>7} {:>7.2} {:>8.3} {:>8.1}% {:>9.2} {:>7.2} {:>6.1}   ({} moved by {:.2} px on average, {} unconfirmed, {} untestable)",
            s.points,
            s.mean_track_length,
            s.mean_reprojection_px,
            100.0 * rel.len() as f64 / seen.max(1) as f64,
            100.0 * percentile(rel.clone(), 0.5),
            100.0 * percentile(rel, 0.9),
            seconds,
            s.refined_observations,
            s.mean_refine_shift_px,
            s.unconfirmed_observations,
            s.untestable_observations,
        );
    }
    Ok(())
}
