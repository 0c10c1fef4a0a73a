//! How low the box benchmark's box FID can go with so few held-out views: the held-out
//! photographs' box crops scored against box crops of *other photographs of the same place* (the
//! training views' photographs, cropped at the phantom's silhouette in them), in draws of the
//! held-out set's size. A removal whose box looked exactly like photographs of the scene would
//! score about this; it separates FID's small-sample floor from what the renders lack.
//!
//! Reads a phantom scene written with `--oracle` (`benches/phantom_scene.rs`: training views
//! unpainted, their silhouettes in `label/`, the held-out views' in `test_label/`); the crops are
//! the bbox protocol's own (`eval::metrics::crop` of the mask's bounding box), the features and
//! distances `homer eval`'s.
//!
//! `--fills DIR` (a removal's `remove/inpainted/`) scores, in the same draws, the training views'
//! fills against their photographs: what training starts from, on the same scale. It also scores
//! every training view's fill crop against its own photograph's (FID over the whole set, less noisy
//! than the draws, and mean LPIPS), the quick measure of a fill before any training.
//!
//! Run: `cargo bench --profile dev --bench box_fid_floor -- ORACLE_SCENE [--draws N] [--fills DIR]`

use std::path::PathBuf;

use homer::eval::fid::{frechet_distance, kernel_inception_distance};
use homer::eval::metrics::crop;
use homer::eval::protocol::{EvalConfig, PerceptualModels};
use homer::image::{Mask, RgbImage};
use homer::scene::{LoadOptions, Scene, Split};
use rand::SeedableRng;
use rand::seq::SliceRandom;

struct Args {
    scene: PathBuf,
    draws: usize,
    fills: Option<PathBuf>,
}

fn parse_args() -> Args {
    let mut it = std::env::args().skip(1).filter(|a| a != "--bench");
    let (mut scene, mut draws, mut fills) = (None, 0, None);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--draws" => draws = it.next().and_then(|v| v.parse().ok()).expect("--draws N"),
            "--fills" => fills = Some(PathBuf::from(it.next().expect("--fills DIR"))),
            _ => scene = Some(PathBuf::from(a)),
        }
    }
    let scene = scene
        .unwrap_or_else(|| panic!("usage: box_fid_floor ORACLE_SCENE [--draws N] [--fills DIR]"));
    Args {
        scene,
        draws,
        fills,
    }
}

/// The bbox protocol's crop of `image` at `mask`'s bounding box, when the mask shows the box.
fn box_crop(image: &RgbImage, mask: Option<Mask>) -> Option<RgbImage> {
    let b = mask?.bounding_box()?;
    crop(image, &b).ok()
}

fn main() {
    let Args {
        scene: root,
        draws,
        fills,
    } = parse_args();
    let scene = Scene::load(&root, &LoadOptions::default()).expect("loading the oracle scene");
    // With `--fills`, `filled[k]` is the fill crop of the view whose photograph's crop is `others[k]`.
    let (mut held_out, mut others, mut filled) = (Vec::new(), Vec::new(), Vec::new());
    for (i, view) in scene.views.iter().enumerate() {
        let image = scene.load_image(i).expect("loading a view");
        match view.split {
            Split::Test => held_out.extend(box_crop(
                &image,
                scene.load_test_mask(i).expect("reading a test_label mask"),
            )),
            Split::Train => {
                let mask = scene.load_mask(i).expect("reading a label mask");
                let Some(b) = mask.as_ref().and_then(Mask::bounding_box) else {
                    continue;
                };
                let Ok(photo) = crop(&image, &b) else {
                    continue;
                };
                if let Some(dir) = &fills {
                    let path = dir.join(std::path::Path::new(&view.name).with_extension("png"));
                    let fill = homer::image::load_rgb(&path)
                        .unwrap_or_else(|e| panic!("reading the fill {}: {e}", path.display()));
                    filled.push(crop(&fill, &b).expect("the fill has the photograph's size"));
                }
                others.push(photo);
            }
        }
    }
    let n = held_out.len();
    assert!(n >= 2, "{} held-out views show the box: FID needs two", n);
    let possible = others.len() / n;
    let draws = if draws == 0 {
        possible
    } else {
        draws.min(possible)
    };
    assert!(
        draws >= 1,
        "fewer training views show the box than held-out views"
    );

    let models = PerceptualModels::load(&EvalConfig::default()).expect("loading Inception");
    let net = models
        .inception
        .expect("FID weights missing: run scripts/setup.sh");
    let features = |set: &[&RgbImage]| net.features(set, 4).expect("Inception features");
    let truth = features(&held_out.iter().collect::<Vec<_>>());
    // Disjoint draws, so each is an independent set of photographs of the place.
    let mut order: Vec<usize> = (0..others.len()).collect();
    order.shuffle(&mut rand_pcg::Pcg64::seed_from_u64(0));
    println!(
        "{}: {n} held-out box crops against {draws} disjoint draws of {n} training-view photographs' \
         box crops",
        root.display()
    );
    let (mut fids, mut kids, mut fill_fids) = (Vec::new(), Vec::new(), Vec::new());
    for d in 0..draws {
        let picked = &order[d * n..(d + 1) * n];
        let draw: Vec<&RgbImage> = picked.iter().map(|&k| &others[k]).collect();
        let f = features(&draw);
        let fid = frechet_distance(&truth, &f).expect("FID");
        let kid = kernel_inception_distance(&truth, &f).expect("KID");
        let mut line = format!("draw {d}: FID {fid:.1}, KID {kid:.4}");
        if !filled.is_empty() {
            let fills: Vec<&RgbImage> = picked.iter().map(|&k| &filled[k]).collect();
            let fill_fid = frechet_distance(&f, &features(&fills)).expect("FID");
            line.push_str(&format!(
                "; these views' fills against them: FID {fill_fid:.1}"
            ));
            fill_fids.push(fill_fid);
        }
        println!("{line}");
        fids.push(fid);
        kids.push(kid);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (lo, hi) = fids
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
    if !fill_fids.is_empty() {
        println!("fills: FID mean {:.1}", mean(&fill_fids));
        let fills: Vec<&RgbImage> = filled.iter().collect();
        let photos: Vec<&RgbImage> = others.iter().collect();
        let whole = frechet_distance(&features(&photos), &features(&fills)).expect("FID");
        let net = models
            .lpips
            .as_ref()
            .expect("LPIPS weights missing: run scripts/setup.sh");
        // One pair at a time: the crops differ in size from view to view.
        let lpips: Vec<f64> = filled
            .iter()
            .zip(&others)
            .map(|(f, p)| net.distance(f, p).expect("LPIPS"))
            .collect();
        println!(
            "fills, all {} training views against their photographs: FID {whole:.1}, box LPIPS mean {:.4}",
            fills.len(),
            mean(&lpips)
        );
    }
    println!(
        "floor: FID mean {:.1} (range {lo:.1}–{hi:.1}), KID mean {:.4}",
        mean(&fids),
        mean(&kids)
    );
}
