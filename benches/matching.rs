//! Matcher benchmark: milliseconds per pair at 1008×567 (the SPIn-NeRF working size) on a
//! generated textured pair with a known homography, plus match quality on adjacent views of real
//! scenes when they are present.
//!
//! Usage: `cargo bench --bench matching [-- SCENE_IMAGE_DIR ...]`; without arguments the real scenes
//! default to `../shared/data/{dtu_scan24/images_4, llff_fern/images_8}` when those exist.
//! XFeat is included when `.cache/models/xfeat.pt` exists (see scripts/fetch_xfeat.sh).

use std::path::{Path, PathBuf};
use std::time::Instant;

use homer::geometry::warp::{warp_mask, warp_rgb};
use homer::geometry::{
    Homography, RansacParams, ShapeContextParams, estimate_homography, shape_context_distance,
};
use homer::image::{Mask, RgbImage, load_rgb};
use homer::models::matcher::Matcher;
use homer::models::matcher_builtin::{BuiltinMatcher, testing::textured};
use homer::models::xfeat::{XFeatMatcher, XFeatParams};
use nalgebra::Matrix3;

/// Process CPU time (user + system, all threads) in milliseconds, from /proc (Linux; clock ticks
/// of 10 ms). The machine is shared, so CPU time says more about cost than wall time.
fn cpu_ms() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let fields: Vec<&str> = s.rsplit_once(')')?.1.split_whitespace().collect();
            let ticks: f64 =
                fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
            Some(ticks * 10.0)
        })
        .unwrap_or(f64::NAN)
}

/// Wall and CPU milliseconds per pair with nothing cached: image `a` is changed by one pixel
/// value before each repeat so per-image caches miss.
fn time_pair(
    matcher: &dyn Matcher,
    a: &RgbImage,
    b: &RgbImage,
    repeats: usize,
) -> (f64, f64, usize) {
    let _ = matcher.match_pair(a, b); // warm-up (thread pool, allocations)
    let mut a = a.clone();
    let (start, cpu0) = (Instant::now(), cpu_ms());
    let mut count = 0;
    for i in 0..repeats {
        a.get_pixel_mut(0, 0).0[0] = i as f32 * 1e-3;
        let mut b = b.clone();
        b.get_pixel_mut(0, 0).0[0] = i as f32 * 1e-3;
        count = matcher.match_pair(&a, &b).map(|m| m.len()).unwrap_or(0);
    }
    let n = repeats as f64;
    (
        start.elapsed().as_secs_f64() * 1000.0 / n,
        (cpu_ms() - cpu0) / n,
        count,
    )
}

fn synthetic(matchers: &[(String, Box<dyn Matcher>)]) {
    let (w, h) = (1008, 567);
    let a = textured(w, h, 1);
    let truth = Homography::from_matrix(Matrix3::new(
        0.98, 0.02, 18.0, -0.015, 0.99, 7.0, 5e-5, -2e-5, 1.0,
    ))
    .expect("finite matrix");
    let (b, _) = warp_rgb(&a, &truth, w, h);
    for (label, m) in matchers {
        let (ms, cpu, n) = time_pair(m.as_ref(), &a, &b, 5);
        let matches = m.match_pair(&a, &b).unwrap_or_default();
        let within2 = matches
            .iter()
            .filter(|x| {
                truth
                    .apply(x.a[0] as f64, x.a[1] as f64)
                    .is_some_and(|(u, v)| (u - x.b[0] as f64).hypot(v - x.b[1] as f64) <= 2.0)
            })
            .count();
        let start = Instant::now();
        let fit = estimate_homography(&matches, &RansacParams::default());
        let ransac_ms = start.elapsed().as_secs_f64() * 1000.0;
        let corner_err = fit.as_ref().map_or(f64::NAN, |f| {
            [
                (0.0, 0.0),
                (w as f64, 0.0),
                (0.0, h as f64),
                (w as f64, h as f64),
            ]
            .iter()
            .map(|&(x, y)| {
                let (p, q) = f.h.apply(x, y).unwrap_or((f64::NAN, f64::NAN));
                let (u, v) = truth.apply(x, y).unwrap_or((f64::NAN, f64::NAN));
                (p - u).hypot(q - v)
            })
            .fold(0.0, f64::max)
        });
        println!(
            "synthetic {w}x{h} {:>14}: {ms:8.1} ms/pair wall ({cpu:7.1} ms CPU), {n:5} matches, {:5.1}% within 2 px, \
             RANSAC {ransac_ms:.1} ms, max corner error {corner_err:.2} px",
            label,
            100.0 * within2 as f64 / matches.len().max(1) as f64
        );
    }
}

