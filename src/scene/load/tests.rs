use super::*;
use crate::scene::test_support::{ring_pose, sample_scene};
use crate::scene::{write_colmap_binary, write_colmap_text, write_poses_bounds};

fn write_png(path: &Path, w: u32, h: u32) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    ::image::RgbImage::from_fn(w, h, |x, y| {
        ::image::Rgb([(x * 20) as u8, (y * 20) as u8, 9])
    })
    .save(path)
    .unwrap();
}

/// A scene folder: `n` 8×6 images in `folder`, poses written by `write`, cameras at 16×12.
fn scene_dir(n: usize, folder: &str) -> (tempfile::TempDir, Scene) {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = sample_scene(n);
    scene
        .cameras
        .insert(1, Camera::pinhole(1, 16, 12, 20.0, 21.0, 8.0, 6.0));
    for view in &scene.views {
        write_png(&dir.path().join(folder).join(&view.name), 8, 6);
    }
    (dir, scene)
}

fn assert_poses_match(loaded: &Scene, written: &Scene) {
    assert_eq!(loaded.views.len(), written.views.len());
    for (a, b) in loaded.views.iter().zip(&written.views) {
        assert_eq!(a.name, b.name);
        assert!((a.cam_to_world.rotation - b.cam_to_world.rotation).norm() < 1e-12);
        assert!((a.cam_to_world.translation - b.cam_to_world.translation).norm() < 1e-12);
    }
}

#[test]
fn colmap_text_and_binary_scenes_load_with_scaled_intrinsics() {
    let (dir, scene) = scene_dir(10, "images");
    let sparse = dir.path().join("sparse/0");
    write_colmap_text(&sparse, &scene).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.pose_source, PoseSource::ColmapText);
    assert_poses_match(&loaded, &scene);
    let cam = &loaded.cameras[&1];
    assert_eq!((cam.width, cam.height), (8, 6));
    assert_eq!(
        (cam.fx(), cam.fy(), cam.cx(), cam.cy()),
        (10.0, 10.5, 4.0, 3.0)
    );
    assert_eq!(loaded.points, scene.points);
    assert_eq!(loaded.split_rule(), SplitRule::LlffEvery8);
    assert_eq!(split_counts(&loaded), (8, 2));
    assert_eq!(loaded.load_image(3).unwrap().dimensions(), (8, 6));
    assert!(loaded.load_mask(3).unwrap().is_none());
    assert!(
        loaded
            .load_image(10)
            .unwrap_err()
            .to_string()
            .contains("out of range")
    );

    write_colmap_binary(&sparse, &scene).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.pose_source, PoseSource::ColmapBinary);
    assert_poses_match(&loaded, &scene);
    assert!(loaded.views.iter().all(|v| v.near_far.is_none()));

    // Bounds from a poses_bounds.npy beside the COLMAP model; poses stay COLMAP's.
    let mut shifted = scene.clone();
    for view in &mut shifted.views {
        view.cam_to_world.translation.x += 1.0;
        view.near_far = Some((0.25, 9.5));
    }
    write_poses_bounds(&dir.path().join(POSES_BOUNDS_FILE), &shifted).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.pose_source, PoseSource::ColmapBinary);
    assert_poses_match(&loaded, &scene);
    assert!(loaded.views.iter().all(|v| v.near_far == Some((0.25, 9.5))));
}

#[test]
fn colmap_directly_under_sparse_and_unregistered_images_are_skipped() {
    let (dir, mut scene) = scene_dir(4, "images");
    write_png(&dir.path().join("images/zz_unregistered.png"), 8, 6);
    scene.views.remove(1);
    write_colmap_binary(&dir.path().join("sparse"), &scene).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.views.len(), 3);
    assert!(loaded.view_by_name("zz_unregistered.png").is_none());
}

