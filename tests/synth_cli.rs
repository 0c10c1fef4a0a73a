//! `homer synth` end to end: flags reach the generator, the folder and its run record are
//! written, and a second run into the same folder is refused with a message, not a panic.

use std::process::Command;

fn homer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_homer"))
}

#[test]
fn synth_writes_a_scene_and_refuses_to_overwrite_it() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scene");
    let args = [
        "synth",
        "--out",
        out.to_str().unwrap(),
        "--views",
        "3",
        "--width",
        "40",
        "--height",
        "30",
        "--objects",
        "2",
        "--seed",
        "9",
        "--set",
        "synth.test_views=1",
    ];
    let status = homer().args(args).output().unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let names: Vec<String> = std::fs::read_dir(out.join("images_4"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["command"], "synth");
    assert_eq!(run["config"]["synth"]["objects"], 2);
    assert_eq!(run["config"]["synth"]["width"], 40);
    let stages: Vec<&str> = run["timings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .collect();
    assert_eq!(stages, ["generate", "write"]);

    let before = std::fs::read(out.join("run.json")).unwrap();
    let again = homer().args(args).output().unwrap();
    assert!(!again.status.success());
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("not empty") && !stderr.contains("panicked"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(out.join("run.json")).unwrap(), before);
}
