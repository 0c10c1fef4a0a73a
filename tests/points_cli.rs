//! homer's own points on a generated scene whose point cloud was taken away: `homer info` says
//! there are none, `homer points` triangulates points that lie on the scene's surfaces (the
//! removed COLMAP points, sampled on those surfaces, are the reference), and `homer train`
//! starts from them, records it, and reuses its cache on a resumed run.

use std::path::Path;
use std::process::Command;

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

fn colmap_text_points(path: &Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .skip(1)
                .take(3)
                .map(|x| x.parse().unwrap())
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

fn nearest(p: [f64; 3], cloud: &[[f64; 3]]) -> f64 {
    cloud
        .iter()
        .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .fold(f64::INFINITY, f64::min)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn points_are_triangulated_on_the_surfaces_and_training_uses_them() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    ok(&[
        "--set",
        "synth.test_views=2",
        "synth",
        "--out",
        &s(&scene),
        "--views",
        "10",
        "--width",
        "240",
        "--height",
        "180",
        "--objects",
        "0",
    ]);
    let points_txt = scene.join("sparse/0/points3D.txt");
    let truth = colmap_text_points(&points_txt);
    std::fs::remove_file(&points_txt).unwrap();

    let info = ok(&["info", "--scene", &s(&scene)]);
    assert!(info.contains("points       0 (none in the scene"), "{info}");

    let spacing = median(
        truth
            .iter()
            .take(400)
            .map(|&p| {
                let others: Vec<[f64; 3]> = truth.iter().copied().filter(|q| *q != p).collect();
                nearest(p, &others)
            })
            .collect(),
    );
    // The default matcher (XFeat when set-up fetched its weights) and the built-in one.
    let xfeat_fetched = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(homer::models::xfeat::DEFAULT_WEIGHTS)
        .is_file();
    for (setting, expected) in [
        (
            "points.matcher=auto",
            if xfeat_fetched { "xfeat" } else { "builtin" },
        ),
        ("points.matcher=builtin", "builtin"),
    ] {
        let ply = dir.path().join(format!("points_{expected}.ply"));
        ok(&[
            "--set",
            setting,
            "points",
            "--scene",
            &s(&scene),
            "--out",
            &s(&ply),
        ]);
        let points = homer::points::ply::load(&ply).unwrap();
        assert!(points.len() >= 300, "{setting}: {} points", points.len());
        let off = median(
            points
                .iter()
                .map(|(p, _)| nearest([p[0] as f64, p[1] as f64, p[2] as f64], &truth))
                .collect(),
        );
        eprintln!(
            "{setting}: {} points, median {off:.3} from the surfaces, spacing {spacing:.3}",
            points.len()
        );
        // On the surfaces: about as far from the nearest reference point as reference points
        // are from each other (random points in the scene's box would be several units away).
        assert!(
            off < 3.0 * spacing,
            "{setting}: median {off:.3} from the surfaces, spacing {spacing:.3}"
        );
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(ply.with_extension("json")).unwrap())
                .unwrap();
        assert_eq!(record["metrics"]["points"]["source"], "triangulated");
        assert_eq!(
            record["metrics"]["points_matcher"]["used"], expected,
            "{setting}: {}",
            record["metrics"]["points_matcher"]
        );
    }

    let out = dir.path().join("train");
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    let train = |extra: &[&str]| {
        let mut args = vec!["--config", fast, "train", "--backend", "gs", "--scene"];
        let (scene_s, out_s) = (s(&scene), s(&out));
        args.push(&scene_s);
        args.extend(["--out", &out_s, "--steps"]);
        args.extend(extra);
        ok(&args);
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        run["metrics"]["points"].clone()
    };
    let first = train(&["10"]);
    assert_eq!(first["source"], "triangulated", "{first}");
    assert_eq!(first["cached"], false);
    assert!(out.join("points/triangulated.ply").exists());
    let resumed = train(&["20", "--resume"]);
    assert_eq!(resumed["cached"], true, "{resumed}");
    assert_eq!(resumed["count"], first["count"]);
}
