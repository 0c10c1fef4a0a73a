//! Removal on real photographs with a true background: a "phantom object".
//!
//! A real capture has no ground truth behind a real object, so this benchmark invents the
//! object instead: a 3D box placed in the scene and projected into every view through the
//! scene's poses (`synth::phantom` says where and how). Its silhouette is the removal mask, and
//! it is painted into the input images, so matching and every fill method see an object there,
//! never the photograph under it. The untouched photograph is then the exact background. This
//! benchmark scores the fills alone; `benches/phantom_scene.rs` takes the phantom through the
//! whole pipeline and training.
//!
//! For each inpainter (PatchMatch; MI-GAN in its `crop` and `whole` modes when its model is
//! fetched, and `whole` behind the fill check of `inpaint::fill_check`, whose foreign shares
//! it prints) and each fill mode
//! (per-view, warping propagation, + background from other views) it prints the mean over views
//! of PSNR inside the mask and SSIM inside the mask's bounding box (our metrics, `eval::metrics`)
//! and the seconds per view. Pair homographies come from the built-in matcher on the painted
//! images, as `homer remove` would fit them.
//!
//! Run: `cargo bench --profile dev --bench phantom -- SCENE [--views N] [--size F]`
//! (`scripts/eval_phantom.sh` runs it on ../shared/data/llff_fern and dtu_scan24).

use std::path::PathBuf;
use std::time::Instant;

use homer::eval::metrics::{psnr_masked, ssim_in_box};
use homer::geometry::PosedCamera;
use homer::geometry::{Homography, estimate_homography};
use homer::homm::HommConfig;
use homer::image::Mask;
use homer::inpaint::modes::Mode;
use homer::inpaint::{
    FillGeometry, InpaintConfig, Inpainter, MiganMode, Propagation, ViewSet, fill_views,
};
use homer::models::matcher::Matcher;
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::scene::{LoadOptions, Scene};
use homer::synth::phantom::{paint, place};
use nalgebra::Point3;

struct Args {
    scene: PathBuf,
    views: usize,
    size: f64,
    /// Skip the homography modes' table (the depth rows and the candidates still run).
    new_only: bool,
}

fn parse_args() -> Args {
    let mut it = std::env::args().skip(1).filter(|a| a != "--bench");
    let mut args = Args {
        scene: PathBuf::new(),
        views: usize::MAX,
        size: 0.25,
        new_only: false,
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--views" => args.views = it.next().and_then(|v| v.parse().ok()).expect("--views N"),
            "--size" => args.size = it.next().and_then(|v| v.parse().ok()).expect("--size F"),
            "--new-only" => args.new_only = true,
            _ => args.scene = PathBuf::from(a),
        }
    }
    assert!(
        !args.scene.as_os_str().is_empty(),
        "usage: phantom SCENE [--views N] [--size F]"
    );
    args
}

