//! `homer export` on a generated splat model: each viewer format is read back by an independent
//! reader — PlayCanvas's splat-transform (npm, fetched by scripts/fetch_splat_transform.sh),
//! converting homer's file to a plain PLY — and its splat count, positions, colours and opacities
//! compared with the model's within the format's quantisation. Without node or the package the
//! comparison skips with a message, or fails where HOMER_REQUIRE_NODE_TOOLS=1 (scripts/test.sh).
//! Bad inputs and outputs are checked without node: each error names the file and leaves nothing.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use homer::field::gs::splats::{Group, SplatInit, Splats, sigmoid};
use homer::field::gs::{ply, sh};
use rand::{Rng, SeedableRng};

const SH_C0: f32 = 0.282_094_8;
/// Grid spacing of the generated splats: far above every format's position error, so a decoded
/// splat is matched to its original by its grid cell, whatever order the file keeps.
const SPACING: f32 = 0.1;
const SIDE: usize = 10;

fn homer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_homer"))
        .args(args)
        .output()
        .expect("run homer")
}

/// A model of SIDE³ splats on a jittered grid, with every parameter random and SH degree 3.
fn model() -> Splats {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(29);
    let mut s = Splats::default();
    for i in 0..SIDE * SIDE * SIDE {
        let cell = [i % SIDE, (i / SIDE) % SIDE, i / (SIDE * SIDE)];
        let mut shc = [[0.0f32; 3]; sh::MAX_COEFFS];
        for (k, c) in shc.iter_mut().enumerate() {
            for v in c.iter_mut() {
                *v = if k == 0 {
                    rng.random_range(-1.5..1.5)
                } else {
                    rng.random_range(-0.4..0.4)
                };
            }
        }
        s.push(&SplatInit {
            mean: cell.map(|c| c as f32 * SPACING - 0.4 + rng.random_range(-0.01..0.01)),
            log_scale: [0; 3].map(|_| rng.random_range(-6.0..-2.0)),
            quat: [0; 4].map(|_| rng.random_range(-1.0..1.0)),
            opacity_logit: rng.random_range(-3.0..3.0),
            sh: shc,
        });
    }
    s
}

fn cell_of(p: &[f32]) -> [i32; 3] {
    [0, 1, 2].map(|k| ((p[k] + 0.4) / SPACING).round() as i32)
}

/// splat-transform's CLI script, or why it cannot run.
fn splat_transform() -> Result<PathBuf, String> {
    let node = Command::new("node").arg("--version").output();
    if !node.is_ok_and(|o| o.status.success()) {
        return Err("node not found".into());
    }
    let cli = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(".cache/splat-transform/node_modules/@playcanvas/splat-transform/bin/cli.mjs");
    if !cli.is_file() {
        return Err(format!(
            "splat-transform not found at {} (scripts/fetch_splat_transform.sh)",
            cli.display()
        ));
    }
    Ok(cli)
}

/// Per-format tolerances: position, colour (0.5 + C0 · dc, 0..1) and opacity (0..1).
struct Tolerance {
    position: f32,
    colour: f32,
    alpha: f32,
}

