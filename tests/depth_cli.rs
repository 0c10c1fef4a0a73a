//! `homer render --outputs rgb,depth` and the depth preview of `homer train`'s report.
//!
//! Splats: a hand-made model of two splats in front of a generated scene's test camera, one at
//! z = 2 and one at z = 5 (in that camera's frame), rendered with depth. The 16-bit file must read
//! back as 16-bit, its record must state the scale, the values at each splat's centre must be its
//! depth times that scale, nearer smaller than farther, and an empty corner 0; `--depth-scale`
//! changes the numbers, `--outputs depth` leaves the colour frames out, an unknown output is
//! refused by name, and `homer eval` still pairs the colour frames with their ground truth.
//! NeRF: a tiny model trained a few steps writes one test view's depth for its report, and
//! `homer render` writes a NeRF's depth the same way.

use std::path::Path;
use std::process::Command;

use homer::field::gs::sh;
use homer::field::gs::splats::{SplatInit, Splats, logit};
use homer::image::depth::load_depth16;
use homer::scene::{LoadOptions, Scene, Split};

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

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A generated scene without objects: 6 training and 2 test views of `w`×`h`.
fn scene(dir: &Path, w: u32, h: u32) -> std::path::PathBuf {
    let scene = dir.join("scene");
    let (w, h) = (w.to_string(), h.to_string());
    ok(&[
        "--set",
        "synth.test_views=2",
        "synth",
        "--out",
        &s(&scene),
        "--views",
        "6",
        "--width",
        &w,
        "--height",
        &h,
        "--objects",
        "0",
    ]);
    scene
}

/// Reads a depth PNG as it is stored: 16-bit grey, raw values.
fn raw16(p: &Path) -> ::image::ImageBuffer<::image::Luma<u16>, Vec<u16>> {
    match ::image::open(p).unwrap() {
        ::image::DynamicImage::ImageLuma16(g) => g,
        other => panic!("{} is {:?}, not 16-bit grey", p.display(), other.color()),
    }
}

#[test]
fn splat_depth_files_hold_each_surfaces_depth_at_the_stated_scale() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = scene(dir.path(), 64, 48);
    let scene = Scene::load(&scene_dir, &LoadOptions::default()).unwrap();
    let view = scene
        .views
        .iter()
        .find(|v| v.split == Split::Test)
        .expect("a test view");
    let camera = scene.camera(view);
    let pose = view.cam_to_world;
    let (fx, fy, cx, cy) = (camera.fx(), camera.fy(), camera.cx(), camera.cy());
    // Two round splats σ = 4 px wide, centred on pixels (16, 24) and (48, 24), at z = 2 and 5
    // in this camera's frame, placed in the world through its pose.
    let mut splats = Splats::default();
    let centres = [(16.0, 24.0, 2.0), (48.0, 24.0, 5.0)];
    for &(u, v, z) in &centres {
        let p_cam = nalgebra::Vector3::new((u - cx) / fx * z, (v - cy) / fy * z, z);
        let p = pose.rotation * p_cam + pose.translation;
        let radius = (4.0 * z / fx) as f32;
        let mut coeffs = [[0.0; 3]; sh::MAX_COEFFS];
        coeffs[0] = [sh::rgb_to_dc(0.7); 3];
        splats.push(&SplatInit {
            mean: [p.x as f32, p.y as f32, p.z as f32],
            log_scale: [radius.ln(); 3],
            quat: [1.0, 0.0, 0.0, 0.0],
            opacity_logit: logit(0.99),
            sh: coeffs,
        });
    }
    let model = dir.path().join("model.ply");
    homer::field::gs::ply::save(&splats, &model).unwrap();
    let out = dir.path().join("out");
    let render = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "render".to_string(),
            "--model".into(),
            s(&model),
            "--scene".into(),
            s(&scene_dir),
            "--out".into(),
            s(out),
            "--device".into(),
            "cpu".into(),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&refs)
    };
    let printed = render(&out, &["--outputs", "rgb,depth"]);
    assert!(printed.contains("(rgb,depth)"), "{printed}");
    let name = format!(
        "{}.png",
        Path::new(&view.name).file_stem().unwrap().to_string_lossy()
    );
    assert!(out.join(&name).is_file(), "the colour frame");
    let depth_file = out.join("depth").join(&name);
    let raw = raw16(&depth_file);
    assert_eq!(raw.dimensions(), (64, 48));
    let record = json(&out.join("depth/depth.json"));
    assert_eq!(record["scale"], 1000.0);
    assert!(record["value"].as_str().unwrap().contains("scale"));
    assert!(record["method"].as_str().unwrap().starts_with("splats"));
    assert_eq!(record["frames"].as_array().map(Vec::len), Some(2));
    let near = raw.get_pixel(16, 24).0[0];
    let far = raw.get_pixel(48, 24).0[0];
    assert!(near.abs_diff(2000) <= 20, "near splat: {near}");
    assert!(far.abs_diff(5000) <= 50, "far splat: {far}");
    assert!(near < far);
    assert_eq!(
        raw.get_pixel(0, 0).0[0],
        0,
        "an empty corner has no surface"
    );
    // Read back through homer's own reader at the record's scale, in scene units.
    let back = load_depth16(&depth_file, 1000.0).unwrap();
    assert!((back.get(16, 24).unwrap() - 2.0).abs() < 0.02);
    let preview = ::image::open(out.join("depth/preview").join(&name)).unwrap();
    assert_eq!(preview.color(), ::image::ColorType::Rgb8);
    assert_eq!(preview.to_rgb8().get_pixel(0, 0).0, [0, 0, 0]);
    // The colour frames still pair with the ground truth by stem; the depth folder is not a render.
    let scores = dir.path().join("scores.json");
    ok(&[
        "eval",
        "--renders",
        &s(&out),
        "--gt",
        &s(&scene_dir.join("images_4")),
        "--out",
        &s(&scores),
        "--lpips",
        "off",
        "--fid",
        "off",
    ]);
    assert_eq!(json(&scores)["images"].as_array().map(Vec::len), Some(2));

    // Depth only, a tenth of the scale: no colour frames, a tenth of the numbers.
    let only = dir.path().join("only_depth");
    render(&only, &["--outputs", "depth", "--depth-scale", "100"]);
    assert!(!only.join(&name).exists(), "no colour frame was asked for");
    let raw = raw16(&only.join("depth").join(&name));
    assert!(raw.get_pixel(16, 24).0[0].abs_diff(200) <= 2);
    assert!(raw.get_pixel(48, 24).0[0].abs_diff(500) <= 5);
    assert_eq!(json(&only.join("depth/depth.json"))["scale"], 100.0);

    // Unknown outputs and impossible scales are refused, naming what is wrong.
    for (extra, expect) in [
        (vec!["--outputs", "rgb,normals"], "\"normals\""),
        (
            vec!["--outputs", "depth", "--depth-scale", "0"],
            "depth scale 0",
        ),
    ] {
        let mut args = vec![
            "render".to_string(),
            "--model".into(),
            s(&model),
            "--scene".into(),
            s(&scene_dir),
            "--out".into(),
            s(&dir.path().join("refused")),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = homer(&refs);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            !run.status.success() && err.contains(expect),
            "{extra:?}: {err}"
        );
        if expect.contains("normals") {
            assert!(
                err.contains("rgb, depth"),
                "the known names are listed: {err}"
            );
        }
    }
}