fn main() {
    let args = parse_args();
    let scene = Scene::load(&args.scene, &LoadOptions::default()).expect("loading the scene");
    let n = scene.views.len().min(args.views);
    let views = &scene.views[..n];
    let points: Vec<Point3<f64>> = scene.points.iter().map(|p| p.xyz).collect();
    let phantom =
        place(views, &points, args.size).expect("no points, no near/far bounds, no meeting axes");
    println!(
        "box placed {}",
        if phantom.where_axes_meet {
            "where the optical axes meet"
        } else {
            "on the middle view's axis"
        }
    );
    let depth = phantom.depth;

    let mut images = Vec::new();
    let mut truth = Vec::new();
    let mut masks = Vec::new();
    let mut names = Vec::new();
    let mut cameras = Vec::new();
    for (i, view) in views.iter().enumerate() {
        let photo = scene.load_image(i).expect("loading an image");
        let cam = scene.camera(view).scaled_to(photo.width(), photo.height());
        let Some(mask) =
            phantom.silhouette(&cam, &view.cam_to_world, photo.width(), photo.height())
        else {
            eprintln!("{}: the box is behind the camera; view skipped", view.name);
            continue;
        };
        let b = mask.bounding_box();
        if b.is_none_or(|b| b.width() < 16 || b.height() < 16) {
            eprintln!(
                "{}: the box is (nearly) out of frame; view skipped",
                view.name
            );
            continue;
        }
        images.push(paint(&photo, &mask));
        cameras.push(PosedCamera {
            camera: cam.clone(),
            pose: view.cam_to_world,
        });
        truth.push(photo);
        masks.push(mask);
        names.push(view.name.clone());
    }
    let (w, h) = images[0].dimensions();
    let coverage: f64 = masks.iter().map(Mask::coverage).sum::<f64>() / masks.len() as f64;
    println!(
        "{}: {} views at {w}×{h}, phantom box of side {:.3} at depth {depth:.3} (mean {:.1} % of each view)",
        args.scene.display(),
        images.len(),
        phantom.side,
        100.0 * coverage
    );

    let homm = HommConfig::default();
    let matcher = BuiltinMatcher::new(homm.builtin_matcher.clone());
    let start = Instant::now();
    let pairs: Vec<Option<Homography>> = (0..images.len().saturating_sub(1))
        .map(|i| {
            let m = matcher.match_pair(&images[i], &images[i + 1]).ok()?;
            let fit = estimate_homography(&m, &homm.ransac).ok()?;
            (fit.num_inliers >= homm.min_inliers).then_some(fit.h)
        })
        .collect();
    println!(
        "pair homographies: {} of {} fitted ({:.2} s)",
        pairs.iter().flatten().count(),
        pairs.len(),
        start.elapsed().as_secs_f64()
    );
    let object_masks: Vec<Vec<Mask>> = masks.iter().map(|m| vec![m.clone()]).collect();
    let set = ViewSet {
        images: &images,
        view_names: &names,
        source_index: images.len() / 2,
        object_masks: &object_masks,
        union_masks: &masks,
        pair_homographies: &pairs,
        geometry: None,
    };

    let base = InpaintConfig::default();
    let session = homer::models::onnx::SessionOptions::default();
    let mut inpainters: Vec<(String, Box<dyn Inpainter>)> = vec![(
        "patchmatch".into(),
        Box::new(homer::inpaint::PatchMatchInpainter::new(
            base.patchmatch.clone(),
        )),
    )];
    for mode in [MiganMode::Crop, MiganMode::Whole] {
        let config = homer::inpaint::MiganConfig {
            mode,
            ..base.migan.clone()
        };
        match homer::inpaint::MiganInpainter::load(&config, &session) {
            Ok(m) => inpainters.push((format!("migan-{mode:?}").to_lowercase(), Box::new(m))),
            Err(e) => println!("MI-GAN not run: {e}"),
        }
    }
    // MI-GAN whole behind the fill check, as `homer remove` runs it by default.
    let checked = homer::inpaint::MiganInpainter::load(&base.migan, &session)
        .ok()
        .map(|m| {
            std::sync::Arc::new(homer::inpaint::CheckedInpainter::new(
                Box::new(m),
                homer::inpaint::PatchMatchInpainter::new(base.patchmatch.clone()),
                base.learned_max_foreign,
            ))
        });
    if let Some(c) = &checked {
        inpainters.push(("migan+check".into(), Box::new(c.clone())));
    }
    println!(
        "{:<12} {:<38} {:>10} {:>9} {:>8}",
        "inpainter", "mode", "PSNR mask", "SSIM box", "s/view"
    );
    for (label, inpainter) in inpainters.iter().filter(|_| !args.new_only) {
        for mode in Mode::ALL {
            let start = Instant::now();
            let fill = fill_views(&set, inpainter.as_ref(), &mode.config(&base)).expect("fill");
            let seconds = start.elapsed().as_secs_f64() / images.len() as f64;
            let (p, s) = scores(&fill.images, &truth, &masks);
            println!(
                "{:<12} {:<38} {:>7.2} dB {:>9.4} {:>8.2}",
                label,
                mode.label(),
                p,
                s,
                seconds
            );
        }
    }
    // The same fills carried through the hole depths (inpaint.propagation = "depth").
    let geometry = FillGeometry {
        cameras,
        points: scene
            .points
            .iter()
            .map(|p| [p.xyz.x as f32, p.xyz.y as f32, p.xyz.z as f32])
            .collect(),
    };
    let set_3d = ViewSet {
        geometry: Some(&geometry),
        ..set
    };
    for (label, inpainter) in &inpainters {
        let start = Instant::now();
        let config = InpaintConfig {
            propagation: Propagation::Depth,
            ..base.clone()
        };
        let fill = fill_views(&set_3d, inpainter.as_ref(), &config).expect("fill");
        let seconds = start.elapsed().as_secs_f64() / images.len() as f64;
        let (p, s) = scores(&fill.images, &truth, &masks);
        let with_depth = fill.depths.iter().flatten().count();
        println!(
            "{:<12} {:<38} {:>7.2} dB {:>9.4} {:>8.2}",
            label,
            format!("depth + background ({with_depth} depths)"),
            p,
            s,
            seconds
        );
    }
    candidate_rule(&images, &truth, &masks, checked.clone(), &base);
    if let Some(c) = &checked {
        let summary = c.summary();
        let mut foreign = summary.foreign.clone();
        foreign.sort_by(f32::total_cmp);
        println!(
            "fill check (MI-GAN whole, over {:.2}): {} of {} fills redone by PatchMatch; foreign \
             shares: median {:.3}, largest {:.3}",
            summary.max_foreign,
            summary.fell_back,
            summary.fills,
            foreign.get(foreign.len() / 2).copied().unwrap_or(0.0),
            foreign.last().copied().unwrap_or(0.0)
        );
        let shares: Vec<String> = foreign.iter().map(|f| format!("{f:.3}")).collect();
        println!("foreign shares, sorted: {}", shares.join(" "));
    }
}

