//! `gs.mask_loss` end to end: `homer train --prompts` removes the object, hands the trainer the
//! filled pixels, and with `l1+lpips` the LPIPS term trains the training views' fills (the run
//! record says how many and which loss); without the LPIPS weights the run stops with an error
//! naming the setting, not a silent L1.

use std::path::{Path, PathBuf};
use std::process::Command;

use homer::homm::{ObjectPrompt, Prompts};
use homer::scene::Split;
use homer::synth::{SynthConfig, generate, write};

/// A small generated scene with one object, and a prompt file selecting it.
fn scene_and_prompts(dir: &Path) -> (PathBuf, PathBuf, usize) {
    let scene = dir.join("scene");
    let synth = generate(&SynthConfig {
        views: 6,
        test_views: 1,
        width: 96,
        height: 72,
        objects: 1,
        seed: 5,
        points: 300,
        ..Default::default()
    })
    .unwrap();
    write(&synth, &scene).unwrap();
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let source = train
        .iter()
        .max_by_key(|v| v.object_masks[0].count())
        .expect("a training view");
    let prompts = Prompts {
        view: source.name.clone(),
        objects: vec![ObjectPrompt::from_mask(&source.object_masks[0]).unwrap()],
        keep_points: vec![],
    };
    let prompt_file = dir.join("prompts.json");
    std::fs::write(&prompt_file, serde_json::to_string(&prompts).unwrap()).unwrap();
    (scene, prompt_file, train.len())
}

fn train(scene: &Path, prompts: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["--config", fast])
        // The built-in segmenter and inpainter: no model weights, and seconds on two cores.
        .args([
            "--set",
            "homm.segmenter=builtin",
            "--set",
            "inpaint.method=patchmatch",
        ])
        .args(["--set", "gs.init_random_count=500"])
        .args(extra)
        .args([
            "train",
            "--backend",
            "gs",
            "--device",
            "cpu",
            "--steps",
            "20",
        ])
        .arg("--scene")
        .arg(scene)
        .arg("--prompts")
        .arg(prompts)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run homer")
}

#[test]
fn the_lpips_mask_loss_trains_every_fill_from_the_command_line() {
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join(".cache/models/lpips/alexnet.ckpt");
    if !weights.exists() {
        assert!(
            std::env::var_os("HOMER_REQUIRE_METRIC_WEIGHTS").is_none(),
            "HOMER_REQUIRE_METRIC_WEIGHTS is set but {} is missing",
            weights.display()
        );
        eprintln!("skipping: no LPIPS weights (scripts/setup.sh fetches them)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (scene, prompts, train_views) = scene_and_prompts(dir.path());
    let out = dir.path().join("lpips");
    let run = train(&scene, &prompts, &out, &["--set", "gs.mask_loss=l1+lpips"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let metrics = &record["metrics"];
    assert_eq!(metrics["mask_loss"], "l1+lpips", "{metrics}");
    let trained: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let views = trained["mask_loss_views"].as_u64().unwrap_or(0);
    assert!(
        views >= 1 && views <= train_views as u64,
        "the term trains the views with a fill (of {train_views}): {trained}"
    );
    // The same with l1: the term trains nothing.
    let plain = dir.path().join("l1");
    let run = train(&scene, &prompts, &plain, &[]);
    assert!(run.status.success());
    let trained: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plain.join("metrics.json")).unwrap())
            .unwrap();
    assert_eq!(trained["mask_loss_views"].as_u64(), Some(0));
    // Weights that are not there: an error naming the setting and the file, no model written.
    let missing = dir.path().join("missing");
    let run = train(
        &scene,
        &prompts,
        &missing,
        &[
            "--set",
            "gs.mask_loss=lpips",
            "--set",
            "eval.lpips_weights_dir=/nonexistent/lpips",
        ],
    );
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        err.contains("gs.mask_loss = lpips") && err.contains("/nonexistent/lpips"),
        "{err}"
    );
    assert!(!missing.join("model.ply").exists());
}
