//! The `homer view` page in a real browser: headless Chromium (Debian's package, WebGL through
//! SwiftShader) driven by playwright-core (tests/browser/view_page.js) opens the page for a model
//! `homer train` made on a generated scene, waits for the first frame with splats, then toggles
//! to the photograph and back. This test checks that the canvas drew splats (lit pixels over a
//! black background), that the toggle changed what is shown to the photograph of the start view,
//! that toggling back shows the render again, and that every request went to the homer server
//! (nothing from the network); it prints the load time (page open → first frame with splats).
//! Then the same model's `model.ply` must draw too, and a NeRF model without its path video must
//! show the command that makes one.
//!
//! Needs node, /usr/bin/chromium, playwright-core in .cache/playwright and the renderer in
//! .cache/viewer (scripts/setup.sh); without them it skips with a message, or fails where
//! HOMER_REQUIRE_BROWSER=1 (scripts/test.sh). HOMER_VIEW_SCREENSHOTS=PREFIX keeps the screenshots.

mod prompt_util;

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

use prompt_util::PromptProcess;

/// Runs tests/browser/view_page.js on `url` in `mode` and returns what it printed.
fn drive(
    url: &str,
    shots: &str,
    mode: &str,
    tools: &(std::path::PathBuf, std::path::PathBuf),
    log: &str,
) -> serde_json::Value {
    let (chromium, playwright) = tools;
    let page = Command::new("node")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/view_page.js"))
        .args([url, shots, mode])
        .env("PLAYWRIGHT_CORE", playwright)
        .env("CHROMIUM", chromium)
        .output()
        .unwrap();
    assert!(
        page.status.success(),
        "the page script failed:\n{}\nserver log:\n{log}",
        String::from_utf8_lossy(&page.stderr),
    );
    serde_json::from_slice(
        page.stdout
            .split(|&b| b == b'\n')
            .rfind(|l| l.starts_with(b"{"))
            .expect("the script prints its result"),
    )
    .unwrap()
}

