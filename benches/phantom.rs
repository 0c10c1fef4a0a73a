//! Removal on real photographs with a true background: a "phantom object".
//!
//! A real capture has no ground truth behind a real object, so this benchmark invents the
//! object instead: a 3D box placed in the scene (in front of the middle view's camera, at the
//! median depth of the sparse points or, without points, the geometric mean of the LLFF near/far
//! bounds), projected into every view through the scene's poses. Its silhouette (the convex
//! hull of the eight projected corners) is the removal mask, and it is painted into the input
//! images as a flat grey box with shaded faces, so matching and every fill method see an object
//! there, never the photograph under it. The untouched photograph is then the exact background.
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
use homer::geometry::{Homography, estimate_homography};
use homer::homm::HommConfig;
use homer::homm::prompts::rasterize_polygon;
use homer::image::Mask;
use homer::inpaint::modes::Mode;
use homer::inpaint::{InpaintConfig, Inpainter, MiganMode, ViewSet, fill_views};
use homer::models::matcher::Matcher;
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::scene::{LoadOptions, Scene};
use nalgebra::{Point3, Vector3};

struct Args {
    scene: PathBuf,
    views: usize,
    size: f64,
}

fn parse_args() -> Args {
    let mut it = std::env::args().skip(1).filter(|a| a != "--bench");
    let mut args = Args {
        scene: PathBuf::new(),
        views: usize::MAX,
        size: 0.25,
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--views" => args.views = it.next().and_then(|v| v.parse().ok()).expect("--views N"),
            "--size" => args.size = it.next().and_then(|v| v.parse().ok()).expect("--size F"),
            _ => args.scene = PathBuf::from(a),
        }
    }
    assert!(
        !args.scene.as_os_str().is_empty(),
        "usage: phantom SCENE [--views N] [--size F]"
    );
    args
}

/// Convex hull (monotone chain) of 2D points.
fn convex_hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

fn main() {
    let args = parse_args();
    let scene = Scene::load(&args.scene, &LoadOptions::default()).expect("loading the scene");
    let n = scene.views.len().min(args.views);
    let views = &scene.views[..n];
    let mid = &views[n / 2];
    // Where the box goes: for cameras circling an object (DTU), the point nearest to every
    // optical axis (least squares), which is the object the capture looks at; for a
    // forward-facing capture (LLFF) the axes are nearly parallel, that point is ill-defined, and
    // the box goes on the middle view's axis at the median depth of the sparse points (else the
    // geometric mean of the near/far bounds), slightly below the image centre.
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    for v in views {
        let c = v.cam_to_world.center().coords;
        let d = (v
            .cam_to_world
            .camera_to_world(&Point3::new(0.0, 0.0, 1.0))
            .coords
            - c)
            .normalize();
        let p = nalgebra::Matrix3::identity() - d * d.transpose();
        a += p;
        rhs += p * c;
    }
    let smallest = a.symmetric_eigenvalues().min() / views.len() as f64;
    let converging = smallest > 0.02;
    let mut depths: Vec<f64> = scene
        .points
        .iter()
        .map(|p| mid.cam_to_world.world_to_camera(&p.xyz).z)
        .filter(|z| *z > 0.0)
        .collect();
    depths.sort_by(f64::total_cmp);
    let (centre_cam, depth) = match a.try_inverse().map(|inv| Point3::from(inv * rhs)) {
        Some(c) if converging => {
            let cam = mid.cam_to_world.world_to_camera(&c);
            (cam, cam.z)
        }
        _ => {
            let depth = if depths.is_empty() {
                let (near, far) = mid.near_far.expect("no points and no near/far bounds");
                (near * far).sqrt()
            } else {
                depths[depths.len() / 2]
            };
            (Point3::new(0.0, 0.03 * args.size * depth, depth), depth)
        }
    };
    // A box of side `size × depth`, axis-aligned with the middle camera.
    let half = 0.5 * args.size * depth;
    let corners_world: Vec<Point3<f64>> = (0..8)
        .map(|i| {
            let s = |b: usize| if i & b != 0 { half } else { -half };
            mid.cam_to_world
                .camera_to_world(&(centre_cam + Vector3::new(s(1), s(2), s(4))))
        })
        .collect();
    println!(
        "box placed {} (axes' smallest eigenvalue {smallest:.3})",
        if converging {
            "where the optical axes meet"
        } else {
            "on the middle view's axis"
        }
    );

    let mut images = Vec::new();
    let mut truth = Vec::new();
    let mut masks = Vec::new();
    let mut names = Vec::new();
    for (i, view) in views.iter().enumerate() {
        let photo = scene.load_image(i).expect("loading an image");
        let cam = scene.camera(view).scaled_to(photo.width(), photo.height());
        let projected: Option<Vec<[f64; 2]>> = corners_world
            .iter()
            .map(|p| {
                cam.project_pinhole(&view.cam_to_world.world_to_camera(p))
                    .map(|(u, v)| [u, v])
            })
            .collect();
        let Some(projected) = projected else {
            eprintln!("{}: the box is behind the camera; view skipped", view.name);
            continue;
        };
        let mask = rasterize_polygon(&convex_hull(projected), photo.width(), photo.height());
        let b = mask.bounding_box();
        if b.is_none_or(|b| b.width() < 16 || b.height() < 16) {
            eprintln!(
                "{}: the box is (nearly) out of frame; view skipped",
                view.name
            );
            continue;
        }
        // Painted: grey with a vertical shading ramp, so it is an object, not a hole.
        let b = mask.bounding_box().expect("non-empty");
        let mut painted = photo.clone();
        for (x, y, p) in painted.enumerate_pixels_mut() {
            if mask.get(x as i64, y as i64) {
                let t = (y - b.y0) as f32 / (b.height().max(1)) as f32;
                *p = image::Rgb([0.55 - 0.2 * t, 0.5 - 0.2 * t, 0.45 - 0.15 * t]);
            }
        }
        images.push(painted);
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
        2.0 * half,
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
    for (label, inpainter) in &inpainters {
        for mode in Mode::ALL {
            let start = Instant::now();
            let fill = fill_views(&set, inpainter.as_ref(), &mode.config(&base)).expect("fill");
            let seconds = start.elapsed().as_secs_f64() / images.len() as f64;
            let (mut p, mut s) = (0.0, 0.0);
            for (v, out) in fill.images.iter().enumerate() {
                p += psnr_masked(out, &truth[v], &masks[v])
                    .expect("psnr")
                    .min(99.0);
                let b = masks[v].bounding_box().expect("non-empty");
                s += ssim_in_box(out, &truth[v], &b).expect("ssim");
            }
            let k = fill.images.len() as f64;
            println!(
                "{:<12} {:<38} {:>7.2} dB {:>9.4} {:>8.2}",
                label,
                mode.label(),
                p / k,
                s / k,
                seconds
            );
        }
    }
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
