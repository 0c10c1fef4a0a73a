//! `homer demo` end to end on a small generated scene: every stage runs, every promised output
//! is written, the scores are real (masks found, renders scored), and a second run refuses to
//! write into the same folder.

use std::path::Path;

mod video_util;
use std::process::Command;

fn homer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_homer"))
}

#[test]
fn demo_runs_every_stage_and_never_overwrites() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let args = [
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--views",
        "8",
        "--test-views",
        "2",
        "--width",
        "160",
        "--height",
        "120",
        "--steps",
        "80",
        "--seed",
        "1",
    ];
    let run = homer().args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "demo failed:\n{stdout}\n{stderr}");

    for rel in [
        "scene/split.json",
        "prompts.json",
        "gs/model.ply",
        "gs/metrics.json",
        "gs/run.json",
        "gs/remove/masks/summary.json",
        "scores.json",
        "demo.json",
        "report.html",
        "gs/report.html",
        "gs/renders/path/camera_path.json",
        "gs/renders/path.mp4",
        "gs/before_after.mp4",
    ] {
        assert!(out.join(rel).is_file(), "missing {rel}");
    }
    // The videos, read by an independent decoder, and shown on the page (no GIF beside them).
    if let Some(p) = video_util::probe(&out.join("gs/renders/path.mp4")) {
        assert_eq!((p.frames, p.width, p.height, p.fps), (60, 160, 120, 30.0));
    }
    if let Some(p) = video_util::probe(&out.join("gs/before_after.mp4")) {
        assert_eq!((p.frames, p.width, p.height, p.fps), (8, 320, 120, 10.0));
    }
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    for src in ["gs/renders/path.mp4", "gs/before_after.mp4"] {
        assert!(
            page.contains(&format!("<video src=\"{src}\"")),
            "report lacks {src}"
        );
    }
    assert!(!page.contains("path.gif"), "a GIF beside the path's video");
    let count = |d: &Path| std::fs::read_dir(d).unwrap().count();
    assert_eq!(
        count(&out.join("gs/remove/inpainted")),
        8,
        "one inpainted image per training view"
    );
    assert_eq!(
        count(&out.join("gs/renders/test")),
        2,
        "one render per test view"
    );

    let demo: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).unwrap()).unwrap();
    let metric = |k: &str| {
        demo["metrics"][k]
            .as_f64()
            .unwrap_or_else(|| panic!("metric {k}"))
    };
    // HoMM's own test asserts 0.85 on generated scenes; 0.8 leaves room for the smaller images.
    assert!(
        metric("mask_iou_mean") > 0.8,
        "mask IoU {}",
        metric("mask_iou_mean")
    );
    let psnr = metric("test_psnr");
    assert!(psnr.is_finite() && psnr > 12.0, "held-out PSNR {psnr}");
    assert!(metric("inpaint_psnr_in_mask").is_finite());
    // A learned inpainter runs behind the fill check, whose record lists every fill it judged;
    // PatchMatch (no model fetched) runs unchecked.
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gs/run.json")).unwrap()).unwrap();
    let check = &run["metrics"]["inpaint_fill_check"];
    match run["metrics"]["inpainter"]["used"].as_str() {
        Some("migan") => {
            let fills = check["fills"].as_u64().expect("inpaint_fill_check.fills");
            assert!(fills >= 1, "{check}");
            assert_eq!(check["foreign"].as_array().unwrap().len() as u64, fills);
        }
        Some("patchmatch") => assert!(check.is_null(), "{check}"),
        other => panic!("inpainter {other:?}"),
    }
    // The generated scene has poses and points, so every other view's hole lies on the prompted
    // view's hidden surface (`inpaint.depth.shared_surface`, the default).
    for view in run["metrics"]["view_fill"].as_array().expect("view_fill") {
        let on_surface = &view["on_source_surface_px"];
        match view["role"].as_str() {
            Some("source") => assert!(on_surface.is_null(), "{view}"),
            _ => assert!(on_surface.as_u64().is_some_and(|n| n > 0), "{view}"),
        }
    }
    // With poses, HoMM's masks are checked against each object's plane (`homm.posed`): the
    // generated objects' masks are good, so each object's plane is found from them.
    let planes = run["metrics"]["mask_posed_check"]
        .as_array()
        .expect("mask_posed_check");
    assert!(!planes.is_empty());
    for plane in planes {
        assert!(plane["depth"].as_f64().is_some_and(|d| d > 0.0), "{plane}");
        assert!(plane["support_iou"].as_f64().unwrap() >= 0.5, "{plane}");
    }
    let stages: Vec<&str> = demo["timings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .collect();
    assert!(stages.contains(&"remove + train + render"), "{stages:?}");
    // The held-out views are scored once, by the training run, and scores.json is that score.
    assert!(!stages.contains(&"score renders"), "{stages:?}");
    let scores: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scores.json")).unwrap()).unwrap();
    let trained: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gs/metrics.json")).unwrap())
            .unwrap();
    assert_eq!(scores, trained["scores"]);
    // The record says where it trained: `auto` on this machine's best device.
    let device = &demo["metrics"]["device"];
    assert_eq!(device["requested"], "auto", "{device}");
    assert!(
        device["kind"] == "cpu" || device["kind"] == "gpu",
        "{device}"
    );

    let again = homer().args(args).output().unwrap();
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("not empty"), "{err}");
}