#[test]
fn nerf_training_writes_a_depth_preview_and_render_writes_nerf_depth() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = scene(dir.path(), 48, 36);
    let out = dir.path().join("nerf");
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    let small = [
        "--config",
        fast,
        "--set",
        "nerf.rays_per_batch=128",
        "--set",
        "nerf.log2_table=10",
        "--set",
        "nerf.levels=4",
        "--set",
        "nerf.proposal_log2_table=8",
        "--set",
        "nerf.proposal_samples=[16, 8]",
        "--set",
        "nerf.field_samples=8",
    ];
    let mut args: Vec<String> = small.iter().map(|a| a.to_string()).collect();
    args.extend(
        [
            "train",
            "--backend",
            "nerf",
            "--scene",
            &s(&scene_dir),
            "--out",
            &s(&out),
            "--steps",
            "10",
            "--device",
            "cpu",
        ]
        .map(String::from),
    );
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&refs);
    let run = json(&out.join("run.json"));
    let preview = &run["metrics"]["depth_preview"];
    assert_eq!(preview["scale"], 1000.0, "{preview}");
    assert!(preview["method"].as_str().unwrap().starts_with("nerf"));
    let frames = preview["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 1, "one test view's depth");
    let file = frames[0]["file"].as_str().unwrap();
    let raw = raw16(&out.join("renders/depth").join(file));
    assert_eq!(raw.dimensions(), (48, 36));
    assert!(raw.pixels().any(|p| p.0[0] > 0), "some surface");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("Depth files: renders/depth/") && html.contains("× 1000 in"),
        "the report shows the depth and its scale"
    );
    // The held-out renders' folder holds exactly the scored renders, the depth beside it.
    assert_eq!(
        std::fs::read_dir(out.join("renders/test")).unwrap().count(),
        2
    );

    let frames_dir = dir.path().join("frames");
    ok(&[
        "render",
        "--model",
        &s(&out.join("model")),
        "--scene",
        &s(&scene_dir),
        "--out",
        &s(&frames_dir),
        "--outputs",
        "rgb,depth",
        "--device",
        "cpu",
    ]);
    let record = json(&frames_dir.join("depth/depth.json"));
    assert_eq!(record["frames"].as_array().map(Vec::len), Some(2));
    for f in record["frames"].as_array().unwrap() {
        let name = f["file"].as_str().unwrap();
        assert!(frames_dir.join(name).is_file(), "colour frame {name}");
        let raw = raw16(&frames_dir.join("depth").join(name));
        assert_eq!(raw.dimensions(), (48, 36));
        assert!(f["surface_fraction"].as_f64().unwrap() > 0.0);
    }
}
