//! Small hand-built models and scenes shared by the scene module's unit tests.

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{Point3, Vector3};

use super::colmap::{ColmapImage, ColmapModel, ColmapPoint3D, INVALID_POINT3D_ID, Point2D};
use super::{Camera, CameraModel, Pose, PoseSource, Scene, ScenePoint, Split, View};

/// A camera of every COLMAP model, with distinct, non-round parameters.
pub fn every_model_cameras() -> BTreeMap<u32, Camera> {
    CameraModel::ALL
        .iter()
        .zip(1u32..)
        .map(|(&model, id)| {
            let params = (0..model.num_params())
                .map(|i| 100.0 + id as f64 * 1.25 + i as f64 * 0.1 + 1.0 / 3.0)
                .collect();
            let camera = Camera {
                id,
                model,
                width: 640 + id,
                height: 480,
                params,
            };
            (id, camera)
        })
        .collect()
}

pub fn ring_pose(i: usize, n: usize) -> Pose {
    let angle = i as f64 / n as f64 * std::f64::consts::TAU;
    Pose::look_at(
        Point3::new(3.0 * angle.cos(), -0.5, 3.0 * angle.sin()),
        Point3::origin(),
        Vector3::new(0.0, -1.0, 0.0),
    )
}

/// A model with every camera model, observations (some without 3D points) and tracks.
pub fn sample_model() -> ColmapModel {
    let cameras = every_model_cameras();
    let images = (0..5u32)
        .map(|i| {
            let (qvec, tvec) = ring_pose(i as usize, 5).to_colmap_world_to_camera();
            ColmapImage {
                id: i + 1,
                qvec,
                tvec,
                camera_id: i % cameras.len() as u32 + 1,
                name: format!("img_{i:03}.png"),
                points2d: (0..i * 2)
                    .map(|k| Point2D {
                        xy: [k as f64 * 1.5 + 0.25, i as f64 + 0.125],
                        point3d_id: if k % 3 == 0 {
                            INVALID_POINT3D_ID
                        } else {
                            u64::from(k)
                        },
                    })
                    .collect(),
            }
        })
        .collect();
    let points = (0..7u64)
        .map(|k| ColmapPoint3D {
            id: k + 1,
            xyz: [k as f64 * 0.1, -0.2 - k as f64 / 7.0, 1e-3 * k as f64],
            rgb: [k as u8 * 30, 255 - k as u8, 7],
            error: 0.5 + k as f64 / 9.0,
            track: (0..k as u32 % 4).map(|t| (t + 1, t * 2)).collect(),
        })
        .collect();
    ColmapModel {
        cameras,
        images,
        points,
    }
}

/// A pinhole scene of `n` views on a ring, one camera, a few points.
pub fn sample_scene(n: usize) -> Scene {
    let mut cameras = BTreeMap::new();
    cameras.insert(1, Camera::pinhole(1, 64, 48, 60.0, 61.0, 32.0, 24.0));
    let views = (0..n)
        .map(|i| View {
            name: format!("view_{i:03}.png"),
            image_path: PathBuf::from(format!("images/view_{i:03}.png")),
            camera_id: 1,
            cam_to_world: ring_pose(i, n),
            mask_path: None,
            test_mask_path: None,
            split: if i % 8 == 0 {
                Split::Test
            } else {
                Split::Train
            },
            near_far: (i % 2 == 0).then_some((0.5, 7.0 + i as f64)),
        })
        .collect();
    let points = (0..10u64)
        .map(|k| ScenePoint {
            id: k + 1,
            xyz: Point3::new(k as f64 * 0.05 - 0.2, 0.1, -0.1),
            rgb: [10, 20, k as u8],
            error: 0.25,
        })
        .collect();
    Scene {
        root: PathBuf::from("."),
        image_dir: PathBuf::from("images"),
        pose_source: PoseSource::InMemory,
        cameras,
        views,
        points,
        notes: Default::default(),
    }
}
