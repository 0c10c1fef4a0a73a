//! Shared by the CLI tests that remove an object before training (`durable_cli`, `mask_loss_cli`,
//! `seen_cli`): one small generated scene with one object and a prompt file selecting it, the
//! settings that keep the removal weight-free and fast, and the short training run on it.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use homer::homm::{ObjectPrompt, Prompts};
use homer::scene::Split;
use homer::synth::{SynthConfig, generate, write};

/// The built-in segmenter and inpainter: no model weights, and seconds on two cores.
pub const BUILTIN_REMOVAL: [&str; 4] = [
    "--set",
    "homm.segmenter=builtin",
    "--set",
    "inpaint.method=patchmatch",
];

/// A 6-view 96×72 generated scene with one object under `dir/scene`, and `dir/prompts.json`
/// prompting it on the training view where it is largest; also the number of training views.
pub fn scene_and_prompts(dir: &Path, test_views: u32) -> (PathBuf, PathBuf, usize) {
    let scene = dir.join("scene");
    let synth = generate(&SynthConfig {
        views: 6,
        test_views,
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

/// `homer train --prompts` on the CPU for 20 steps of `configs/fast.toml`, with the built-in
/// removal and `extra` settings before the command.
pub fn train_removed(
    scene: &Path,
    prompts: &Path,
    out: &Path,
    extra: &[&str],
) -> std::process::Output {
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["--config", fast])
        .args(BUILTIN_REMOVAL)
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