#[test]
fn page_draws_the_splats_and_toggles_to_the_photograph_in_chromium() {
    let viewer = Path::new(env!("CARGO_MANIFEST_DIR")).join(".cache/viewer");
    let tools = prompt_util::browser_tools().and_then(|t| {
        homer::serve::view::ViewerAssets::locate(Some(&viewer))
            .map(|_| t)
            .map_err(|e| e.to_string())
    });
    let tools = match tools {
        Ok(t) => t,
        Err(why) if std::env::var("HOMER_REQUIRE_BROWSER").as_deref() == Ok("1") => {
            panic!("HOMER_REQUIRE_BROWSER=1 but the viewer's browser test cannot run: {why}")
        }
        Err(why) => {
            eprintln!("skipping the browser test of homer view: {why}");
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    prompt_util::scene(&scene, 160, 120);
    let train = dir.path().join("train");
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    let run = Command::new(env!("CARGO_BIN_EXE_homer"))
        .args([
            "--config",
            fast,
            "train",
            "--backend",
            "gs",
            "--steps",
            "60",
        ])
        .arg("--scene")
        .arg(&scene)
        .arg("--out")
        .arg(&train)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "homer train: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let server = PromptProcess::start_command(
        "view",
        &[
            train.join("model.spz").as_os_str(),
            OsStr::new("--scene"),
            scene.as_os_str(),
            OsStr::new("--assets"),
            viewer.as_os_str(),
        ],
        &dir.path().join("view.log"),
    );
    let shots = std::env::var("HOMER_VIEW_SCREENSHOTS")
        .unwrap_or_else(|_| dir.path().join("view-").to_string_lossy().into_owned());
    let seen = drive(&server.url, &shots, "full", &tools, &server.log_text());
    eprintln!(
        "homer view in headless Chromium (SwiftShader): page open → first frame with splats {} ms \
         (the page's own clock: {:.0} ms, model loaded {:.0} ms after the script started)",
        seen["load_ms"],
        seen["page_first_frame_ms"].as_f64().unwrap_or(f64::NAN),
        seen["page_model_ms"].as_f64().unwrap_or(f64::NAN)
    );
    assert!(seen["failed"].is_null(), "the page failed: {seen}");
    assert_eq!(
        seen["errors"].as_array().unwrap().len(),
        0,
        "page errors: {seen}"
    );
    for url in seen["requests"].as_array().unwrap() {
        let url = url.as_str().unwrap();
        assert!(
            // blob: and data: URLs are the page's own (Spark's workers, the test's decoding).
            url.starts_with(&server.url) || url.starts_with("data:") || url.starts_with("blob:"),
            "request to {url}"
        );
    }
    // Splats drawn: most of the canvas lit (the scene fills the view; the background is black).
    let lit = seen["canvas"]["lit"].as_f64().unwrap() / seen["canvas"]["total"].as_f64().unwrap();
    assert!(lit > 0.5, "only {lit:.3} of the canvas lit: {seen}");
    assert!(seen["lit_render"].as_f64().unwrap() > 0.5, "{seen}");
    // The toggle shows the start view's photograph: the screenshot changes, and matches the
    // photograph far better than the render does; toggling back shows the same render again.
    let start = seen["pose"].as_u64().unwrap();
    assert_eq!(seen["shown"].as_u64(), Some(start), "{seen}");
    let (changed, toggled, render, back) = (
        seen["diff_render_vs_toggled"].as_f64().unwrap(),
        seen["diff_toggled_vs_photo"].as_f64().unwrap(),
        seen["diff_render_vs_photo"].as_f64().unwrap(),
        seen["diff_render_vs_back"].as_f64().unwrap(),
    );
    assert!(
        changed > 3.0,
        "the toggle changed the frame by {changed:.2}: {seen}"
    );
    assert!(
        toggled < 3.0 && toggled < render / 2.0,
        "photo shown {toggled:.2} vs render {render:.2}"
    );
    assert!(back < 1.0, "toggling back differs by {back:.2}");
    let name = seen["views"][start as usize].as_str().unwrap();
    assert!(
        seen["status_photo"].as_str().unwrap().contains(name),
        "{seen}"
    );
    // The next training pose, with the photograph shown, shows its own photograph.
    let next = seen["next_pose"]["pose"].as_u64().unwrap();
    assert!(
        next != start && seen["next_pose"]["shown"].as_u64() == Some(next),
        "{seen}"
    );
    drop(server);

    // homer's lossless model.ply draws too (Spark reads the PLY as homer writes it).
    let ply = PromptProcess::start_command(
        "view",
        &[
            train.join("model.ply").as_os_str(),
            OsStr::new("--scene"),
            scene.as_os_str(),
            OsStr::new("--assets"),
            viewer.as_os_str(),
        ],
        &dir.path().join("ply.log"),
    );
    let seen = drive(
        &ply.url,
        &format!("{shots}ply-"),
        "load",
        &tools,
        &ply.log_text(),
    );
    assert!(
        seen["failed"].is_null() && seen["errors"].as_array().unwrap().is_empty(),
        "{seen}"
    );
    let lit = seen["canvas"]["lit"].as_f64().unwrap() / seen["canvas"]["total"].as_f64().unwrap();
    assert!(
        lit > 0.5,
        "model.ply: only {lit:.3} of the canvas lit: {seen}"
    );
    eprintln!("model.ply: first frame with splats {} ms", seen["load_ms"]);
    drop(ply);

    // A NeRF model without its path video: the page says which command makes it.
    let nerf = dir.path().join("nerf");
    std::fs::create_dir_all(&nerf).unwrap();
    let mut bytes = homer::field::nerf::model::MAGIC.to_vec();
    bytes.extend_from_slice(&[0u8; 64]);
    std::fs::write(nerf.join("model"), bytes).unwrap();
    let server = PromptProcess::start_command(
        "view",
        &[
            nerf.join("model").as_os_str(),
            OsStr::new("--assets"),
            viewer.as_os_str(),
        ],
        &dir.path().join("nerf.log"),
    );
    let seen = drive(&server.url, &shots, "text", &tools, &server.log_text());
    assert!(seen["errors"].as_array().unwrap().is_empty(), "{seen}");
    let text = seen["text"].as_str().unwrap();
    assert!(
        text.contains("homer render") && text.contains("--video"),
        "{seen}"
    );
    assert_eq!(seen["video_shown"], false);
}
