//! The SPIn-NeRF dataset's layout as it ships, scaled down: views named like `20220819_104221.png`
//! in `images_4/` (the first 40 by name are the object-free test views), training masks named like
//! the views in `images_4/label/`, test masks `images_4/test_label/out_00001.png` … in the order of
//! the sorted test views, a few rows taller than the views (SPIn-NeRF: 1008×576 for 1008×567; here
//! 126×71 for 126×70, 1.4 %). `homer info`, `homer eval --masks` and `homer train` must pair and
//! resize them without preparation; a mask more than 2 % off and a count that does not match are
//! clear errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use homer::image::{Mask, RgbImage, save_mask, save_rgb};
use homer::scene::{Camera, LoadOptions, Pose, PoseSource, Scene, Split, View, write_poses_bounds};
use nalgebra::{Point3, Vector3};

const W: u32 = 126;
const H: u32 = 70;
const MASK_H: u32 = 71;
const TEST: usize = 40;
const TRAIN: usize = 4;

fn homer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(args)
        .output()
        .expect("run homer")
}

fn stdout_of(args: &[&str]) -> String {
    let out = homer(args);
    assert!(
        out.status.success(),
        "homer {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr_of_failure(args: &[&str]) -> String {
    let out = homer(args);
    assert!(!out.status.success(), "homer {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Test mask `k` (0-based, in sorted test-view order) marks a box whose left edge is at 2k, so a
/// test can tell which file went to which view; its last row is only in the taller file.
fn test_mask(k: usize) -> Mask {
    let x0 = 2 * k as u32;
    Mask::from_fn(W, MASK_H, |x, y| {
        (x0..x0 + 6).contains(&x) && (20..40).contains(&y)
    })
}

fn view_name(i: usize) -> String {
    format!("20220819_1042{i:02}.png")
}

/// Writes the scene and returns its root.
fn write_scene(root: &Path) -> PathBuf {
    let images = root.join("images_4");
    let camera = Camera::pinhole(
        1,
        W,
        H,
        100.0,
        100.0,
        f64::from(W) / 2.0,
        f64::from(H) / 2.0,
    );
    let views: Vec<View> = (0..TEST + TRAIN)
        .map(|i| {
            let name = view_name(i);
            let img = RgbImage::from_fn(W, H, |x, y| {
                image::Rgb([x as f32 / W as f32, y as f32 / H as f32, i as f32 / 50.0])
            });
            save_rgb(&img, &images.join(&name)).unwrap();
            let a = i as f64 * 0.02;
            View {
                name,
                image_path: PathBuf::new(),
                camera_id: 1,
                cam_to_world: Pose::look_at(
                    Point3::new(3.0 * a.sin(), 0.0, -3.0 * a.cos()),
                    Point3::origin(),
                    Vector3::new(0.0, -1.0, 0.0),
                ),
                mask_path: None,
                test_mask_path: None,
                split: Split::Train,
                near_far: Some((0.5, 8.0)),
            }
        })
        .collect();
    for (k, v) in views[TEST..].iter().enumerate() {
        let m = Mask::from_fn(W, H, |x, y| x < 10 + k as u32 && y < 10);
        save_mask(&m, &images.join("label").join(&v.name)).unwrap();
    }
    for k in 0..TEST {
        save_mask(
            &test_mask(k),
            &images
                .join("test_label")
                .join(format!("out_{:05}.png", k + 1)),
        )
        .unwrap();
    }
    let scene = Scene {
        root: root.to_path_buf(),
        image_dir: images,
        pose_source: PoseSource::InMemory,
        cameras: [(1, camera)].into_iter().collect(),
        views,
        points: Vec::new(),
        notes: Default::default(),
    };
    write_poses_bounds(&root.join("poses_bounds.npy"), &scene).unwrap();
    root.to_path_buf()
}

#[test]
fn spinnerf_test_masks_pair_by_order_and_resize_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let root = write_scene(&dir.path().join("scene"));
    let test_label = root.join("images_4/test_label");
    let s = |p: &Path| p.to_str().unwrap().to_string();

    // The loader: test view k (sorted) gets out_{k+1}, at the view's size, its box where it was.
    let scene = Scene::load(&root, &LoadOptions::default()).unwrap();
    for (k, i) in (0..TEST).enumerate() {
        assert_eq!(scene.views[i].split, Split::Test);
        assert_eq!(
            scene.views[i].test_mask_path,
            Some(test_label.join(format!("out_{:05}.png", k + 1)))
        );
        let m = scene.load_test_mask(i).unwrap().expect("a test mask");
        assert_eq!(m.dimensions(), (W, H));
        let b = m.bounding_box().expect("not empty");
        assert_eq!((b.x0, b.y0), (2 * k as u32, 20), "view {i}");
    }
    assert_eq!(
        scene.views[TEST].mask_path,
        Some(root.join("images_4/label").join(view_name(TEST)))
    );

    // `homer info` says what it found and how it paired it.
    let text = stdout_of(&["info", "--scene", &s(&root)]);
    assert!(
        text.contains("label/  removal masks: 4 of 44 views, by name"),
        "{text}"
    );
    assert!(
        text.contains("test_label/  test-view masks: 40 of 40 views, by sorted order")
            && text.contains("40 resized"),
        "{text}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&stdout_of(&["info", "--scene", &s(&root), "--json"])).unwrap();
    let folders = json["mask_folders"].as_array().unwrap();
    assert_eq!(folders[1]["paired_by"], "sorted_order");
    assert_eq!(folders[1]["resized"], 40);

    // `homer eval --masks images_4/test_label`: renders named like the views, damaged inside
    // each view's box, so the box scores must be worse than the full-image ones.
    let (renders, gt) = (dir.path().join("renders"), dir.path().join("gt"));
    for i in 0..TEST {
        let truth = scene.load_image(i).unwrap();
        let mut render = truth.clone();
        let b = scene
            .load_test_mask(i)
            .unwrap()
            .unwrap()
            .bounding_box()
            .unwrap();
        for y in b.y0..=b.y1.min(H - 1) {
            for x in b.x0..=b.x1.min(W - 1) {
                render.put_pixel(x, y, image::Rgb([1.0, 0.0, 1.0]));
            }
        }
        save_rgb(&truth, &gt.join(view_name(i))).unwrap();
        save_rgb(&render, &renders.join(view_name(i))).unwrap();
    }
    let metrics = dir.path().join("metrics.json");
    let eval = |masks: &Path| {
        vec![
            "eval".to_string(),
            "--renders".into(),
            s(&renders),
            "--gt".into(),
            s(&gt),
            "--masks".into(),
            s(masks),
            "--out".into(),
            s(&metrics),
            "--lpips".into(),
            "off".into(),
            "--fid".into(),
            "off".into(),
        ]
    };
    let args = eval(&test_label);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = homer(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // One line says how they were paired, one that they were resized.
    let log = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        log.matches("paired with the 40 views by sorted order")
            .count(),
        1,
        "{log}"
    );
    assert_eq!(log.matches("resized (nearest)").count(), 1, "{log}");
    let scores: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_eq!(scores["images"].as_array().unwrap().len(), TEST);
    let (full, bbox) = (
        scores["mean_psnr"].as_f64().unwrap(),
        scores["mean_bbox_psnr"].as_f64().unwrap(),
    );
    assert!(bbox < full && bbox < 10.0, "bbox {bbox}, full {full}");

    // One mask 3 rows taller than the others (73 for 70: 4.3 %): refused, naming the file and
    // both sizes, by the loader and by eval alike.
    let bad = test_label.join("out_00007.png");
    save_mask(&Mask::new(W, 73), &bad).unwrap();
    let err = stderr_of_failure(&args);
    assert!(
        err.contains("out_00007.png") && err.contains("126×73") && err.contains("126×70"),
        "{err}"
    );
    let err = stderr_of_failure(&["info", "--scene", &s(&root)]);
    assert!(
        err.contains("out_00007.png") && err.contains("126×73"),
        "{err}"
    );

    // One mask fewer than test views: no pairing by order, an error with both counts.
    std::fs::remove_file(&bad).unwrap();
    let err = stderr_of_failure(&args);
    assert!(
        err.contains("39 masks named out_#####.png") && err.contains("40 views"),
        "{err}"
    );
    let err = stderr_of_failure(&["info", "--scene", &s(&root)]);
    assert!(
        err.contains("39 masks") && err.contains("test_label"),
        "{err}"
    );
}

#[test]
fn train_scores_spinnerf_test_views_in_the_box_without_preparation() {
    let dir = tempfile::tempdir().unwrap();
    let root = write_scene(&dir.path().join("scene"));
    let out = dir.path().join("out");
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    stdout_of(&[
        "--config",
        fast,
        "--set",
        "gs.init=random",
        "--set",
        "gs.init_random_count=300",
        "--set",
        "eval.lpips=off",
        "--set",
        "eval.fid=off",
        "train",
        "--backend",
        "gs",
        "--scene",
        root.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "5",
    ]);
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["test_views"], TEST);
    assert!(metrics["bbox_psnr"].as_f64().is_some(), "{metrics}");
    // Each test view's box is the one its out_NNNNN.png marks (left edge at 2k).
    let per_view = metrics["per_view"].as_array().unwrap();
    assert_eq!(per_view.len(), TEST);
    assert_eq!(per_view[5]["bbox"]["x0"], 10, "{}", per_view[5]);
}
