//! Videos and camera paths through the binary, on a generated scene, each video read back by an
//! independent decoder (ffprobe/ffmpeg, `video_util`): `homer train`'s `before_after.mp4`,
//! `homer render --path spiral|ellipse --video` (frame count, size, rate), the path's
//! `camera_path.json` rendered again to the same frames, a nerfstudio viewer file of keyframes
//! only at an odd render size (padded), and the bad inputs: no keyframes, a NaN matrix, an
//! unwritable video path, the old `--path N` — each a clear error naming the file, nothing left.

use std::path::Path;
use std::process::Command;

mod video_util;

fn homer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(args)
        .output()
        .expect("run homer")
}

fn ok(args: &[&str]) -> String {
    let out = homer(args);
    assert!(
        out.status.success(),
        "homer {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails(args: &[&str]) -> String {
    let out = homer(args);
    assert!(!out.status.success(), "homer {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

fn frames_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("frame_"))
        .collect();
    names.sort();
    names
}

#[test]
fn videos_and_camera_paths_render_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, run) = (dir.path().join("scene"), dir.path().join("run"));
    // An odd width: every video of this scene is padded to an even one.
    ok(&[
        "--set",
        "synth.test_views=2",
        "synth",
        "--out",
        &s(&scene),
        "--views",
        "5",
        "--width",
        "65",
        "--height",
        "48",
        "--objects",
        "0",
    ]);
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    // Ten splat steps on the scene into `out`, with `extra` train options.
    let train = |out: &Path, extra: &[&str]| {
        let (scene, out) = (s(&scene), s(out));
        let mut args = vec![
            "--config",
            fast,
            "--set",
            "gs.init_random_count=300",
            "train",
            "--scene",
            &scene,
            "--out",
            &out,
            "--steps",
            "10",
        ];
        args.extend_from_slice(extra);
        ok(&args);
    };
    train(&run, &[]);
    // The training views beside their renders, one a frame at 10 fps, in capture order.
    let before_after = run.join("before_after.mp4");
    assert!(before_after.is_file());
    if let Some(p) = video_util::probe(&before_after) {
        assert_eq!(
            (p.codec.as_str(), p.frames, p.width, p.height),
            ("h264", 5, 130, 48)
        );
        assert!((p.fps - 10.0).abs() < 1e-9, "{}", p.fps);
    }
    if let Some(decoded) = video_util::decode(&before_after) {
        // The left half of the first frame is the first training view as captured.
        let first = image::open(scene.join("images_4").join("train_000.png"))
            .unwrap()
            .to_rgb8();
        let err = video_util::mean_abs_diff(&decoded[0], &first);
        assert!(err < 8.0, "left half differs from the capture: {err:.1}");
    }
    let run_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(run_json["metrics"]["before_after_video"]["frames"], 5);
    let page = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(
        page.contains("<video src=\"before_after.mp4\""),
        "report lacks the video"
    );
    // `--no-video`: the same run without the video, the record saying it was skipped.
    let quiet = dir.path().join("run_no_video");
    train(&quiet, &["--no-video"]);
    assert!(quiet.join("model.ply").is_file());
    assert!(!quiet.join("before_after.mp4").exists());
    let quiet_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(quiet.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        quiet_json["metrics"]["before_after_video"]["skipped"],
        "--no-video"
    );
    let quiet_page = std::fs::read_to_string(quiet.join("report.html")).unwrap();
    assert!(!quiet_page.contains("before_after.mp4"));

    let model = s(&run.join("model.ply"));
    // A spiral of 7 frames at 24 fps.
    let spiral = dir.path().join("spiral");
    let spiral_mp4 = dir.path().join("videos").join("spiral.mp4");
    let printed = ok(&[
        "render",
        "--model",
        &model,
        "--scene",
        &s(&scene),
        "--out",
        &s(&spiral),
        "--path",
        "spiral",
        "--frames",
        "7",
        "--fps",
        "24",
        "--video",
        &s(&spiral_mp4),
    ]);
    assert!(printed.contains("7 frames"), "{printed}");
    assert_eq!(frames_in(&spiral).len(), 7);
    assert!(!spiral.join("preview.gif").exists(), "a GIF beside a video");
    if let Some(p) = video_util::probe(&spiral_mp4) {
        assert_eq!((p.frames, p.width, p.height), (7, 66, 48));
        assert!((p.fps - 24.0).abs() < 1e-9, "{}", p.fps);
    }
    // The path as rendered renders again from its JSON to the same frames.
    let again = dir.path().join("again");
    ok(&[
        "render",
        "--model",
        &model,
        "--out",
        &s(&again),
        "--camera-path",
        &s(&spiral.join("camera_path.json")),
    ]);
    assert_eq!(frames_in(&again), frames_in(&spiral));
    for name in frames_in(&spiral) {
        let a = homer::image::load_rgb(&spiral.join(&name)).unwrap();
        let b = homer::image::load_rgb(&again.join(&name)).unwrap();
        assert_eq!(a.as_raw(), b.as_raw(), "{name}");
    }
    // Without --video a path still gets its GIF preview; --seconds × --fps sets the count.
    let ellipse = dir.path().join("ellipse");
    ok(&[
        "render",
        "--model",
        &model,
        "--scene",
        &s(&scene),
        "--out",
        &s(&ellipse),
        "--path",
        "ellipse",
        "--seconds",
        "0.5",
        "--fps",
        "8",
    ]);
    assert_eq!(frames_in(&ellipse).len(), 4);
    assert!(ellipse.join("preview.gif").is_file());

    // A nerfstudio viewer file: keyframes only (its `matrix` rows, OpenGL axes), an odd render
    // size, fps × seconds frames, the extra fields the viewer writes.
    let pose = homer::scene::Scene::load(&scene, &Default::default())
        .unwrap()
        .views[0]
        .cam_to_world;
    let m = homer::scene::nerfstudio::pose_to_opengl(&pose);
    let mut moved = m;
    moved[0][3] += 0.05;
    let flat = |m: &[[f64; 4]; 4]| serde_json::json!(m.iter().flatten().collect::<Vec<_>>());
    let viewer_file = serde_json::json!({
        "default_fov": 50.0, "default_transition_sec": 2.0,
        "keyframes": [
            {"matrix": flat(&m), "fov": 50.0, "aspect": 1.5, "override_transition_enabled": false, "override_transition_sec": null},
            {"matrix": flat(&moved), "fov": 55.0, "aspect": 1.5, "override_transition_enabled": false, "override_transition_sec": null}
        ],
        "camera_type": "perspective", "render_height": 47, "render_width": 71, "fps": 10,
        "seconds": 1.2, "is_cycle": false, "smoothness_value": 0.5, "camera_path": []
    });
    let ns_file = dir.path().join("viewer_path.json");
    std::fs::write(&ns_file, viewer_file.to_string()).unwrap();
    let ns_out = dir.path().join("ns");
    let ns_mp4 = dir.path().join("ns.mp4");
    ok(&[
        "render",
        "--model",
        &model,
        "--out",
        &s(&ns_out),
        "--camera-path",
        &s(&ns_file),
        "--video",
        &s(&ns_mp4),
    ]);
    assert_eq!(frames_in(&ns_out).len(), 12);
    let frame = homer::image::load_rgb(&ns_out.join("frame_00000.png")).unwrap();
    assert_eq!(frame.dimensions(), (71, 47));
    if let Some(p) = video_util::probe(&ns_mp4) {
        assert_eq!((p.frames, p.width, p.height), (12, 72, 48));
        assert!((p.fps - 10.0).abs() < 1e-9);
    }
    // Its camera_path.json now holds the 12 interpolated frames.
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ns_out.join("camera_path.json")).unwrap())
            .unwrap();
    assert_eq!(written["camera_path"].as_array().unwrap().len(), 12);
    assert_eq!(written["keyframes"].as_array().unwrap().len(), 2);

    // Bad input: a clear error naming the file, no output folder, no video.
    let bad_out = dir.path().join("bad_out");
    let bad_mp4 = dir.path().join("bad.mp4");
    let empty = dir.path().join("empty_path.json");
    std::fs::write(
        &empty,
        r#"{"render_width": 64, "render_height": 48, "fps": 30, "seconds": 2, "keyframes": [], "camera_path": []}"#,
    )
    .unwrap();
    let err = fails(&[
        "render",
        "--model",
        &model,
        "--out",
        &s(&bad_out),
        "--camera-path",
        &s(&empty),
        "--video",
        &s(&bad_mp4),
    ]);
    assert!(
        err.contains("empty_path.json") && err.contains("no keyframes"),
        "{err}"
    );
    // Python's json module writes NaN as a bare `NaN`, which is not JSON.
    let nan = dir.path().join("nan_path.json");
    std::fs::write(
        &nan,
        r#"{"render_width": 64, "render_height": 48, "fps": 30, "seconds": 1,
            "camera_path": [{"camera_to_world": [1,0,0,0, 0,NaN,0,0, 0,0,1,0, 0,0,0,1], "fov": 50, "aspect": 1.3}]}"#,
    )
    .unwrap();
    let err = fails(&[
        "render",
        "--model",
        &model,
        "--out",
        &s(&bad_out),
        "--camera-path",
        &s(&nan),
        "--video",
        &s(&bad_mp4),
    ]);
    assert!(
        err.contains("nan_path.json") && err.contains("line 2"),
        "{err}"
    );
    let nan_string = dir.path().join("nan_string.json");
    std::fs::write(
        &nan_string,
        r#"{"render_width": 64, "render_height": 48,
            "camera_path": [{"camera_to_world": [1,0,0,0, 0,"NaN",0,0, 0,0,1,0, 0,0,0,1], "fov": 50}]}"#,
    )
    .unwrap();
    let err = fails(&[
        "render",
        "--model",
        &model,
        "--out",
        &s(&bad_out),
        "--camera-path",
        &s(&nan_string),
    ]);
    assert!(
        err.contains("nan_string.json") && err.contains("camera_path[0].camera_to_world"),
        "{err}"
    );
    // A video path under a file cannot be written: said before anything is rendered.
    std::fs::write(dir.path().join("a_file"), b"x").unwrap();
    let unwritable = dir.path().join("a_file").join("v.mp4");
    let err = fails(&[
        "render",
        "--model",
        &model,
        "--scene",
        &s(&scene),
        "--out",
        &s(&bad_out),
        "--path",
        "interp",
        "--frames",
        "3",
        "--video",
        &s(&unwritable),
    ]);
    assert!(err.contains(&s(&unwritable)), "{err}");
    let err = fails(&[
        "render",
        "--model",
        &model,
        "--scene",
        &s(&scene),
        "--out",
        &s(&bad_out),
        "--video",
        &s(&unwritable),
    ]);
    assert!(err.contains(&s(&unwritable)), "{err}");
    assert!(
        !bad_out.exists(),
        "a failed render left {}",
        bad_out.display()
    );
    assert!(!bad_mp4.exists());
    // The old spelling says the new one.
    let err = fails(&[
        "render",
        "--model",
        &model,
        "--scene",
        &s(&scene),
        "--out",
        &s(&bad_out),
        "--path",
        "3",
    ]);
    assert!(err.contains("--path interp --frames 3"), "{err}");
    assert!(!bad_out.exists());
}
