//! `inpaint.ignore_invented` end to end: `homer train --prompts` ignores, in training, exactly
//! the pixels that views other than the prompted one invented on their own (the run record's
//! `ignored_invented_px` is the sum of their `view_fill[].invented_px`), and with the option off
//! nothing is ignored and the record has no such count.

use std::path::Path;

mod removal_util;
use removal_util::{scene_and_prompts, train_removed as train};

fn run_record(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap()
}

/// The pixels the non-prompted views invented, by the removal's per-view account.
fn invented_outside_source(record: &serde_json::Value) -> u64 {
    let views = record["metrics"]["view_fill"]
        .as_array()
        .expect("per-view fill account");
    views
        .iter()
        .filter(|v| v["role"] != "source")
        .map(|v| v["invented_px"].as_u64().unwrap())
        .sum()
}

#[test]
fn what_other_views_invented_is_ignored_in_training_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, prompts, _) = scene_and_prompts(dir.path(), 1);
    // A ring check no carried fill passes: every view but the prompted one invents its hole.
    let refuse_all = ["--set", "inpaint.depth.carry_max_ring_error=0"];
    let out = dir.path().join("ignored");
    let run = train(&scene, &prompts, &out, &refuse_all);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let record = run_record(&out);
    let invented = invented_outside_source(&record);
    assert!(
        invented > 0,
        "no view invented: {}",
        record["metrics"]["view_fill"]
    );
    assert_eq!(
        record["metrics"]["ignored_invented_px"].as_u64(),
        Some(invented)
    );

    let kept = dir.path().join("kept");
    let mut args = refuse_all.to_vec();
    args.extend(["--set", "inpaint.ignore_invented=false"]);
    let run = train(&scene, &prompts, &kept, &args);
    assert!(run.status.success());
    let record = run_record(&kept);
    assert!(invented_outside_source(&record) > 0);
    assert!(record["metrics"].get("ignored_invented_px").is_none());
}
