//! `homer masks` end to end through the binary: a generated scene written in the SPIn-NeRF layout,
//! a prompt file in the documented format, and the promised outputs (union and per-object masks
//! named like the images, summary.json with per-view status), plus a clear error for a prompt
//! naming a view the scene does not have.

use std::process::Command;

use homer::homm::{ObjectPrompt, Prompts};
use homer::scene::Split;
use homer::synth::{SynthConfig, generate, write};

#[test]
fn masks_command_writes_masks_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let synth = generate(&SynthConfig {
        views: 5,
        test_views: 1,
        width: 256,
        height: 192,
        objects: 2,
        seed: 2,
        points: 200,
        ..Default::default()
    })
    .unwrap();
    write(&synth, &scene_dir).unwrap();
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    // The middle-most view where every object is visible.
    let source = *train
        .iter()
        .filter(|v| v.object_masks.iter().all(|m| m.count() > 50))
        .min_by_key(|v| {
            (
                v.name.clone() != train[train.len() / 2].name,
                v.name.clone(),
            )
        })
        .expect("a view showing both objects");
    let prompts = Prompts {
        view: source.name.clone(),
        objects: source
            .object_masks
            .iter()
            .map(|m| ObjectPrompt::from_mask(m).unwrap())
            .collect(),
        keep_points: vec![],
    };
    let prompt_file = dir.path().join("prompts.json");
    std::fs::write(&prompt_file, serde_json::to_string(&prompts).unwrap()).unwrap();
    let out = dir.path().join("out");
    let status = Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["masks", "--scene"])
        .arg(&scene_dir)
        .arg("--prompts")
        .arg(&prompt_file)
        .arg("--out")
        .arg(&out)
        .arg("--evaluate")
        .status()
        .unwrap();
    assert!(status.success());
    let masks = out.join("masks");
    for v in &train {
        let file = std::path::Path::new(&v.name).with_extension("png");
        let union =
            homer::image::load_mask(&masks.join("union").join(&file), Some((256, 192))).unwrap();
        assert!(
            union.iou(&v.union_mask) > 0.7,
            "{}: {}",
            v.name,
            union.iou(&v.union_mask)
        );
        for k in 0..2 {
            assert!(masks.join(format!("object_{k}")).join(&file).is_file());
        }
    }
    // Test views (no objects) are not propagated through by default.
    let test_view = synth.views.iter().find(|v| v.split == Split::Test).unwrap();
    assert!(!masks.join("union").join(&test_view.name).exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(masks.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["views"].as_array().unwrap().len(), train.len());
    assert_eq!(summary["source_view"], source.name.as_str());
    assert!(summary["evaluation"]["mean"].as_f64().unwrap() > 0.7);
    // The scene has cameras and points: each object's masks were checked against its plane.
    let planes = summary["posed"].as_array().expect("summary.json \"posed\"");
    assert_eq!(planes.len(), 2, "{planes:?}");
    for plane in planes {
        assert!(plane["depth"].as_f64().is_some_and(|d| d > 0.0), "{plane}");
    }

    // A prompt on a view the scene lacks: a failure that names the view.
    std::fs::write(
        &prompt_file,
        r#"{"view": "nope.png", "objects": [{"points": [[5, 5]]}]}"#,
    )
    .unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["masks", "--scene"])
        .arg(&scene_dir)
        .arg("--prompts")
        .arg(&prompt_file)
        .arg("--out")
        .arg(dir.path().join("out2"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("nope.png"));
}

/// An LLFF folder (poses_bounds.npy + images, nothing else) holds its every-8th views out for
/// evaluation, but they show the objects like every other view: `homer masks` must give them
/// masks too, without `--all-views`.
#[test]
fn llff_held_out_views_get_masks() {
    let dir = tempfile::tempdir().unwrap();
    let synth = generate(&SynthConfig {
        views: 10,
        test_views: 0,
        width: 256,
        height: 192,
        objects: 1,
        seed: 4,
        points: 200,
        ..Default::default()
    })
    .unwrap();
    let written = dir.path().join("written");
    write(&synth, &written).unwrap();
    // Keep only what an LLFF capture has.
    let llff = dir.path().join("llff");
    let images = llff.join("images_4");
    std::fs::create_dir_all(&images).unwrap();
    for v in &synth.views {
        std::fs::copy(written.join("images_4").join(&v.name), images.join(&v.name)).unwrap();
    }
    std::fs::copy(
        written.join(homer::scene::POSES_BOUNDS_FILE),
        llff.join(homer::scene::POSES_BOUNDS_FILE),
    )
    .unwrap();
    let source = &synth.views[4];
    let prompts = Prompts {
        view: source.name.clone(),
        objects: vec![ObjectPrompt::from_mask(&source.object_masks[0]).unwrap()],
        keep_points: vec![],
    };
    let prompt_file = dir.path().join("prompts.json");
    std::fs::write(&prompt_file, serde_json::to_string(&prompts).unwrap()).unwrap();
    let out = dir.path().join("out");
    let output = Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["--set", "homm.segmenter=builtin", "masks", "--scene"])
        .arg(&llff)
        .args(["--images", "images_4", "--prompts"])
        .arg(&prompt_file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    // Views 0 and 8 are LLFF's held-out views.
    for v in [0usize, 8, 3, 9] {
        let view = &synth.views[v];
        let file = std::path::Path::new(&view.name).with_extension("png");
        let mask = homer::image::load_mask(&out.join("masks/union").join(&file), Some((256, 192)))
            .unwrap_or_else(|e| panic!("view {v} ({}) has no mask: {e}", view.name));
        let iou = mask.iou(&view.union_mask);
        assert!(iou > 0.7, "view {v}: IoU {iou:.3}");
    }
    // No points here: the plane is looked for within poses_bounds.npy's near/far.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("masks/summary.json")).unwrap())
            .unwrap();
    let planes = summary["posed"].as_array().expect("summary.json \"posed\"");
    assert_eq!(planes.len(), 1, "{planes:?}");
    assert!(
        planes[0]["depth"].as_f64().is_some_and(|d| d > 0.0),
        "{planes:?}"
    );
}
