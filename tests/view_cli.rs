//! `homer view` without a browser: bad models (truncated, wrong magic, wrong size, missing) are
//! refused before any server starts, each error naming the file; a missing renderer cache says to
//! run set-up; and the server, on a generated scene and a model `homer train` made, serves the
//! model byte for byte, the scene's poses as three.js cameras, the photographs, the renderer's
//! files from the cache folder only, and a NeRF's path video or the command that makes one. The
//! renderer folder is a stand-in here (two stub files), so this test needs no npm.

mod prompt_util;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use homer::scene::{LoadOptions, Scene};
use prompt_util::{PromptProcess, get, request, send};

fn homer(args: &[&OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(args)
        .output()
        .expect("run homer")
}

/// A generated scene and a splat model trained on it for a few steps (a second on 2 cores).
fn scene_and_model(dir: &Path) -> (PathBuf, PathBuf) {
    let scene = dir.join("scene");
    prompt_util::scene(&scene, 96, 72);
    let out = dir.join("train");
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    let run = homer(&[
        OsStr::new("--config"),
        OsStr::new(fast),
        OsStr::new("train"),
        OsStr::new("--backend"),
        OsStr::new("gs"),
        OsStr::new("--scene"),
        scene.as_os_str(),
        OsStr::new("--out"),
        out.as_os_str(),
        OsStr::new("--steps"),
        OsStr::new("30"),
    ]);
    assert!(
        run.status.success(),
        "homer train: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    (scene, out)
}

/// A stand-in for the fetched renderer: the two entry files the server checks for, and a secret
/// next to the folder that no request may reach.
fn stub_assets(dir: &Path) -> PathBuf {
    let root = dir.join("viewer");
    for (rel, text) in [
        (
            "node_modules/three/build/three.module.js",
            "export const THREE = 1;",
        ),
        (
            "node_modules/@sparkjsdev/spark/dist/spark.module.min.js",
            "export const SPARK = 1;",
        ),
    ] {
        std::fs::create_dir_all(root.join(rel).parent().unwrap()).unwrap();
        std::fs::write(root.join(rel), text).unwrap();
    }
    std::fs::write(dir.join("secret.txt"), "no").unwrap();
    root
}

fn refused(args: &[&OsStr]) -> String {
    let out = homer(args);
    assert!(!out.status.success(), "homer {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_models_and_a_missing_renderer_are_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let (_scene, train) = scene_and_model(dir.path());
    let assets = stub_assets(dir.path());
    let spz = std::fs::read(train.join("model.spz")).unwrap();
    let ply = std::fs::read(train.join("model.ply")).unwrap();
    let bad = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let cases: Vec<(PathBuf, &str)> = vec![
        (bad("half.spz", &spz[..spz.len() / 2]), "spz"),
        (
            bad("magic.spz", b"PK\x03\x04 this is a zip, not a splat file"),
            "not a PLY",
        ),
        (bad("odd.splat", &[7u8; 32 * 10 + 5]), "splat"),
        (bad("short.ply", &ply[..ply.len() - 100]), "short.ply"),
        (bad("empty.spz", b""), "empty.spz"),
        (dir.path().join("nowhere.spz"), "no such file"),
    ];
    for (path, what) in &cases {
        let err = refused(&[
            OsStr::new("view"),
            path.as_os_str(),
            OsStr::new("--assets"),
            assets.as_os_str(),
            OsStr::new("--port"),
            OsStr::new("0"),
        ]);
        assert!(
            err.contains(&path.display().to_string()) && err.contains(what),
            "{}: {err}",
            path.display()
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // A good model but no renderer: the error says how to fetch it.
    let empty = dir.path().join("no-viewer");
    std::fs::create_dir_all(&empty).unwrap();
    let err = refused(&[
        OsStr::new("view"),
        train.join("model.spz").as_os_str(),
        OsStr::new("--assets"),
        empty.as_os_str(),
    ]);
    assert!(
        err.contains("scripts/setup.sh") && err.contains("no-viewer"),
        "{err}"
    );
    // A start view the scene does not have.
    let err = refused(&[
        OsStr::new("view"),
        train.join("model.spz").as_os_str(),
        OsStr::new("--scene"),
        dir.path().join("scene").as_os_str(),
        OsStr::new("--start"),
        OsStr::new("nope.png"),
        OsStr::new("--assets"),
        assets.as_os_str(),
    ]);
    assert!(err.contains("nope.png"), "{err}");
}

#[test]
fn the_server_serves_the_model_poses_photos_and_only_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    let (scene_dir, train) = scene_and_model(dir.path());
    let assets = stub_assets(dir.path());
    let model = train.join("model.spz");
    let server = PromptProcess::start_command(
        "view",
        &[
            model.as_os_str(),
            OsStr::new("--scene"),
            scene_dir.as_os_str(),
            OsStr::new("--assets"),
            assets.as_os_str(),
        ],
        &dir.path().join("view.log"),
    );
    let addr = server.addr;
    let page = get(addr, "/");
    assert_eq!(page.status, 200);
    assert!(page.text().contains("importmap") && page.text().contains("/view.js"));
    let info = get(addr, "/api/view").json();
    let (splats, _) = homer::field::gs::export::load_model(&model).unwrap();
    assert_eq!(info["model"]["kind"], "splats");
    assert_eq!(info["model"]["format"], "spz");
    assert_eq!(info["model"]["splats"], splats.len() as u64);
    // The model goes out as it is on disk; other formats' names are not there.
    let bytes = get(addr, "/model.spz");
    assert_eq!(bytes.status, 200);
    assert!(bytes.body == std::fs::read(&model).unwrap());
    assert_eq!(get(addr, "/model.ply").status, 404);

    // Every scene view, as a three.js camera: −z of the matrix is the pose's forward, +y its
    // image up (−y of homer's camera), the translation its centre.
    let scene = Scene::load(&scene_dir, &LoadOptions::default()).unwrap();
    let views = info["views"].as_array().unwrap();
    assert_eq!(views.len(), scene.views.len());
    let start = info["start"].as_u64().unwrap() as usize;
    assert_eq!(views[start]["split"], "train");
    for (v, view) in views.iter().zip(&scene.views) {
        assert_eq!(v["name"], view.name.as_str());
        let m: Vec<f64> = serde_json::from_value(v["matrix"].clone()).unwrap();
        let r = view.cam_to_world.rotation;
        let t = view.cam_to_world.translation;
        for k in 0..3 {
            assert!((m[8 + k] + r[(k, 2)]).abs() < 1e-9, "forward {}", view.name);
            assert!((m[4 + k] + r[(k, 1)]).abs() < 1e-9, "up {}", view.name);
            assert!((m[k] - r[(k, 0)]).abs() < 1e-9, "right {}", view.name);
            assert!((m[12 + k] - t[k]).abs() < 1e-9, "centre {}", view.name);
        }
        let cam = scene.camera(view);
        let fov = 2.0 * (cam.height as f64 / (2.0 * cam.fy())).atan().to_degrees();
        assert!((v["fov_y_deg"].as_f64().unwrap() - fov).abs() < 1e-9);
        assert!(v["focus"].as_f64().unwrap() > 0.0);
    }
    // The photograph of the start view, at the scene's image size, where the JSON says.
    let url = views[start]["photo"].as_str().unwrap();
    assert_eq!(url, format!("/photo?view={start}"));
    let photo = get(addr, url);
    assert_eq!(photo.status, 200);
    assert_eq!(photo.header("Content-Type"), Some("image/jpeg"));
    let decoded = image::load_from_memory(&photo.body).unwrap();
    let cam = scene.camera(&scene.views[start]);
    assert_eq!((decoded.width(), decoded.height()), (cam.width, cam.height));
    assert_eq!(get(addr, "/photo?view=99").status, 404);
    assert_eq!(get(addr, "/photo?view=x").status, 400);

    // The renderer's files come from the cache folder, as JavaScript; nothing outside it.
    let three = get(addr, "/vendor/three/build/three.module.js");
    assert_eq!(three.status, 200);
    assert_eq!(three.text(), "export const THREE = 1;");
    assert!(
        three
            .header("Content-Type")
            .unwrap()
            .starts_with("text/javascript")
    );
    assert_eq!(
        get(addr, "/vendor/spark/dist/spark.module.min.js").status,
        200
    );
    for bad in [
        "/vendor/three/../../../secret.txt",
        "/vendor/three/%2e%2e/%2e%2e/%2e%2e/secret.txt",
        "/vendor/spark//etc/passwd",
    ] {
        let r = send(
            addr,
            format!("GET {bad} HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes(),
        );
        assert!(r.status == 400 || r.status == 404, "{bad}: {}", r.status);
        assert!(!r.text().contains("no\n") && r.text() != "no");
    }
    assert_eq!(get(addr, "/vendor/three/missing.js").status, 404);
    assert_eq!(get(addr, "/video").status, 404);
    // The server's rules are the prompt page's: GET only here, the Host guard.
    assert_eq!(
        request(addr, "POST", "/api/view", Some("application/json"), b"{}").status,
        405
    );
    let foreign = send(
        addr,
        b"GET /api/view HTTP/1.1\r\nHost: evil.example:80\r\n\r\n",
    );
    assert_eq!(foreign.status, 403);
}

#[test]
fn a_nerf_model_plays_its_path_video_or_says_how_to_make_it() {
    let dir = tempfile::tempdir().unwrap();
    let assets = stub_assets(dir.path());
    let nerf = dir.path().join("run");
    std::fs::create_dir_all(nerf.join("renders")).unwrap();
    // The NeRF model's magic is all `homer view` reads of it.
    let model = nerf.join("model");
    let mut bytes = homer::field::nerf::model::MAGIC.to_vec();
    bytes.extend_from_slice(&[0u8; 64]);
    std::fs::write(&model, bytes).unwrap();
    let start = |log: &str| {
        PromptProcess::start_command(
            "view",
            &[
                model.as_os_str(),
                OsStr::new("--assets"),
                assets.as_os_str(),
            ],
            &dir.path().join(log),
        )
    };
    {
        let server = start("a.log");
        let info = get(server.addr, "/api/view").json();
        assert_eq!(info["model"]["kind"], "nerf");
        assert!(info["model"]["video"].is_null());
        let hint = info["model"]["hint"].as_str().unwrap();
        assert!(
            hint.contains("homer render") && hint.contains("--video"),
            "{hint}"
        );
        assert_eq!(get(server.addr, "/video").status, 404);
    }
    let video = b"\x00\x00\x00\x18ftypmp42 not really a video".to_vec();
    std::fs::write(nerf.join("renders/path.mp4"), &video).unwrap();
    let server = start("b.log");
    let info = get(server.addr, "/api/view").json();
    assert_eq!(info["model"]["video"], "/video");
    let got = get(server.addr, "/video");
    assert_eq!(got.header("Content-Type"), Some("video/mp4"));
    assert!(got.body == video);
}