/// Mean over views of PSNR inside the mask and SSIM in its box.
fn scores(
    images: &[homer::image::RgbImage],
    truth: &[homer::image::RgbImage],
    masks: &[Mask],
) -> (f64, f64) {
    let (mut p, mut s) = (0.0, 0.0);
    for (v, out) in images.iter().enumerate() {
        p += psnr_masked(out, &truth[v], &masks[v])
            .expect("psnr")
            .min(99.0);
        let b = masks[v].bounding_box().expect("non-empty");
        s += ssim_in_box(out, &truth[v], &b).expect("ssim");
    }
    let k = images.len() as f64;
    (p / k, s / k)
}

/// The fill candidates (`inpaint::candidates`) view by view: each candidate's PSNR inside the
/// mask, the ring-validation rule's pick, and how often that pick is the truth-nearest one.
fn candidate_rule(
    images: &[homer::image::RgbImage],
    truth: &[homer::image::RgbImage],
    masks: &[Mask],
    learned: Option<std::sync::Arc<homer::inpaint::CheckedInpainter>>,
    base: &InpaintConfig,
) {
    use homer::inpaint::{Candidate, Mirror};
    let lines = std::sync::Arc::new(homer::inpaint::LineGuidedInpainter::new(
        homer::inpaint::PatchMatchInpainter::new(base.patchmatch.clone()),
        base.lines.clone(),
    ));
    let mut candidates = vec![
        Candidate {
            label: "patchmatch".into(),
            inpainter: std::sync::Arc::new(homer::inpaint::PatchMatchInpainter::new(
                base.patchmatch.clone(),
            )),
            mirror: Mirror::None,
        },
        Candidate {
            label: "patchmatch_lines".into(),
            inpainter: lines.clone(),
            mirror: Mirror::None,
        },
    ];
    if let Some(m) = learned {
        for mirror in [Mirror::None, Mirror::Horizontal] {
            candidates.push(Candidate {
                label: if mirror == Mirror::Horizontal {
                    "migan+check mirrored"
                } else {
                    "migan+check"
                }
                .into(),
                inpainter: m.clone(),
                mirror,
            });
        }
    }
    let k = candidates.len();
    let (mut sums, mut rule_sum, mut oracle_sum, mut hits) = (vec![0.0; k], 0.0, 0.0, 0usize);
    for v in 0..images.len() {
        let psnr: Vec<f64> = candidates
            .iter()
            .map(|c| {
                let fill = c.fill(&images[v], &masks[v]).expect("fill");
                psnr_masked(&fill, &truth[v], &masks[v])
                    .expect("psnr")
                    .min(99.0)
            })
            .collect();
        let errors = homer::inpaint::candidates::ring_errors(&candidates, &images[v], &masks[v])
            .expect("ring errors")
            .expect("a ring");
        let pick = (0..k)
            .min_by(|&a, &b| errors[a].total_cmp(&errors[b]))
            .expect("candidates");
        let best = (0..k)
            .max_by(|&a, &b| psnr[a].total_cmp(&psnr[b]))
            .expect("candidates");
        for (sum, p) in sums.iter_mut().zip(&psnr) {
            *sum += p;
        }
        rule_sum += psnr[pick];
        oracle_sum += psnr[best];
        hits += (pick == best) as usize;
    }
    let n = images.len() as f64;
    // Every other entry is a real hole (the rest are the rule's grown ones).
    let lines_found: Vec<String> = lines
        .lines_per_fill()
        .iter()
        .step_by(2)
        .map(|l| l.to_string())
        .collect();
    println!(
        "fill candidates, per view (PSNR inside the mask, mean over {} views; straight edges \
         continued per view: {}):",
        images.len(),
        lines_found.join(" ")
    );
    for (c, sum) in candidates.iter().zip(&sums) {
        println!("  {:<24} {:>7.2} dB", c.label, sum / n);
    }
    println!(
        "  {:<24} {:>7.2} dB (picked the truth-nearest {hits} of {} times; chance {:.1})",
        "ring-validation rule",
        rule_sum / n,
        images.len(),
        n / k as f64
    );
    println!(
        "  {:<24} {:>7.2} dB",
        "truth-nearest (oracle)",
        oracle_sum / n
    );
}
