//! `homer train --backend nerf`, `homer render` and `homer eval` on a tiny generated scene: the
//! promised outputs exist at the right resolution, `--resume` continues, `render` reads the
//! model back, and a damaged model file is refused with a clear message.

use std::path::Path;
use std::process::Command;

mod video_util;

fn homer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(args)
        .output()
        .expect("run homer")
}

fn ok(args: &[&str]) {
    let out = homer(args);
    assert!(
        out.status.success(),
        "homer {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn nerf_train_render_eval_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let out = dir.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    ok(&[
        "--set",
        "synth.test_views=2",
        "synth",
        "--out",
        &s(&scene),
        "--views",
        "6",
        "--width",
        "48",
        "--height",
        "36",
        "--objects",
        "0",
    ]);
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    // Small enough for the test suite: the point is the contract, not the fit.
    let small = [
        "--config",
        fast,
        "--set",
        "nerf.rays_per_batch=256",
        "--set",
        "nerf.log2_table=12",
        "--set",
        "nerf.levels=6",
        "--set",
        "nerf.proposal_log2_table=10",
        "--set",
        "nerf.proposal_samples=[16, 8]",
        "--set",
        "nerf.field_samples=8",
    ];
    let train = |steps: &str, resume: bool| {
        let mut a: Vec<&str> = small.to_vec();
        a.extend(["train", "--backend", "nerf", "--scene"]);
        let (sc, o) = (s(&scene), s(&out));
        let mut a: Vec<String> = a.iter().map(|x| x.to_string()).collect();
        a.extend([sc, "--out".into(), o, "--steps".into(), steps.into()]);
        if resume {
            a.push("--resume".into());
        }
        let refs: Vec<&str> = a.iter().map(|x| x.as_str()).collect();
        ok(&refs);
    };
    train("20", false);
    for f in [
        "model",
        "metrics.json",
        "run.json",
        "checkpoint.bin",
        "report.html",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let metrics = json(&out.join("metrics.json"));
    // The splat backend's scores: LPIPS and FID/KID keys (null where a set is too small or the
    // weights are absent), the protocol and per-view records with the box scores.
    for key in ["lpips", "fid", "kid", "bbox_psnr"] {
        assert!(metrics.get(key).is_some(), "metrics.json lacks {key}");
    }
    assert!(metrics["scores"]["protocol"].is_object() || metrics["scores"]["protocol"].is_string());
    assert_eq!(metrics["per_view"].as_array().map(Vec::len), Some(2));
    let alexnet = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/.cache/models/lpips/alexnet.ckpt"
    );
    if Path::new(alexnet).is_file() {
        let lpips = metrics["lpips"]
            .as_f64()
            .expect("LPIPS scored when its weights are present");
        assert!((0.0..=1.5).contains(&lpips), "LPIPS {lpips}");
    }
    assert_eq!(metrics["steps"], 20);
    assert_eq!(metrics["backend"], "nerf");
    assert_eq!(metrics["test_views"], 2);
    assert!(metrics["psnr"].as_f64().unwrap() > 5.0);
    let renders: Vec<_> = std::fs::read_dir(out.join("renders/test"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(renders.len(), 2);
    for r in &renders {
        let img = homer::image::load_rgb(r).unwrap();
        assert_eq!(img.dimensions(), (48, 36), "{}", r.display());
    }
    let run = json(&out.join("run.json"));
    assert!(
        run["metrics"]["history"]
            .as_array()
            .is_some_and(|h| !h.is_empty())
    );
    // `homer render` dispatches on the model's kind.
    let frames = dir.path().join("frames");
    ok(&[
        "render",
        "--model",
        &s(&out.join("model")),
        "--scene",
        &s(&scene),
        "--out",
        &s(&frames),
        "--path",
        "interp",
        "--frames",
        "2",
        "--video",
        &s(&dir.path().join("nerf_path.mp4")),
    ]);
    // The NeRF's path video and before/after video, read by an independent decoder.
    if let Some(p) = video_util::probe(&dir.path().join("nerf_path.mp4")) {
        assert_eq!(
            (p.codec.as_str(), p.frames, p.width, p.height),
            ("h264", 2, 48, 36)
        );
    }
    if let Some(p) = video_util::probe(&out.join("before_after.mp4")) {
        assert_eq!((p.frames, p.width, p.height, p.fps), (6, 96, 36, 10.0));
    }
    let frame_count = std::fs::read_dir(&frames)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().starts_with("frame_"))
        })
        .count();
    assert_eq!(frame_count, 2);
    // With a video there is no GIF; the path as rendered is beside the frames.
    assert!(!frames.join("preview.gif").exists());
    assert!(frames.join("camera_path.json").is_file());
    let scores = dir.path().join("scores.json");
    ok(&[
        "eval",
        "--renders",
        &s(&out.join("renders/test")),
        "--gt",
        &s(&scene.join("images_4")),
        "--out",
        &s(&scores),
        // This test checks the PSNR path against the training's own scores.
        "--lpips",
        "off",
        "--fid",
        "off",
    ]);
    let from_eval = json(&scores)["mean_psnr"].as_f64().unwrap();
    let from_train = metrics["psnr"].as_f64().unwrap();
    assert!(
        (from_eval - from_train).abs() < 1e-6,
        "eval {from_eval} vs train {from_train}"
    );
    train("30", true);
    let metrics = json(&out.join("metrics.json"));
    assert_eq!(metrics["resumed_from"], 20);
    assert_eq!(metrics["steps"], 30);
    // A truncated model file is refused by name.
    let model = std::fs::read(out.join("model")).unwrap();
    let cut = dir.path().join("cut_model");
    std::fs::write(&cut, &model[..model.len() / 2]).unwrap();
    let bad = homer(&[
        "render",
        "--model",
        &s(&cut),
        "--scene",
        &s(&scene),
        "--out",
        &s(&frames),
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("truncated") && err.contains("cut_model"),
        "{err}"
    );
}
