//! `homer info` on a generated scene: text and JSON output, and a clear error (no panic) on a
//! corrupt model file.

use std::collections::BTreeMap;
use std::process::Command;

use homer::scene::{Camera, Pose, PoseSource, Scene, Split, View, write_colmap_binary};
use nalgebra::{Point3, Vector3};

fn write_scene(root: &std::path::Path) {
    let mut cameras = BTreeMap::new();
    cameras.insert(3, Camera::pinhole(3, 20, 10, 15.0, 15.0, 10.0, 5.0));
    let views = (0..9)
        .map(|i| {
            let name = format!("{i}.png");
            let path = root.join("images").join(&name);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            image::RgbImage::new(20, 10).save(&path).unwrap();
            View {
                name,
                image_path: path,
                camera_id: 3,
                cam_to_world: Pose::look_at(
                    Point3::new(i as f64, 0.0, -3.0),
                    Point3::new(i as f64, 0.0, 0.0),
                    Vector3::new(0.0, -1.0, 0.0),
                ),
                mask_path: None,
                test_mask_path: None,
                split: Split::Train,
                near_far: None,
            }
        })
        .collect();
    let scene = Scene {
        root: root.to_path_buf(),
        image_dir: root.join("images"),
        pose_source: PoseSource::InMemory,
        cameras,
        views,
        points: Vec::new(),
        notes: Default::default(),
    };
    write_colmap_binary(&root.join("sparse/0"), &scene).unwrap();
}

fn homer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn info_prints_text_and_json_and_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    let root = dir.path().to_str().unwrap();

    let out = homer(&["info", "--scene", root]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("ColmapBinary"), "{text}");
    assert!(text.contains("9 (7 train, 2 test"), "{text}");
    assert!(
        text.contains("camera 3") && text.contains("PINHOLE 20×10"),
        "{text}"
    );

    let out = homer(&["info", "--scene", root, "--json"]);
    assert!(out.status.success());
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["views"], 9);
    assert_eq!(json["test_views"], 2);
    assert_eq!(json["resolution"], serde_json::json!([20, 10]));
    assert_eq!(json["cameras"][0]["fx"], 15.0);

    let images_bin = dir.path().join("sparse/0/images.bin");
    let bytes = std::fs::read(&images_bin).unwrap();
    std::fs::write(&images_bin, &bytes[..bytes.len() / 2]).unwrap();
    let out = homer(&["info", "--scene", root]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("images.bin") && err.contains("error:"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}
