//! The `homer train / render / eval` commands on a tiny generated scene: every promised output
//! exists, is readable, and the error paths say what is wrong.

use std::path::Path;
use std::process::Command;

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

#[test]
fn train_render_eval_write_their_outputs() {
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
        "64",
        "--height",
        "48",
        "--objects",
        "0",
    ]);
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    let train_gs = |into: &Path, steps: &str, extra: &[&str]| {
        let (scene, into) = (s(&scene), s(into));
        let mut args = vec![
            "--config",
            fast,
            "--set",
            "gs.init_random_count=500",
            "train",
            "--backend",
            "gs",
            "--scene",
            &scene,
            "--out",
            &into,
            "--steps",
            steps,
        ];
        args.extend(extra);
        ok(&args);
    };
    train_gs(&out, "20", &[]);
    for f in [
        "model.ply",
        "model.spz",
        "metrics.json",
        "run.json",
        "checkpoint.bin",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // model.spz is the same model as model.ply, for the viewers.
    let (ply_model, _) = homer::field::gs::ply::load(&out.join("model.ply")).unwrap();
    let (spz_model, _) = homer::field::gs::export::load_model(&out.join("model.spz")).unwrap();
    assert_eq!(spz_model.len(), ply_model.len());
    let (a, b) = (ply_model.mean(0), spz_model.mean(0));
    assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-3), "{a:?} vs {b:?}");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["steps"], 20);
    assert_eq!(metrics["test_views"], 2);
    assert!(metrics["psnr"].as_f64().unwrap() > 5.0);
    let renders: Vec<_> = std::fs::read_dir(out.join("renders/test"))
        .unwrap()
        .collect();
    assert_eq!(renders.len(), 2);
    // The model reloads and renders a camera path.
    let render_path = |frames: &Path, extra: &[&str]| {
        let (model, scene, frames) = (s(&out.join("model.ply")), s(&scene), s(frames));
        let mut args = vec![
            "render", "--model", &model, "--scene", &scene, "--out", &frames, "--path", "interp",
            "--frames", "3",
        ];
        args.extend(extra);
        ok(&args);
    };
    let frames = dir.path().join("frames");
    render_path(&frames, &[]);
    let count = std::fs::read_dir(&frames)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("frame_"))
        .count();
    assert_eq!(count, 3);
    // ... and an animated preview of them beside the frames.
    assert!(frames.join("preview.gif").is_file());
    // Built with the GPU kernels, the same frames come from the GPU (lavapipe where no GPU).
    #[cfg(feature = "gpu")]
    {
        let on_gpu = dir.path().join("frames_gpu");
        render_path(&on_gpu, &["--device", "gpu"]);
        for i in 0..3 {
            let name = format!("frame_{i:05}.png");
            let a = homer::image::load_rgb(&frames.join(&name)).unwrap();
            let b = homer::image::load_rgb(&on_gpu.join(&name)).unwrap();
            let largest = a
                .as_raw()
                .iter()
                .zip(b.as_raw())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            // One 8-bit level: the PNGs round what the two rasterisers agree on to 1e-6.
            assert!(largest <= 1.0 / 255.0 + 1e-6, "{name}: {largest}");
        }
        // Training on the GPU renders and scores its test views there too.
        let trained_on_gpu = dir.path().join("out_gpu");
        train_gs(&trained_on_gpu, "10", &["--device", "gpu"]);
        let run: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(trained_on_gpu.join("run.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            run["metrics"]["device"]["kind"], "gpu",
            "{}",
            run["metrics"]["device"]
        );
        assert_eq!(run["metrics"]["test_views"], 2);
        assert!(run["metrics"]["psnr"].as_f64().unwrap() > 5.0);
        assert_eq!(
            std::fs::read_dir(trained_on_gpu.join("renders/test"))
                .unwrap()
                .count(),
            2
        );
    }
    // Scores against the generator's ground truth folder.
    let scores = dir.path().join("scores.json");
    ok(&[
        "eval",
        "--renders",
        &s(&out.join("renders/test")),
        "--gt",
        &s(&scene.join("images_4")),
        "--out",
        &s(&scores),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&scores).unwrap()).unwrap();
    let from_eval = v["mean_psnr"].as_f64().unwrap();
    let from_train = metrics["psnr"].as_f64().unwrap();
    assert!(
        (from_eval - from_train).abs() < 1e-6,
        "eval {from_eval} vs train {from_train}"
    );
    // Resuming continues from the checkpoint's step.
    ok(&[
        "--config",
        fast,
        "train",
        "--scene",
        &s(&scene),
        "--out",
        &s(&out),
        "--steps",
        "30",
        "--resume",
    ]);
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["resumed_from"], 20);
    assert_eq!(metrics["steps"], 30);
    // Clear errors.
    std::fs::write(
        dir.path().join("bad.ply"),
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nend_header\n",
    )
    .unwrap();
    let bad = homer(&[
        "render",
        "--model",
        &s(&dir.path().join("bad.ply")),
        "--scene",
        &s(&scene),
        "--out",
        &s(&frames),
    ]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing property `y`"));
}