fn real_scene(dir: &Path, matchers: &[(String, Box<dyn Matcher>)]) {
    let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(entries) => entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .is_some_and(|x| x == "png" || x == "jpg" || x == "JPG")
            })
            .collect(),
        Err(e) => {
            println!("{}: {e}", dir.display());
            return;
        }
    };
    files.sort();
    let images: Vec<RgbImage> = files.iter().filter_map(|p| load_rgb(p).ok()).collect();
    if images.len() < 2 {
        println!("{}: fewer than two images", dir.display());
        return;
    }
    for (label, m) in matchers {
        let cpu0 = cpu_ms();
        let (mut total_ms, mut matches_sum, mut inlier_ratio_sum, mut rms_sum, mut ok) =
            (0.0, 0usize, 0.0, 0.0, 0usize);
        let pairs = images.len() - 1;
        for pair in images.windows(2) {
            let start = Instant::now();
            let matches = m.match_pair(&pair[0], &pair[1]).unwrap_or_default();
            total_ms += start.elapsed().as_secs_f64() * 1000.0;
            matches_sum += matches.len();
            if let Ok(fit) = estimate_homography(&matches, &RansacParams::default()) {
                ok += 1;
                inlier_ratio_sum += fit.num_inliers as f64 / matches.len() as f64;
                rms_sum += fit.rms_px;
            }
        }
        println!(
            "{} ({}x{}, {pairs} adjacent pairs, sequential so each view is described once) \
             {:>14}: {:7.1} ms/pair wall ({:.1} ms CPU), {:6.0} matches/pair, \
             homography found for {ok}/{pairs}, mean inlier ratio {:.2}, mean rms {:.2} px",
            dir.display(),
            images[0].width(),
            images[0].height(),
            label,
            total_ms / pairs as f64,
            (cpu_ms() - cpu0) / pairs as f64,
            matches_sum as f64 / pairs as f64,
            inlier_ratio_sum / ok.max(1) as f64,
            rms_sum / ok.max(1) as f64
        );
    }
}

/// The matchers compared, each with a label naming its settings.
fn matchers() -> Vec<(String, Box<dyn Matcher>)> {
    let mut out: Vec<(String, Box<dyn Matcher>)> =
        vec![("builtin@640".into(), Box::new(BuiltinMatcher::default()))];
    let weights = XFeatMatcher::default_path(Path::new(env!("CARGO_MANIFEST_DIR")));
    for side in [640, 1008] {
        let params = XFeatParams {
            weights: weights.clone(),
            max_side: side,
            ..XFeatParams::default()
        };
        match XFeatMatcher::new(&params) {
            Ok(m) => out.push((format!("xfeat@{side}"), Box::new(m))),
            Err(e) => {
                println!("XFeat left out: {e}");
                break;
            }
        }
    }
    out
}

/// The other per-view geometry of HoMM at 1008×567: warps and the shape-context distance.
fn geometry_costs() {
    let (w, h) = (1008, 567);
    let img = textured(w, h, 2);
    let hom = Homography::from_matrix(Matrix3::new(
        0.98, 0.02, 18.0, -0.015, 0.99, 7.0, 5e-5, -2e-5, 1.0,
    ))
    .expect("finite matrix");
    let ellipse = |cx: f64, cy: f64, rx: f64, ry: f64| {
        Mask::from_fn(w, h, |x, y| {
            ((x as f64 + 0.5 - cx) / rx).powi(2) + ((y as f64 + 0.5 - cy) / ry).powi(2) <= 1.0
        })
    };
    let (a, b) = (
        ellipse(500.0, 280.0, 160.0, 90.0),
        ellipse(520.0, 290.0, 150.0, 100.0),
    );
    let repeats = 10;
    let time = |f: &dyn Fn()| {
        f();
        let (start, cpu0) = (Instant::now(), cpu_ms());
        for _ in 0..repeats {
            f();
        }
        (
            start.elapsed().as_secs_f64() * 1000.0 / repeats as f64,
            (cpu_ms() - cpu0) / repeats as f64,
        )
    };
    let (rgb_ms, rgb_cpu) = time(&|| {
        std::hint::black_box(warp_rgb(&img, &hom, w, h));
    });
    let (mask_ms, mask_cpu) = time(&|| {
        std::hint::black_box(warp_mask(&a, &hom, w, h));
    });
    let params = ShapeContextParams::default();
    let (sc_ms, sc_cpu) = time(&|| {
        std::hint::black_box(shape_context_distance(&a, &b, &params));
    });
    println!(
        "geometry {w}x{h}: warp_rgb {rgb_ms:.1} ms ({rgb_cpu:.1} CPU), warp_mask {mask_ms:.1} ms \
         ({mask_cpu:.1} CPU), shape_context_distance ({} points) {sc_ms:.1} ms ({sc_cpu:.1} CPU)",
        params.points
    );
}

fn main() {
    geometry_costs();
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let matchers = matchers();
    synthetic(&matchers);
    let dirs: Vec<PathBuf> = if args.is_empty() {
        [
            "../shared/data/dtu_scan24/images_4",
            "../shared/data/llff_fern/images_8",
        ]
        .iter()
        .map(PathBuf::from)
        .filter(|p| p.is_dir())
        .collect()
    } else {
        args.iter().map(PathBuf::from).collect()
    };
    for dir in dirs {
        real_scene(&dir, &matchers);
    }
}
