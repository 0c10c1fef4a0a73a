//! `homer remove` writes a `report.html` that a browser renders with every image (checked in
//! headless Chromium, Debian's `chromium`, which `.ci/run` installs), and `homer eval` scores
//! folders with the stated protocol, LPIPS and FID included, and rejects bad input with errors
//! that name the files.

use std::path::{Path, PathBuf};
use std::process::Command;

use homer::homm::{ObjectPrompt, Prompts};
use homer::scene::Split;
use homer::synth::{SynthConfig, generate, write};

fn homer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_homer"))
}

fn chromium() -> Option<PathBuf> {
    for c in ["chromium", "chromium-browser", "google-chrome"] {
        for dir in std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()) {
            let p = dir.join(c);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI is set but no chromium is installed (.ci/run installs Debian's chromium)"
    );
    eprintln!("skipping the browser check: no chromium on PATH");
    None
}

/// Loads `page` in headless Chromium and returns the DOM after load (the page's own script
/// writes `data-images="loaded/total"` on <body> once every image has loaded or failed).
fn rendered_dom(browser: &Path, page: &Path) -> String {
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("running chromium");
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn remove_writes_a_report_that_renders_all_its_images() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let synth = generate(&SynthConfig {
        views: 4,
        test_views: 1,
        width: 160,
        height: 120,
        objects: 1,
        seed: 3,
        points: 200,
        ..Default::default()
    })
    .unwrap();
    write(&synth, &scene_dir).unwrap();
    let train: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let source = train
        .iter()
        .find(|v| v.object_masks[0].count() > 50)
        .expect("a view showing the object");
    let prompts = Prompts {
        view: source.name.clone(),
        objects: vec![ObjectPrompt::from_mask(&source.object_masks[0]).unwrap()],
        keep_points: vec![],
    };
    let prompt_file = dir.path().join("prompts.json");
    std::fs::write(&prompt_file, serde_json::to_string(&prompts).unwrap()).unwrap();
    let out = dir.path().join("out");
    let run = homer()
        .args(["remove", "--scene"])
        .arg(&scene_dir)
        .arg("--prompts")
        .arg(&prompt_file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "remove failed: {stderr}");
    // Console hygiene: output is not a terminal here, so no ANSI escapes anywhere.
    assert!(!stderr.contains('\u{1b}') && !String::from_utf8_lossy(&run.stdout).contains('\u{1b}'));
    let page = out.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // Input, overlay and result for each of the 4 training views, by relative path.
    let images = html.matches("<img src=\"report_files/").count();
    assert_eq!(images, 3 * 4, "{html}");
    assert!(
        !html.contains("src=\"http") && !html.contains("src=\"/"),
        "offline, relative only"
    );
    let Some(browser) = chromium() else {
        return;
    };
    let dom = rendered_dom(&browser, &page);
    assert!(
        dom.contains(&format!("data-images=\"{images}/{images}\"")),
        "not every image rendered: {}",
        dom.lines()
            .find(|l| l.contains("data-images"))
            .unwrap_or("no data-images attribute")
    );
}

fn write_png(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [f32; 3]) {
    let img = homer::image::RgbImage::from_fn(w, h, |x, y| ::image::Rgb(f(x, y)));
    homer::image::save_rgb(&img, path).unwrap();
}

#[test]
fn eval_scores_folders_and_names_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let (r, g, m) = (
        dir.path().join("r"),
        dir.path().join("g"),
        dir.path().join("m"),
    );
    for d in [&r, &g, &m] {
        std::fs::create_dir_all(d).unwrap();
    }
    for i in 0..3u32 {
        let name = format!("v{i}.png");
        let tex = move |x: u32, y: u32| {
            [
                ((x * (i + 2)) % 17) as f32 / 17.0,
                (y % 13) as f32 / 13.0,
                0.5 + 0.4 * ((x + y) as f32 * 0.2).sin(),
            ]
        };
        write_png(&g.join(&name), 64, 48, tex);
        write_png(&r.join(&name), 64, 48, move |x, y| {
            if (16..48).contains(&x) && (8..40).contains(&y) {
                [0.2, 0.3, 0.4]
            } else {
                tex(x, y)
            }
        });
        let mask = homer::image::Mask::from_fn(64, 48, |x, y| {
            (16..48).contains(&x) && (8..40).contains(&y)
        });
        homer::image::save_mask(&mask, &m.join(&name)).unwrap();
    }
    let out = dir.path().join("metrics.json");
    let run = homer()
        .args(["eval", "--renders"])
        .arg(&r)
        .arg("--gt")
        .arg(&g)
        .arg("--masks")
        .arg(&m)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["images"].as_array().unwrap().len(), 3);
    assert!(
        v["protocol"]["bbox"]
            .as_str()
            .unwrap()
            .contains("bounding box")
    );
    let (full, bbox) = (
        v["mean_psnr"].as_f64().unwrap(),
        v["mean_bbox_psnr"].as_f64().unwrap(),
    );
    assert!(
        bbox < full,
        "the damage is inside the box: bbox {bbox}, full {full}"
    );
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join(".cache/models");
    if weights.join("lpips/alexnet.ckpt").is_file()
        && weights.join("fid/inception_default_1.pt").is_file()
    {
        let lp = v["mean_lpips"]
            .as_f64()
            .expect("LPIPS computed when its weights are there");
        assert!(lp > 0.0 && lp < 1.0, "{lp}");
        // 48×64 boxes... the box is 32×32: above AlexNet's 31-pixel minimum.
        assert!(v["mean_bbox_lpips"].as_f64().is_some());
        assert!(v["fid_full"]["fid"].as_f64().unwrap() > 0.0);
        assert!(v["fid_bbox"]["fid"].as_f64().is_some());
    }

    // A render without ground truth of its name: the error names it.
    write_png(&r.join("extra.png"), 64, 48, |_, _| [0.0; 3]);
    let bad = homer()
        .args(["eval", "--renders"])
        .arg(&r)
        .arg("--gt")
        .arg(&g)
        .arg("--out")
        .arg(dir.path().join("x.json"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("extra.png"));
    std::fs::remove_file(r.join("extra.png")).unwrap();

    // FID asked for explicitly with one image: an error, not a NaN.
    let one = dir.path().join("one");
    std::fs::create_dir_all(&one).unwrap();
    std::fs::copy(r.join("v0.png"), one.join("v0.png")).unwrap();
    if weights.join("fid/inception_default_1.pt").is_file() {
        let bad = homer()
            .args(["eval", "--fid", "on", "--lpips", "off", "--renders"])
            .arg(&one)
            .arg("--gt")
            .arg(&g)
            .arg("--out")
            .arg(dir.path().join("y.json"))
            .output()
            .unwrap();
        assert!(!bad.status.success());
        let err = String::from_utf8_lossy(&bad.stderr);
        assert!(err.contains("at least two images"), "{err}");
    }
    // Missing weights asked for explicitly: an error naming the set-up step.
    let bad = homer()
        .args(["eval", "--lpips", "on", "--set"])
        .arg(format!(
            "eval.lpips_weights_dir={}",
            dir.path().join("none").display()
        ))
        .arg("--renders")
        .arg(&r)
        .arg("--gt")
        .arg(&g)
        .arg("--out")
        .arg(dir.path().join("z.json"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("scripts/setup.sh"));
}
