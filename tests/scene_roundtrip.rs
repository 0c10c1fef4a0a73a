//! Round trips through the public scene API: a scene written as COLMAP text, COLMAP binary and
//! LLFF, each loaded back from a folder the test generates, must give the same views, poses and
//! (pinhole) intrinsics.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use homer::scene::{
    Camera, LoadOptions, Pose, PoseSource, Scene, Split, View, write_colmap_binary,
    write_colmap_text, write_poses_bounds, write_split_file,
};
use nalgebra::{Point3, Vector3};

fn generated_scene(root: &Path, n: usize) -> Scene {
    let mut cameras = BTreeMap::new();
    cameras.insert(1, Camera::pinhole(1, 40, 30, 35.0, 35.0, 20.0, 15.0));
    let image_dir = root.join("images");
    std::fs::create_dir_all(&image_dir).unwrap();
    let views = (0..n)
        .map(|i| {
            let name = format!("{i:04}.png");
            image::RgbImage::from_pixel(40, 30, image::Rgb([i as u8, 0, 0]))
                .save(image_dir.join(&name))
                .unwrap();
            let angle = i as f64 * 0.3;
            View {
                image_path: image_dir.join(&name),
                name,
                camera_id: 1,
                cam_to_world: Pose::look_at(
                    Point3::new(angle.cos() * 2.0, 0.2, angle.sin() * 2.0),
                    Point3::origin(),
                    Vector3::new(0.0, -1.0, 0.0),
                ),
                mask_path: None,
                test_mask_path: None,
                split: if i < 2 { Split::Test } else { Split::Train },
                near_far: Some((0.5, 5.0)),
            }
        })
        .collect();
    Scene {
        root: root.to_path_buf(),
        image_dir,
        pose_source: PoseSource::InMemory,
        cameras,
        views,
        points: Vec::new(),
        notes: Default::default(),
    }
}

fn check_same(loaded: &Scene, written: &Scene) {
    assert_eq!(loaded.views.len(), written.views.len());
    for (a, b) in loaded.views.iter().zip(&written.views) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.split, b.split, "{}", a.name);
        assert!((a.cam_to_world.rotation - b.cam_to_world.rotation).norm() < 1e-12);
        assert!((a.cam_to_world.translation - b.cam_to_world.translation).norm() < 1e-12);
        let (ca, cb) = (loaded.camera(a), written.camera(b));
        assert_eq!(ca.k_matrix(), cb.k_matrix());
    }
}

#[test]
fn colmap_and_llff_folders_load_back() {
    for writer in ["text", "binary", "llff"] {
        let dir = tempfile::tempdir().unwrap();
        let scene = generated_scene(dir.path(), 6);
        write_split_file(
            &dir.path().join("split.json"),
            scene.views.iter().map(|v| (v.name.as_str(), v.split)),
        )
        .unwrap();
        let expected_source = match writer {
            "text" => {
                write_colmap_text(&dir.path().join("sparse/0"), &scene).unwrap();
                PoseSource::ColmapText
            }
            "binary" => {
                write_colmap_binary(&dir.path().join("sparse/0"), &scene).unwrap();
                PoseSource::ColmapBinary
            }
            _ => {
                write_poses_bounds(&dir.path().join("poses_bounds.npy"), &scene).unwrap();
                PoseSource::LlffPosesBounds
            }
        };
        let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
        assert_eq!(loaded.pose_source, expected_source, "{writer}");
        check_same(&loaded, &scene);
        let paths: Vec<PathBuf> = loaded.views.iter().map(|v| v.image_path.clone()).collect();
        assert!(paths.iter().all(|p| p.is_file()));
    }
}

/// A SPIn-NeRF-shaped folder: `images_4/` with `label/` masks for the training views and a
/// `test_label/` folder, LLFF poses with hwf at 4× the image size.
#[test]
fn spinnerf_layout_splits_first_forty_and_finds_masks() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = generated_scene(dir.path(), 48);
    scene
        .cameras
        .insert(1, Camera::pinhole(1, 160, 120, 140.0, 140.0, 80.0, 60.0));
    write_poses_bounds(&dir.path().join("poses_bounds.npy"), &scene).unwrap();
    let images_4 = dir.path().join("images_4");
    std::fs::rename(dir.path().join("images"), &images_4).unwrap();
    std::fs::create_dir_all(images_4.join("test_label")).unwrap();
    for view in &scene.views[40..] {
        let mask = homer::image::Mask::from_fn(40, 30, |x, y| x + y < 20);
        homer::image::save_mask(&mask, &images_4.join("label").join(&view.name)).unwrap();
    }
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.image_dir, images_4);
    assert_eq!(loaded.test_views().count(), 40);
    assert!(loaded.views[..40].iter().all(|v| v.split == Split::Test));
    assert!(
        loaded.views[40..]
            .iter()
            .all(|v| v.split == Split::Train && v.mask_path.is_some())
    );
    let cam = loaded.camera(&loaded.views[0]);
    assert_eq!((cam.width, cam.fx(), cam.cx()), (40, 35.0, 20.0));
    let mask = loaded.load_mask(45).unwrap().unwrap();
    assert_eq!(
        mask.count(),
        (0..40u32)
            .map(|x| 20u32.saturating_sub(x) as usize)
            .sum::<usize>()
    );
    assert!(loaded.load_mask(0).unwrap().is_none());
    assert_eq!(loaded.test_label_path(0).unwrap(), None);
    let test_label = images_4.join("test_label").join(&loaded.views[0].name);
    std::fs::copy(
        images_4.join("label").join(&loaded.views[45].name),
        &test_label,
    )
    .unwrap();
    // Test masks are paired when the scene is loaded.
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.test_label_path(0).unwrap(), Some(test_label));
}
