//! A removal scene with true answers made from a real capture, for the end-to-end box benchmark
//! (`scripts/eval_removal_box.sh`): a phantom box (`synth::phantom`) is placed in the scene and
//! painted into every training view, the held-out views keep their photographs (so they show the
//! true background, as SPIn-NeRF's test views do), and the box's silhouette in each held-out view
//! becomes its `test_label/` mask, so `homer train --prompts` scores the held-out views in both
//! protocols (full image and mask box) against the photographs. A prompt on one training view
//! (the box's bounding box and interior points, as a user would click) goes beside the scene.
//!
//! Writes `OUT/scene/` (the image folder under its own name with `label/` and `test_label/`, the
//! scene's pose files copied, and a `split.json` keeping the scene's own split) and
//! `OUT/prompts.json`. The input scene is only read.
//!
//! `--oracle` leaves the training views' photographs unpainted (the masks are still written):
//! the scene a perfect removal would hand to training, so splats trained on it give the box
//! figures the removal is bounded by at that step count, and its training views' box crops are
//! real photographs of the box's place for `benches/box_fid_floor.rs`.
//!
//! Run: `cargo bench --profile dev --bench phantom_scene -- SCENE OUT [--size F] [--oracle]`

use std::path::{Path, PathBuf};

use homer::homm::{ObjectPrompt, Prompts};
use homer::scene::{LoadOptions, Scene, Split};
use homer::synth::phantom::{paint, place};
use nalgebra::Point3;

struct Args {
    scene: PathBuf,
    out: PathBuf,
    size: f64,
    oracle: bool,
}

fn parse_args() -> Args {
    let mut it = std::env::args().skip(1).filter(|a| a != "--bench");
    let mut positional = Vec::new();
    let mut size = 0.25;
    let mut oracle = false;
    while let Some(a) = it.next() {
        match a.as_str() {
            "--size" => size = it.next().and_then(|v| v.parse().ok()).expect("--size F"),
            "--oracle" => oracle = true,
            _ => positional.push(PathBuf::from(a)),
        }
    }
    let [scene, out] = <[PathBuf; 2]>::try_from(positional)
        .unwrap_or_else(|_| panic!("usage: phantom_scene SCENE OUT [--size F] [--oracle]"));
    Args {
        scene,
        out,
        size,
        oracle,
    }
}

/// Copies a file or folder (the scene's pose files) into `to`.
fn copy_into(from: &Path, to: &Path) -> std::io::Result<()> {
    let target = to.join(from.file_name().expect("a named path"));
    if from.is_dir() {
        std::fs::create_dir_all(&target)?;
        for entry in std::fs::read_dir(from)? {
            copy_into(&entry?.path(), &target)?;
        }
        Ok(())
    } else {
        std::fs::copy(from, &target).map(|_| ())
    }
}

fn main() {
    let args = parse_args();
    let scene = Scene::load(&args.scene, &LoadOptions::default()).expect("loading the scene");
    let out_scene = args.out.join("scene");
    assert!(
        !out_scene.exists(),
        "{} exists; phantom_scene writes only new folders",
        out_scene.display()
    );
    let image_folder = scene
        .image_dir
        .file_name()
        .expect("the image folder has a name")
        .to_owned();
    let images_out = out_scene.join(&image_folder);
    for dir in ["label", "test_label"] {
        std::fs::create_dir_all(images_out.join(dir)).expect("creating the scene folders");
    }
    // The pose files, whatever the layout: everything beside the image folders that is not an
    // image folder itself (LLFF's poses_bounds.npy, COLMAP's sparse/, transforms.json, ...).
    for entry in std::fs::read_dir(&scene.root).expect("reading the scene folder") {
        let path = entry.expect("a folder entry").path();
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        if name.starts_with("images") || name == "split.json" {
            continue;
        }
        copy_into(&path, &out_scene).expect("copying the pose files");
    }

    let points: Vec<Point3<f64>> = scene.points.iter().map(|p| p.xyz).collect();
    let phantom = place(&scene.views, &points, args.size)
        .expect("no points, no near/far bounds and no meeting axes: nowhere to put the box");
    let mut split = homer::scene::split::SplitFile::default();
    let mut train_masks = Vec::new();
    let mut held_out_boxes = 0;
    for (i, view) in scene.views.iter().enumerate() {
        let photo = scene.load_image(i).expect("loading an image");
        let (w, h) = photo.dimensions();
        let camera = scene.camera(view).scaled_to(w, h);
        let mask = phantom
            .silhouette(&camera, &view.cam_to_world, w, h)
            .unwrap_or_else(|| homer::image::Mask::new(w, h));
        let file = Path::new(&view.name).with_extension("png");
        match view.split {
            Split::Train => {
                let shown = if args.oracle {
                    photo
                } else {
                    paint(&photo, &mask)
                };
                homer::image::save_rgb(&shown, &images_out.join(&view.name))
                    .expect("writing a training view");
                homer::image::save_mask(&mask, &images_out.join("label").join(&file))
                    .expect("writing a mask");
                split.train.push(view.name.clone());
                train_masks.push((view.name.clone(), mask));
            }
            Split::Test => {
                homer::image::save_rgb(&photo, &images_out.join(&view.name))
                    .expect("writing a held-out view");
                homer::image::save_mask(&mask, &images_out.join("test_label").join(&file))
                    .expect("writing a test mask");
                held_out_boxes += usize::from(!mask.is_empty());
                split.test.push(view.name.clone());
            }
        }
    }
    homer::scene::write_split_file(
        &out_scene.join(homer::scene::split::SPLIT_FILE),
        split
            .train
            .iter()
            .map(|n| (n.as_str(), Split::Train))
            .chain(split.test.iter().map(|n| (n.as_str(), Split::Test))),
    )
    .expect("writing split.json");

    // The click: on the middle training view that shows the box.
    let visible: Vec<&(String, homer::image::Mask)> = train_masks
        .iter()
        .filter(|(_, m)| {
            m.bounding_box()
                .is_some_and(|b| b.width() >= 16 && b.height() >= 16)
        })
        .collect();
    let (view, mask) = visible
        .get(visible.len() / 2)
        .expect("the box is visible in no training view");
    let prompts = Prompts {
        view: view.clone(),
        objects: vec![ObjectPrompt::from_mask(mask).expect("a visible box")],
        keep_points: Vec::new(),
    };
    prompts
        .save(&args.out.join("prompts.json"))
        .expect("writing prompts.json");
    let coverage = train_masks.iter().map(|(_, m)| m.coverage()).sum::<f64>()
        / train_masks.len().max(1) as f64;
    println!(
        "{}: box of side {:.3} at depth {:.3} ({}), {:.1} % of each training view; {} training \
         views {}, {} held-out views ({} show the box's place); prompt on {}",
        args.scene.display(),
        phantom.side,
        phantom.depth,
        if phantom.where_axes_meet {
            "where the optical axes meet"
        } else {
            "on the middle view's axis"
        },
        100.0 * coverage,
        split.train.len(),
        if args.oracle {
            "left unpainted (--oracle)"
        } else {
            "painted"
        },
        split.test.len(),
        held_out_boxes,
        view
    );
}
