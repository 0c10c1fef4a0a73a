//! `inpaint.seen` end to end: `homer train --prompts` with the first reconstruction on trains it
//! for the steps asked, writes each training view's seen pixels under `remove/seen/` (inside that
//! view's mask) and the account in the run record; off (the default), none of it happens.

use std::path::Path;

mod removal_util;
use removal_util::{scene_and_prompts, train_removed as train};

fn run_record(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap()
}

fn mask(path: &Path) -> image::GrayImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_luma8()
}

#[test]
fn the_first_reconstruction_finds_what_other_views_saw_and_the_record_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, prompts, train_views) = scene_and_prompts(dir.path(), 1);
    let out = dir.path().join("seen");
    let run = train(
        &scene,
        &prompts,
        &out,
        &[
            "--set",
            "inpaint.seen.enabled=true",
            "--set",
            "inpaint.seen.steps=150",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let record = run_record(&out);
    let seen = &record["metrics"]["inpaint_seen"];
    assert_eq!(seen["steps"], 150, "{seen}");
    let views = seen["views"].as_array().expect("per-view account");
    assert_eq!(views.len(), train_views, "{seen}");
    let masked = seen["masked_px"].as_u64().unwrap();
    let seen_px = seen["seen_px"].as_u64().unwrap();
    assert!(masked > 0 && seen_px <= masked, "{seen}");
    let stages: Vec<&str> = record["timings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["stage"].as_str())
        .collect();
    assert!(stages.contains(&"seen by other views"), "{stages:?}");
    // One file per training view, inside that view's mask, adding up to the record's count.
    let mut counted = 0u64;
    for view in views {
        let name = view[0].as_str().unwrap();
        let file = Path::new(name).with_extension("png");
        let seen_mask = mask(&out.join("remove/seen").join(&file));
        let object = mask(&out.join("remove/masks/object_0").join(&file));
        let here = seen_mask.pixels().filter(|p| p[0] > 127).count() as u64;
        assert_eq!(here, view[2].as_u64().unwrap(), "{name}");
        let outside = seen_mask
            .pixels()
            .zip(object.pixels())
            .filter(|(s, o)| s[0] > 127 && o[0] <= 127)
            .count();
        assert_eq!(outside, 0, "{name}: seen pixels outside the object's mask");
        counted += here;
    }
    assert_eq!(counted, seen_px);

    // Off by default: no first reconstruction, no files, no record.
    let plain = dir.path().join("plain");
    let run = train(&scene, &prompts, &plain, &[]);
    assert!(run.status.success());
    assert!(run_record(&plain)["metrics"].get("inpaint_seen").is_none());
    assert!(!plain.join("remove/seen").exists());
}