#[test]
fn colmap_errors_name_the_file_and_problem() {
    let (dir, scene) = scene_dir(3, "images");
    let sparse = dir.path().join("sparse/0");
    write_colmap_text(&sparse, &scene).unwrap();
    let images_txt = sparse.join("images.txt");
    let original = std::fs::read_to_string(&images_txt).unwrap();

    std::fs::write(&images_txt, original.replace("view_001.png", "missing.png")).unwrap();
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(matches!(err, SceneError::MissingImage { ref image, .. } if image == "missing.png"));
    assert!(err.to_string().contains("images.txt"), "{err}");

    let bad_camera: String = original
        .lines()
        .map(|l| {
            if l.ends_with("view_002.png") {
                let mut t: Vec<&str> = l.split(' ').collect();
                t[8] = "7";
                t.join(" ")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&images_txt, bad_camera + "\n").unwrap();
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(
        matches!(err, SceneError::UnknownCamera { camera_id: 7, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("images.txt"), "{err}");

    std::fs::write(&images_txt, &original).unwrap();
    std::fs::write(sparse.join("cameras.txt"), "1 PINHOLE 16 12 20 21 8\n").unwrap();
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            SceneError::ParamCount {
                expected: 4,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("cameras.txt"), "{err}");

    std::fs::write(sparse.join("cameras.txt"), "1 PINHOLE 16 12 20 21 8 abc\n").unwrap();
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(err.to_string().contains("cameras.txt, line 1") && err.to_string().contains("abc"));

    std::fs::write(sparse.join("cameras.txt"), "1 PINHOLE 16 10 20 21 8 6\n").unwrap();
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(matches!(err, SceneError::AspectMismatch { .. }), "{err}");
}

#[test]
fn llff_scene_maps_rows_to_sorted_names_and_scales_hwf() {
    let (dir, mut scene) = scene_dir(9, "images_8");
    // LLFF hwf at the "full" resolution, 8× the images.
    scene
        .cameras
        .insert(1, Camera::pinhole(1, 64, 48, 80.0, 80.0, 32.0, 24.0));
    write_poses_bounds(&dir.path().join(POSES_BOUNDS_FILE), &scene).unwrap();
    // A COLMAP camera with distortion beside it is only cross-checked.
    let mut cameras = BTreeMap::new();
    cameras.insert(
        1,
        Camera {
            id: 1,
            model: CameraModel::SimpleRadial,
            width: 64,
            height: 48,
            params: vec![80.0, 32.0, 24.0, 0.01],
        },
    );
    colmap::binary::write_cameras(&dir.path().join("sparse/0/cameras.bin"), &cameras).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.pose_source, PoseSource::LlffPosesBounds);
    assert_poses_match(&loaded, &scene);
    let cam = &loaded.cameras[&1];
    assert_eq!(cam.model, CameraModel::Pinhole);
    assert_eq!((cam.width, cam.height), (8, 6));
    assert_eq!(
        (cam.fx(), cam.fy(), cam.cx(), cam.cy()),
        (10.0, 10.0, 4.0, 3.0)
    );
    assert_eq!(loaded.views[0].near_far, scene.views[0].near_far);
    assert!(loaded.points.is_empty());

    // One image too many.
    write_png(&dir.path().join("images_8/extra.png"), 8, 6);
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            SceneError::PoseCount {
                poses: 9,
                images: 10,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("poses_bounds.npy"), "{err}");
}

#[test]
fn mixed_sizes_masks_and_folder_choice() {
    let (dir, scene) = scene_dir(3, "images_4");
    write_colmap_text(&dir.path().join("sparse/0"), &scene).unwrap();
    // images/ at another size must be ignored in favour of images_4.
    for view in &scene.views {
        write_png(&dir.path().join("images").join(&view.name), 16, 12);
    }
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.image_dir, dir.path().join("images_4"));
    assert_eq!(loaded.cameras[&1].width, 8);
    let full = Scene::load(dir.path(), &LoadOptions::with_image_folder("images")).unwrap();
    assert_eq!((full.cameras[&1].fx(), full.cameras[&1].width), (20.0, 16));
    let err = Scene::load(dir.path(), &LoadOptions::with_image_folder("images_2")).unwrap_err();
    assert!(err.to_string().contains("images_2"), "{err}");

    // A mask beside one image, another of the wrong size.
    let label = dir.path().join("images_4/label");
    let mask = crate::image::Mask::from_fn(8, 6, |x, _| x < 3);
    crate::image::save_mask(&mask, &label.join("view_000.png")).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.views[0].mask_path, Some(label.join("view_000.png")));
    assert_eq!(loaded.load_mask(0).unwrap(), Some(mask));
    assert_eq!(loaded.summary().views_with_masks, 1);
    write_png(&label.join("view_001.png"), 4, 3);
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            SceneError::Image(crate::image::ImageIoError::MaskSize { .. })
        ),
        "{err}"
    );
    assert!(err.to_string().contains("view_001.png"), "{err}");
    std::fs::remove_file(label.join("view_001.png")).unwrap();

    write_png(&dir.path().join("images_4/view_002.png"), 8, 7);
    let err = Scene::load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(matches!(err, SceneError::MixedImageSizes { .. }), "{err}");
    assert!(err.to_string().contains("view_002.png"), "{err}");
}

