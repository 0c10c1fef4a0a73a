//! `homer prompt` through the binary: it prints its address (port 0: any free port), Remove on
//! the page runs what `homer remove` runs (inpainted views, masks, report.json under --out, the
//! report served to the page), and bad set-ups fail before serving with a clear message.

mod prompt_util;

use std::ffi::OsStr;
use std::process::Command;
use std::time::Duration;

use prompt_util::{PromptProcess, get, post_json, q, wait_job};

#[test]
fn remove_from_the_page_writes_what_homer_remove_writes() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let synth = prompt_util::scene(&scene_dir, 192, 144);
    let out = dir.path().join("out");
    let server = PromptProcess::start(
        &[
            OsStr::new("--scene"),
            scene_dir.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
        ],
        &dir.path().join("prompt.log"),
    );
    assert!(
        server.addr.ip().is_loopback(),
        "binds to 127.0.0.1 by default"
    );
    let a = server.addr;
    let prompts = prompt_util::prompts_for(&synth);
    let body = serde_json::to_string(&prompts).unwrap();
    let started = post_json(a, "/api/remove", &body);
    assert_eq!(started.status, 202, "{}", started.text());
    assert_eq!(
        post_json(a, "/api/remove", &body).status,
        409,
        "one removal at a time"
    );
    let id = started.json()["job"].as_u64().unwrap();
    let job = wait_job(a, id, Duration::from_secs(300));
    assert_eq!(job["state"], "done", "{job}\n{}", server.log_text());

    let names: Vec<String> = get(a, "/api/scene").json()["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["name"].as_str().unwrap().to_string())
        .collect();
    let inpainted = job["result"]["inpainted"].as_array().unwrap();
    assert_eq!(inpainted.len(), names.len());
    for entry in inpainted {
        let path = entry["path"].as_str().unwrap();
        assert!(out.join(path).is_file(), "{path}");
        let served = get(a, &format!("/out/{path}"));
        let img = image::load_from_memory(&served.body).unwrap();
        assert_eq!((img.width(), img.height()), (192, 144));
    }
    for name in &names {
        let mask_name = std::path::Path::new(name).with_extension("png");
        assert!(out.join("masks/union").join(&mask_name).is_file());
    }
    let report = get(
        a,
        &format!("/out/{}", job["result"]["report"].as_str().unwrap()),
    )
    .json();
    assert_eq!(report["command"], "remove");
    assert!(out.join("masks/summary.json").is_file());
    // The inpainted source view differs from the original inside the object, as a removal must.
    let src = names.iter().position(|n| *n == prompts.view).unwrap();
    let before = get(a, &format!("/api/image?view={}", q(&names[src]))).body;
    let after = get(
        a,
        &format!("/out/{}", inpainted[src]["path"].as_str().unwrap()),
    )
    .body;
    assert_ne!(before, after);
}

#[test]
fn bad_setups_fail_before_serving() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    prompt_util::scene(&scene_dir, 64, 48);
    let wrong = dir.path().join("wrong.json");
    std::fs::write(
        &wrong,
        r#"{"view": "nope.png", "objects": [{"points": [[1, 1]]}]}"#,
    )
    .unwrap();
    let (o, o2, missing) = (
        dir.path().join("o"),
        dir.path().join("o2"),
        dir.path().join("missing"),
    );
    let cases: Vec<(Vec<&OsStr>, &str)> = vec![
        (
            vec![
                OsStr::new("--scene"),
                scene_dir.as_os_str(),
                OsStr::new("--out"),
                scene_dir.as_os_str(),
            ],
            "inside the scene",
        ),
        (
            vec![
                OsStr::new("--scene"),
                scene_dir.as_os_str(),
                OsStr::new("--out"),
                o.as_os_str(),
                OsStr::new("--prompts"),
                wrong.as_os_str(),
            ],
            "nope.png",
        ),
        (vec![OsStr::new("--scene"), missing.as_os_str()], "missing"),
        (
            vec![
                OsStr::new("--scene"),
                scene_dir.as_os_str(),
                OsStr::new("--out"),
                o2.as_os_str(),
                OsStr::new("--host"),
                OsStr::new("256.1.1.1"),
            ],
            "cannot listen",
        ),
    ];
    for (args, needle) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_homer"))
            .arg("prompt")
            .args(&args)
            .args(["--port", "0"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(
            err.contains(needle),
            "{args:?}: `{err}` should mention `{needle}`"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// Another address than the loopback only when `--host` asks, and then with a warning that the
/// page has no login (issue 28).
#[test]
fn another_host_is_served_only_when_asked_and_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    prompt_util::scene(&scene_dir, 64, 48);
    let out = dir.path().join("out");
    let server = PromptProcess::start(
        &[
            OsStr::new("--scene"),
            scene_dir.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
            OsStr::new("--host"),
            OsStr::new("0.0.0.0"),
        ],
        &dir.path().join("prompt.log"),
    );
    assert!(server.addr.ip().is_unspecified(), "{}", server.addr);
    // The warning is logged before the address is printed.
    let log = server.log_text();
    assert!(
        log.contains("anyone who can reach this address can use the page"),
        "{log}"
    );
}
