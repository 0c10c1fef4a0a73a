//! The generated scene on disk: the SPIn-NeRF layout, byte-for-byte determinism, and the refusal
//! to write into a folder that already holds something.

use std::collections::BTreeMap;
use std::path::Path;

use homer::image::{load_mask, load_rgb};
use homer::scene::Split;
use homer::synth::{SynthConfig, SynthError, generate, write};

fn config(seed: u64) -> SynthConfig {
    SynthConfig {
        views: 4,
        test_views: 2,
        width: 48,
        height: 32,
        objects: 2,
        seed,
        points: 200,
        ..SynthConfig::default()
    }
}

/// Every file under `root` with its bytes, except the records that hold timings.
fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                if rel != "synth.json" {
                    out.insert(rel, std::fs::read(&path).unwrap());
                }
            }
        }
    }
    out
}

#[test]
fn writes_the_spinnerf_layout_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = generate(&config(7)).unwrap();
    let a = tmp.path().join("a");
    write(&scene, &a).unwrap();

    for view in &scene.views {
        let image = load_rgb(&a.join("images_4").join(&view.name)).unwrap();
        assert_eq!(image.dimensions(), (48, 32));
        assert!(a.join("gt").join(&view.name).is_file());
        let label_dir = match view.split {
            Split::Train => "label",
            Split::Test => "test_label",
        };
        let mask = load_mask(
            &a.join("images_4").join(label_dir).join(&view.name),
            Some((48, 32)),
        )
        .unwrap();
        assert_eq!(mask, view.union_mask, "{}", view.name);
        for k in 0..2 {
            let per_object = a
                .join("objects")
                .join(format!("object_{k}"))
                .join(&view.name);
            assert_eq!(
                per_object.is_file(),
                view.split == Split::Train,
                "{}",
                per_object.display()
            );
        }
    }
    let split: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("split.json")).unwrap()).unwrap();
    assert_eq!(split["train"].as_array().unwrap().len(), 4);
    assert_eq!(split["test"][0], "test_000.png");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("synth.json")).unwrap()).unwrap();
    assert_eq!(record["objects"].as_array().unwrap().len(), 2);
    assert_eq!(record["config"]["seed"], 7);

    let b = tmp.path().join("b");
    write(&generate(&config(7)).unwrap(), &b).unwrap();
    assert_eq!(files(&a), files(&b), "same seed, same bytes");
    let c = tmp.path().join("c");
    write(&generate(&config(8)).unwrap(), &c).unwrap();
    assert_ne!(files(&a), files(&c), "another seed, another scene");
}

#[test]
fn refuses_a_non_empty_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let keep = tmp.path().join("precious.txt");
    std::fs::write(&keep, b"keep me").unwrap();
    let scene = generate(&config(1)).unwrap();
    let err = write(&scene, tmp.path()).unwrap_err();
    assert!(matches!(err, SynthError::NotEmpty(_)), "{err}");
    assert!(err.to_string().contains(&tmp.path().display().to_string()));
    assert_eq!(std::fs::read(&keep).unwrap(), b"keep me");
    // An existing empty folder is fine.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    write(&scene, &empty).unwrap();
}

/// What `Scene::load` reads back must be what was generated: poses, pinhole intrinsics at image
/// resolution (the files hold them at 4×), split, masks and points, through COLMAP text and,
/// with `sparse/` removed, through `poses_bounds.npy`.
#[test]
fn scene_load_reproduces_the_generated_scene() {
    use homer::scene::{LoadOptions, PoseSource, Scene};
    let tmp = tempfile::tempdir().unwrap();
    let generated = generate(&config(5)).unwrap();
    let out = tmp.path().join("scene");
    write(&generated, &out).unwrap();
    let truth = &generated.scene;
    let camera = &truth.cameras[&1];

    let colmap = Scene::load(&out, &LoadOptions::default()).unwrap();
    assert_eq!(colmap.pose_source, PoseSource::ColmapText);
    assert_eq!(colmap.points.len(), truth.points.len());
    std::fs::remove_dir_all(out.join("sparse")).unwrap();
    let llff = Scene::load(&out, &LoadOptions::default()).unwrap();
    assert_eq!(llff.pose_source, PoseSource::LlffPosesBounds);

    for loaded in [&colmap, &llff] {
        assert_eq!(loaded.views.len(), truth.views.len());
        for (got, want) in loaded.views.iter().zip(&truth.views) {
            assert_eq!(got.name, want.name);
            assert_eq!(got.split, want.split, "{}", got.name);
            let (r, t) = (&got.cam_to_world, &want.cam_to_world);
            assert!((r.rotation - t.rotation).abs().max() < 1e-6, "{}", got.name);
            assert!(
                (r.translation - t.translation).norm() < 1e-6,
                "{}",
                got.name
            );
            let cam = loaded.camera(got);
            assert_eq!((cam.width, cam.height), (48, 32));
            for (a, b) in [
                (cam.fx(), camera.fx()),
                (cam.fy(), camera.fy()),
                (cam.cx(), camera.cx()),
                (cam.cy(), camera.cy()),
            ] {
                assert!((a - b).abs() < 1e-6, "{}: {a} vs {b}", got.name);
            }
        }
        for (i, view) in generated.views.iter().enumerate() {
            let mask = loaded.load_mask(i).unwrap();
            match view.split {
                Split::Train => assert_eq!(mask.as_ref(), Some(&view.union_mask), "{}", view.name),
                Split::Test => assert!(mask.is_none(), "{}", view.name),
            }
            let image = loaded.load_image(i).unwrap();
            assert_eq!(image.dimensions(), (48, 32));
        }
    }
}
