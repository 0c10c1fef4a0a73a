//! The `homer prompt` page in a real browser: headless Chromium (Debian's package) driven by
//! playwright-core (tests/browser/prompt_page.js) loads the page served by the binary, drags a
//! box and clicks a point on a generated scene's object, right-clicks a keep point and undoes
//! it, waits for the overlay after each change, presses Propagate, Save and Remove. This test then
//! checks the saved prompt file (the box and point where they were drawn, in the prompt file's
//! pixel convention; no keep point) and the masks it produces: `homer masks --prompts` on the
//! saved file gives exactly the masks the page showed, and they match the scene's true masks.
//!
//! Needs node, /usr/bin/chromium and playwright-core in .cache/playwright (scripts/setup.sh);
//! without them it skips with a message, or fails where HOMER_REQUIRE_BROWSER=1 (scripts/test.sh).
//! HOMER_PROMPT_SIZE=WxH sets the view size (for timing), HOMER_PROMPT_CLICKS=N adds N timed
//! clicks, HOMER_PROMPT_SCREENSHOT=PATH keeps the screenshot.

mod prompt_util;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use homer::homm::{ObjectPrompt, Prompts};
use homer::image::Mask;
use homer::scene::Split;
use prompt_util::{PromptProcess, get, q};

#[test]
fn page_marks_propagates_and_saves_in_chromium() {
    let (chromium, playwright) = match prompt_util::browser_tools() {
        Ok(t) => t,
        Err(why) if std::env::var("HOMER_REQUIRE_BROWSER").as_deref() == Ok("1") => {
            panic!("HOMER_REQUIRE_BROWSER=1 but the browser test cannot run: {why}")
        }
        Err(why) => {
            eprintln!("skipping the browser test of homer prompt: {why}");
            return;
        }
    };
    let (width, height) = std::env::var("HOMER_PROMPT_SIZE")
        .ok()
        .and_then(|s| {
            let (w, h) = s.split_once('x')?;
            Some((w.parse().ok()?, h.parse().ok()?))
        })
        .unwrap_or((320u32, 240u32));
    let extra_clicks: u32 = std::env::var("HOMER_PROMPT_CLICKS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);

    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let synth = prompt_util::scene(&scene_dir, width, height);
    let out = dir.path().join("out");
    // The configured segmenter on both sides (`auto`: SAM where set-up fetched it, as in CI):
    // the page's masks must equal `homer masks`' pixel for pixel, because the page calls the
    // pipeline's own source-view and propagation functions.
    let server = PromptProcess::start(
        &[
            OsStr::new("--scene"),
            scene_dir.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
        ],
        &dir.path().join("prompt.log"),
    );

    // What a person would mark on the view showing the object: its box, a point at its centre
    // (a pixel centre, +0.5), and a keep point in a corner outside the box.
    let expected = prompt_util::prompts_for(&synth);
    let view = synth
        .views
        .iter()
        .find(|v| v.name == expected.view)
        .unwrap();
    let truth = &view.object_masks[0];
    let bbox = ObjectPrompt::from_mask(truth).unwrap().bbox.unwrap();
    let (cx, cy) = truth.eroded(2).centroid().unwrap();
    let point = [cx.floor() + 0.5, cy.floor() + 0.5];
    assert!(truth.get(point[0] as i64, point[1] as i64));
    let keep = if bbox[0] > 8.0 {
        [3.5, 3.5]
    } else {
        [width as f64 - 3.5, height as f64 - 3.5]
    };
    // A prompt file on disk for "Open file…": the scene's own prompt for that view.
    let open_file = dir.path().join("from_disk.json");
    expected.save(&open_file).unwrap();
    let marks = serde_json::json!({
        "view": expected.view, "box": bbox, "point": point, "keep": keep,
        "extra_clicks": extra_clicks, "open_file": open_file,
    });
    let screenshot = std::env::var("HOMER_PROMPT_SCREENSHOT")
        .map(PathBuf::from)
        .unwrap_or_else(|_| dir.path().join("prompt.png"));
    let run = Command::new("node")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/prompt_page.js"))
        .arg(&server.url)
        .arg(marks.to_string())
        .arg(&screenshot)
        .env("PLAYWRIGHT_CORE", &playwright)
        .env("CHROMIUM", &chromium)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "the page script failed:\n{}\nserver log:\n{}",
        String::from_utf8_lossy(&run.stderr),
        server.log_text()
    );
    let seen: serde_json::Value = serde_json::from_slice(
        run.stdout
            .split(|&b| b == b'\n')
            .rfind(|l| l.starts_with(b"{"))
            .expect("the script prints its result"),
    )
    .unwrap();
    eprintln!(
        "{width}×{height}: prepare {}\n{}",
        seen["prepare"],
        serde_json::to_string_pretty(&seen["overlay_ms"]).unwrap()
    );
    assert_eq!(
        seen["errors"].as_array().unwrap().len(),
        0,
        "page errors: {seen}"
    );
    assert_eq!(seen["view"], expected.view.as_str());
    assert_eq!(
        seen["overlay_pixels"],
        width as u64 * height as u64,
        "the canvas holds the full view"
    );
    let train = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .count();
    assert_eq!(
        seen["view_thumbnails"], train as u64,
        "a thumbnail per view"
    );
    assert_eq!(
        seen["mask_thumbnails"], train as u64,
        "a mask thumbnail per view"
    );
    assert_eq!(seen["source_marked"], 1);
    assert_eq!(
        seen["stale"],
        serde_json::json!([false, true, false]),
        "stale marker after propagating, after a click, after undo"
    );
    assert!(
        seen["status_after_save"]
            .as_str()
            .unwrap()
            .contains("prompts.json"),
        "{seen}"
    );

    assert!(
        seen["status_after_load"]
            .as_str()
            .unwrap()
            .contains("1 object(s) on"),
        "{seen}"
    );
    assert!(
        seen["status_after_open"]
            .as_str()
            .unwrap()
            .starts_with("loaded from_disk.json: 1 object(s)"),
        "{seen}"
    );

    // Remove ran `homer remove`'s path: before/after for every view, the report linked.
    assert_eq!(seen["compare_views"], train as u64);
    assert_eq!(seen["report_href"], "/out/report.json");
    assert!(
        seen["after_src"]
            .as_str()
            .unwrap()
            .starts_with("/out/inpainted/")
    );
    assert!(out.join("report.json").is_file() && out.join("inpainted").is_dir());
    // No model was trained: the page says how to train on the removal and open `homer view`.
    let next = seen["next_3d"].as_str().unwrap_or_default();
    assert!(
        next.contains("homer train") && next.contains("homer view") && next.contains("--prompts"),
        "{seen}"
    );

    // The saved prompt file: the drawn box and point, in image pixels, the keep point undone.
    let saved = Prompts::load(&out.join("prompts.json")).unwrap();
    assert_eq!(saved.view, expected.view);
    assert_eq!(saved.objects.len(), 1);
    assert!(
        saved.keep_points.is_empty(),
        "the undone keep point is gone: {saved:?}"
    );
    // One CSS pixel in image pixels: how far a pointer position can be off after rounding.
    let c = &seen["canvas"];
    let px = c["cw"].as_f64().unwrap() / c["width"].as_f64().unwrap();
    let got_box = saved.objects[0].bbox.expect("a box");
    for i in 0..4 {
        assert!(
            (got_box[i] - bbox[i]).abs() <= px + 1e-6,
            "box {got_box:?} vs drawn {bbox:?}"
        );
    }
    let got = saved.objects[0].points.as_slice();
    assert_eq!(got.len(), 1, "{got:?}");
    assert!(
        (got[0][0] - point[0]).abs() <= px / 2.0 + 1e-6
            && (got[0][1] - point[1]).abs() <= px / 2.0 + 1e-6,
        "point {:?} vs clicked {point:?}",
        got[0]
    );
    assert_eq!(
        (got[0][0].floor(), got[0][1].floor()),
        (point[0].floor(), point[1].floor()),
        "the click lands in the pixel clicked"
    );

    // The masks the saved file produces: `homer masks` gives what the page showed, and they
    // match the scene's own masks.
    let masks_out = dir.path().join("masks_run");
    let status = Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(["masks", "--evaluate", "--scene"])
        .arg(&scene_dir)
        .arg("--prompts")
        .arg(out.join("prompts.json"))
        .arg("--out")
        .arg(&masks_out)
        .status()
        .unwrap();
    assert!(status.success());
    let scene_info = get(server.addr, "/api/scene").json();
    if std::env::var_os("HOMER_REQUIRE_ORT").is_some() {
        // Set-up fetched SAM (scripts/test.sh): the comparison is the learned segmenter's.
        assert_eq!(scene_info["segmenter"], "sam", "{scene_info}");
    }
    let names: Vec<String> = scene_info["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["name"].as_str().unwrap().to_string())
        .collect();
    for name in &names {
        let file = Path::new(name).with_extension("png");
        let from_cli =
            homer::image::load_mask(&masks_out.join("masks/union").join(&file), None).unwrap();
        let shown = get(server.addr, &format!("/api/mask?view={}&kind=png", q(name)));
        let shown = Mask::from_gray(&image::load_from_memory(&shown.body).unwrap().to_luma8());
        assert_eq!(
            from_cli, shown,
            "view {name}: the page's mask and homer masks' differ"
        );
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(masks_out.join("masks/summary.json")).unwrap(),
    )
    .unwrap();
    let mean = summary["evaluation"]["mean"].as_f64().unwrap();
    eprintln!("IoU of the saved prompts' masks against the scene's: mean {mean:.3}");
    assert!(mean > 0.8, "mean IoU {mean}");

    let shot = image::open(&screenshot).unwrap();
    assert_eq!(shot.width(), 1400);
}