#[test]
fn nerfstudio_scene_loads_in_opencv_convention() {
    let dir = tempfile::tempdir().unwrap();
    let mut frames = Vec::new();
    let mut expected = Vec::new();
    for i in (0..4).rev() {
        let name = format!("frame_{i:05}.png");
        write_png(&dir.path().join("images").join(&name), 8, 6);
        let pose = ring_pose(i, 4);
        // OpenCV → OpenGL: negate the y and z axes.
        let r = pose.rotation;
        let t = pose.translation;
        let row = |k: usize| [r[(k, 0)], -r[(k, 1)], -r[(k, 2)], t[k]];
        frames.push(serde_json::json!({
            "file_path": format!("images/{name}"),
            "transform_matrix": [row(0), row(1), row(2), [0.0, 0.0, 0.0, 1.0]],
        }));
        expected.push((name, pose));
    }
    let json = serde_json::json!({
        "fl_x": 20.0, "fl_y": 20.0, "cx": 8.0, "cy": 6.0, "w": 16, "h": 12, "frames": frames,
    });
    std::fs::write(dir.path().join(TRANSFORMS_FILE), json.to_string()).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.pose_source, PoseSource::Nerfstudio);
    assert_eq!(loaded.image_dir, dir.path().join("images"));
    expected.sort_by(|a, b| a.0.cmp(&b.0));
    for (view, (name, pose)) in loaded.views.iter().zip(&expected) {
        assert_eq!(&view.name, name);
        assert!((view.cam_to_world.rotation - pose.rotation).norm() < 1e-12);
    }
    assert_eq!(loaded.cameras.len(), 1);
    assert_eq!(loaded.cameras[&1].fx(), 10.0);

    // A downscaled folder named by the caller replaces each frame's folder.
    for (name, _) in &expected {
        write_png(&dir.path().join("images_2").join(name), 4, 3);
    }
    let small = Scene::load(dir.path(), &LoadOptions::with_image_folder("images_2")).unwrap();
    assert_eq!(small.image_dir, dir.path().join("images_2"));
    assert_eq!((small.cameras[&1].fx(), small.cameras[&1].width), (5.0, 4));
}

#[test]
fn a_folder_without_poses_is_a_clear_error() {
    let (dir, _) = scene_dir(2, "images");
    let err = Scene::load(dir.path(), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no poses") && err.contains("poses_bounds.npy"),
        "{err}"
    );
    let err = Scene::load(&dir.path().join("nope"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("nope") && err.contains("does not exist"),
        "{err}"
    );
}

#[test]
fn exif_orientation_is_applied_before_sizing_and_noted() {
    // Phone photographs stored 6×8 with orientation 6 are 8×6 upright, the cameras' aspect.
    let dir = tempfile::tempdir().unwrap();
    let mut scene = sample_scene(3);
    scene
        .cameras
        .insert(1, Camera::pinhole(1, 16, 12, 20.0, 21.0, 8.0, 6.0));
    for view in &mut scene.views {
        view.name = view.name.replace(".png", ".jpg");
        let stored = ::image::RgbImage::from_pixel(6, 8, ::image::Rgb([200, 100, 50]));
        let path = dir.path().join("images").join(&view.name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(
            &path,
            crate::image::test_files::jpeg_with_orientation(&stored, 6),
        )
        .unwrap();
    }
    write_colmap_text(&dir.path().join("sparse/0"), &scene).unwrap();
    let loaded = Scene::load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(
        (loaded.cameras[&1].width, loaded.cameras[&1].height),
        (8, 6)
    );
    assert_eq!(loaded.load_image(0).unwrap().dimensions(), (8, 6));
    assert_eq!(loaded.notes.oriented.len(), 3);
    assert_eq!(loaded.notes.oriented[0].1, "rotated 90° clockwise");
    let text = loaded.summary().to_string();
    assert!(
        text.contains("orientation  3 views turned upright by their EXIF orientation"),
        "{text}"
    );
}
