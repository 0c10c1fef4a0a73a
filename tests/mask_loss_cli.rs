//! `gs.mask_loss` end to end: `homer train --prompts` removes the object, hands the trainer the
//! filled pixels, and with `l1+lpips` the LPIPS term trains the training views' fills (the run
//! record says how many and which loss); without the LPIPS weights the run stops with an error
//! naming the setting, not a silent L1.

use std::path::Path;

mod removal_util;
use removal_util::{scene_and_prompts, train_removed as train};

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
    let (scene, prompts, train_views) = scene_and_prompts(dir.path(), 1);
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
