//! Times loading a large binary COLMAP model: 200k points with tracks of 4 and 300 images that
//! hold the matching 2D observations (about 800k), the size of a mid-sized capture. Prints the
//! file sizes and min/median over several repetitions, for the binary and the text encoding.
//!
//! Run: `cargo bench --bench colmap_load`.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use homer::scene::colmap::{ColmapFormat, ColmapImage, ColmapModel, ColmapPoint3D, Point2D};
use homer::scene::{Camera, Pose};
use nalgebra::{Point3, Vector3};

const POINTS: usize = 200_000;
const IMAGES: usize = 300;
const TRACK: usize = 4;
const REPETITIONS: usize = 7;

fn build_model() -> ColmapModel {
    let mut cameras = BTreeMap::new();
    cameras.insert(
        1,
        Camera::pinhole(1, 4032, 3024, 3200.0, 3200.0, 2016.0, 1512.0),
    );
    let mut images: Vec<ColmapImage> = (0..IMAGES)
        .map(|i| {
            let angle = i as f64 / IMAGES as f64 * std::f64::consts::TAU;
            let pose = Pose::look_at(
                Point3::new(4.0 * angle.cos(), -1.0, 4.0 * angle.sin()),
                Point3::origin(),
                Vector3::new(0.0, -1.0, 0.0),
            );
            let (qvec, tvec) = pose.to_colmap_world_to_camera();
            ColmapImage {
                id: i as u32 + 1,
                qvec,
                tvec,
                camera_id: 1,
                name: format!("IMG_{i:05}.JPG"),
                points2d: Vec::new(),
            }
        })
        .collect();
    let mut points = Vec::with_capacity(POINTS);
    for k in 0..POINTS {
        let mut track = Vec::with_capacity(TRACK);
        for t in 0..TRACK {
            let image = (k * 7 + t * 13) % IMAGES;
            let points2d = &mut images[image].points2d;
            track.push((image as u32 + 1, points2d.len() as u32));
            points2d.push(Point2D {
                xy: [(k % 4032) as f64 + 0.5, (k % 3024) as f64 + 0.25],
                point3d_id: k as u64 + 1,
            });
        }
        let f = k as f64;
        points.push(ColmapPoint3D {
            id: k as u64 + 1,
            xyz: [f.sin(), (f * 0.37).cos(), (f * 0.11).sin() * 2.0],
            rgb: [(k % 256) as u8, (k / 256 % 256) as u8, 128],
            error: 0.5 + (k % 100) as f64 / 100.0,
            track,
        });
    }
    ColmapModel {
        cameras,
        images,
        points,
    }
}

fn dir_size(dir: &std::path::Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

fn time_loads(
    dir: &std::path::Path,
    format: ColmapFormat,
    expected: &ColmapModel,
) -> Vec<Duration> {
    let mut times = Vec::with_capacity(REPETITIONS);
    for _ in 0..REPETITIONS {
        let start = Instant::now();
        let model = match ColmapModel::read_dir(dir, format) {
            Ok(model) => model,
            Err(err) => {
                eprintln!("load failed: {err}");
                std::process::exit(1);
            }
        };
        times.push(start.elapsed());
        if model.points.len() != expected.points.len()
            || model.images.len() != expected.images.len()
        {
            eprintln!("loaded model differs from the one written");
            std::process::exit(1);
        }
    }
    times.sort();
    times
}

fn main() {
    let model = build_model();
    let observations: usize = model.images.iter().map(|i| i.points2d.len()).sum();
    let tmp = match tempfile::tempdir() {
        Ok(t) => t,
        Err(err) => {
            eprintln!("cannot create a temporary folder: {err}");
            std::process::exit(1);
        }
    };
    println!(
        "COLMAP model: {} images, {} points (track {TRACK}), {observations} 2D observations",
        model.images.len(),
        model.points.len()
    );
    for (format, name) in [
        (ColmapFormat::Binary, "binary"),
        (ColmapFormat::Text, "text"),
    ] {
        let dir = tmp.path().join(name);
        if let Err(err) = model.write_dir(&dir, format) {
            eprintln!("cannot write the model: {err}");
            std::process::exit(1);
        }
        let times = time_loads(&dir, format, &model);
        println!(
            "{name:>6}: {:.1} MB, load min {:.1} ms, median {:.1} ms ({REPETITIONS} runs)",
            dir_size(&dir) as f64 / 1e6,
            times[0].as_secs_f64() * 1e3,
            times[times.len() / 2].as_secs_f64() * 1e3
        );
    }
}
