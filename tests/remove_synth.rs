//! Removal end to end on generated scenes (ground, wall, objects; real 3D, so the homographies
//! HoMM estimates only approximate the background): the library call scored against the exact
//! ground truth in each fill mode, and `homer remove` writing every output it promises.

use std::path::Path;

use homer::homm::{HommConfig, ObjectPrompt, Prompts};
use homer::image::Mask;
use homer::inpaint::modes::{Mode, format_scores, score_modes};
use homer::inpaint::{InpaintConfig, PatchMatchInpainter, remove, view_set};
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::models::segment_builtin::BuiltinSegmenter;
use homer::scene::Split;
use homer::synth::{SynthConfig, SynthScene, generate};

fn scene(views: u32, width: u32, height: u32) -> SynthScene {
    generate(&SynthConfig {
        views,
        test_views: 2,
        width,
        height,
        objects: 1,
        seed: 3,
        ..Default::default()
    })
    .expect("generate")
}

/// What a user would give: the object's box and its centre.
fn box_prompt(mask: &Mask) -> ObjectPrompt {
    let b = mask
        .bounding_box()
        .expect("object visible in the source view");
    let (cx, cy) = mask.centroid().expect("non-empty");
    ObjectPrompt {
        bbox: Some([
            b.x0 as f64,
            b.y0 as f64,
            b.x1 as f64 + 1.0,
            b.y1 as f64 + 1.0,
        ]),
        polygon: Vec::new(),
        points: vec![[cx + 0.5, cy + 0.5]],
    }
}

#[test]
fn fill_modes_on_a_generated_scene() {
    let synth = scene(10, 256, 192);
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let source = train.len() / 2;
    let prompts = Prompts {
        view: train[source].name.clone(),
        objects: vec![box_prompt(&train[source].union_mask)],
        keep_points: Vec::new(),
    };
    let images: Vec<_> = train.iter().map(|v| v.image.clone()).collect();
    let truth: Vec<_> = train.iter().map(|v| v.ground_truth.clone()).collect();
    let names: Vec<_> = train.iter().map(|v| v.name.clone()).collect();
    let config = InpaintConfig::default();
    let inpainter = PatchMatchInpainter::new(config.patchmatch.clone());
    let removal = remove(
        &images,
        &names,
        &prompts,
        &BuiltinMatcher::default(),
        &BuiltinSegmenter::default(),
        &inpainter,
        &HommConfig::default(),
        &config,
        None,
    )
    .expect("remove");
    assert_eq!(removal.fill.images.len(), images.len());
    assert_eq!(removal.fill.reports.len(), images.len());
    let scores = score_modes(
        &view_set(&images, &removal.masks, None),
        &truth,
        &inpainter,
        &config,
    )
    .expect("score");
    println!(
        "{}",
        format_scores("generated scene, HoMM masks and homographies", &scores)
    );
    let psnr = |m: Mode| scores.iter().find(|s| s.mode == m).unwrap().psnr_in_mask;
    for s in &scores {
        assert_eq!(s.max_change_outside, 0.0, "{:?}", s.mode);
    }
    // Off the dominant plane a homography misaligns; the ring check must reject such sources
    // rather than let them make things worse than inventing.
    assert!(
        psnr(Mode::WarpBackground) >= psnr(Mode::Warp) - 0.5,
        "{scores:?}"
    );
}

#[test]
fn remove_cli_writes_every_view_masks_and_report() {
    let synth = scene(6, 160, 120);
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    homer::synth::write(&synth, &scene_dir).expect("write scene");
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let prompts = Prompts {
        view: train[2].name.clone(),
        objects: vec![box_prompt(&train[2].union_mask)],
        keep_points: Vec::new(),
    };
    let prompts_path = dir.path().join("prompts.json");
    std::fs::write(&prompts_path, serde_json::to_string(&prompts).unwrap()).unwrap();
    let out = dir.path().join("out");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["remove", "--scene"])
        .arg(&scene_dir)
        .arg("--prompts")
        .arg(&prompts_path)
        .arg("--out")
        .arg(&out)
        .status()
        .expect("run homer");
    assert!(status.success());
    let file = |name: &str| Path::new(name).with_extension("png");
    for v in &train {
        assert!(
            out.join("inpainted").join(file(&v.name)).is_file(),
            "{}",
            v.name
        );
        assert!(
            out.join("masks/union").join(file(&v.name)).is_file(),
            "{}",
            v.name
        );
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let views = report["metrics"]["view_fill"]
        .as_array()
        .expect("per-view report");
    assert_eq!(views.len(), train.len());
    for v in views {
        let f = v["fraction_invented"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f));
    }
    let stages: Vec<&str> = report["timings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .collect();
    assert!(
        stages.contains(&"masks") && stages.contains(&"inpaint"),
        "{stages:?}"
    );
}