#[test]
fn every_format_reads_back_in_splat_transform() {
    let cli = match splat_transform() {
        Ok(c) => c,
        Err(why) if std::env::var("HOMER_REQUIRE_NODE_TOOLS").as_deref() == Ok("1") => {
            panic!("HOMER_REQUIRE_NODE_TOOLS=1 but splat-transform cannot run: {why}")
        }
        Err(why) => {
            eprintln!("skipping the splat-transform comparison: {why}");
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let s = model();
    let model_path = dir.path().join("model.ply");
    ply::save(&s, &model_path).unwrap();
    let by_cell: HashMap<[i32; 3], usize> = (0..s.len())
        .map(|i| (cell_of(s.get(Group::Means, i)), i))
        .collect();
    assert_eq!(by_cell.len(), s.len(), "grid cells are unique");
    for (format, file, tol) in [
        // f32 positions; colour and alpha rounded to 1/255.
        (
            "splat",
            "m.splat",
            Tolerance {
                position: 0.0,
                colour: 0.5 / 255.0,
                alpha: 0.5 / 255.0,
            },
        ),
        // 12 fractional bits; colour bytes over 1/0.15 of the dc range (C0/0.15 · 0.5/255).
        (
            "spz",
            "m.spz",
            Tolerance {
                position: 0.5 / 4096.0,
                colour: 0.0037,
                alpha: 0.5 / 255.0,
            },
        ),
        // 11/10/11 bits over a chunk's box (≤ the 1 × 1 × 1 model), colour 8 bits over its range.
        (
            "ply-compressed",
            "m.compressed.ply",
            Tolerance {
                position: 0.5 / 1023.0,
                colour: 0.5 / 255.0 * 1.5,
                alpha: 0.5 / 255.0,
            },
        ),
    ] {
        let out = dir.path().join(file);
        let run = homer(&[
            "export",
            "--model",
            model_path.to_str().unwrap(),
            "--format",
            format,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            run.status.success(),
            "homer export --format {format}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let plain = dir.path().join(format!("{format}.back.ply"));
        let conv = Command::new("node")
            .arg(&cli)
            .args(["-q", "-w"])
            .arg(&out)
            .arg(&plain)
            .output()
            .expect("run splat-transform");
        assert!(
            conv.status.success(),
            "splat-transform refused homer's {format}: {}{}",
            String::from_utf8_lossy(&conv.stdout),
            String::from_utf8_lossy(&conv.stderr)
        );
        let (back, degree) = ply::load(&plain).unwrap();
        assert_eq!(back.len(), s.len(), "{format}: splat count");
        // .splat carries no SH; the other two keep all three bands.
        assert_eq!(
            degree,
            if format == "splat" { 0 } else { 3 },
            "{format}: SH degree"
        );
        let mut seen = vec![false; s.len()];
        let (mut worst_p, mut worst_c, mut worst_a) = (0.0f32, 0.0f32, 0.0f32);
        for j in 0..back.len() {
            let p = back.get(Group::Means, j);
            let i = *by_cell
                .get(&cell_of(p))
                .unwrap_or_else(|| panic!("{format}: splat {j} at {p:?} is off the grid"));
            assert!(!seen[i], "{format}: splat {i} read twice");
            seen[i] = true;
            for (k, pk) in p.iter().enumerate() {
                worst_p = worst_p.max((pk - s.get(Group::Means, i)[k]).abs());
                let c = |x: &Splats, n: usize| 0.5 + SH_C0 * x.get(Group::ShDc, n)[k];
                let expect = c(&s, i);
                // .splat stores colour in a byte, so out-of-range colours are clipped there.
                let expect = if format == "splat" {
                    expect.clamp(0.0, 1.0)
                } else {
                    expect
                };
                worst_c = worst_c.max((c(&back, j) - expect).abs());
            }
            let a = |x: &Splats, n: usize| sigmoid(x.group(Group::OpacityLogits)[n]);
            worst_a = worst_a.max((a(&back, j) - a(&s, i)).abs());
        }
        assert!(
            worst_p <= tol.position + 1e-6,
            "{format}: position error {worst_p}"
        );
        assert!(
            worst_c <= tol.colour + 1e-5,
            "{format}: colour error {worst_c}"
        );
        assert!(
            worst_a <= tol.alpha + 1e-4,
            "{format}: opacity error {worst_a}"
        );
        eprintln!("{format}: position {worst_p:.2e}, colour {worst_c:.2e}, opacity {worst_a:.2e}");
    }
}

fn fails_naming(args: &[&str], name: &str) -> String {
    let out = homer(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "homer {args:?} should fail");
    assert!(err.contains(name), "the error names {name}: {err}");
    err
}

#[test]
fn bad_models_and_unwritable_outputs_are_named_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let s = model();
    ply::save(&s, Path::new(&d("model.ply"))).unwrap();
    let export = |model: &str, format: &str, out: &str| {
        vec![
            "export".to_string(),
            "--model".into(),
            model.into(),
            "--format".into(),
            format.into(),
            "--out".into(),
            out.into(),
        ]
    };
    let run = |args: Vec<String>, name: &str| {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_naming(&refs, name)
    };
    // Good .spz and .splat files to damage.
    for (format, file) in [("spz", "good.spz"), ("splat", "good.splat")] {
        let out = homer(
            &export(&d("model.ply"), format, &d(file))
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>(),
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let spz = std::fs::read(d("good.spz")).unwrap();
    std::fs::write(d("cut.spz"), &spz[..spz.len() / 2]).unwrap();
    let mut wrong = spz.clone();
    wrong[..4].copy_from_slice(b"XXXX");
    std::fs::write(d("magic.spz"), &wrong).unwrap();
    let splat = std::fs::read(d("good.splat")).unwrap();
    std::fs::write(d("cut.splat"), &splat[..splat.len() - 7]).unwrap();
    let ply_bytes = std::fs::read(d("model.ply")).unwrap();
    std::fs::write(d("cut.ply"), &ply_bytes[..ply_bytes.len() - 100]).unwrap();
    let mut wrong = ply_bytes.clone();
    wrong[..3].copy_from_slice(b"PLX");
    std::fs::write(d("magic.ply"), &wrong).unwrap();
    let before: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();

    let err = run(export(&d("cut.spz"), "splat", &d("o1.splat")), "cut.spz");
    assert!(err.contains("truncated") || err.contains("gzip"), "{err}");
    run(
        export(&d("magic.spz"), "splat", &d("o2.splat")),
        "magic.spz",
    );
    let err = run(export(&d("cut.splat"), "spz", &d("o3.spz")), "cut.splat");
    assert!(err.contains("32-byte"), "{err}");
    let err = run(export(&d("cut.ply"), "spz", &d("o4.spz")), "cut.ply");
    assert!(err.contains("bytes"), "{err}");
    let err = run(export(&d("magic.ply"), "spz", &d("o5.spz")), "magic.ply");
    assert!(err.contains("not a PLY"), "{err}");
    run(export(&d("absent.ply"), "spz", &d("o6.spz")), "absent.ply");
    // An output under a regular file cannot be created.
    run(
        export(
            &d("model.ply"),
            "spz",
            &format!("{}/o7.spz", d("good.splat")),
        ),
        "good.splat",
    );
    // The model itself as the output is refused before anything is written.
    run(export(&d("model.ply"), "spz", &d("model.ply")), "model.ply");
    assert_eq!(
        std::fs::read(d("model.ply")).unwrap(),
        ply_bytes,
        "the model is untouched"
    );

    let after: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(before, after, "no output or temporary file is left behind");
}

#[test]
fn spz_and_splat_inputs_export_again() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    ply::save(&model(), Path::new(&d("model.ply"))).unwrap();
    for (model, format, out) in [
        (d("model.ply"), "spz", d("a.spz")),
        (d("a.spz"), "ply-compressed", d("b.compressed.ply")),
        (d("a.spz"), "splat", d("c.splat")),
        (d("c.splat"), "spz", d("d.spz")),
    ] {
        let o = homer(&[
            "export", "--model", &model, "--format", format, "--out", &out,
        ]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(text.contains("1000 splats"), "{text}");
    }
    let (back, degree) = homer::field::gs::export::load_model(Path::new(&d("d.spz"))).unwrap();
    assert_eq!(
        (back.len(), degree),
        (1000, 0),
        "through .splat the SH is gone"
    );
}
