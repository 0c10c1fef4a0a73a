//! Loads the real scenes in `/work/shared/data` (or `../shared/data` beside the crate) when they
//! are present, and checks what is known about them: view count, resolution, intrinsics scaled
//! from the full-size hwf, splits, masks. Prints "skipped: not found" on machines without them.

use std::path::PathBuf;

use homer::scene::{LoadOptions, PoseSource, Scene, Split};

fn data_root() -> Option<PathBuf> {
    let candidates = [
        PathBuf::from("/work/shared/data"),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    ];
    candidates.into_iter().find(|p| p.is_dir())
}

fn load(name: &str) -> Option<Scene> {
    let Some(root) = data_root().map(|r| r.join(name)).filter(|p| p.is_dir()) else {
        println!("skipped: {name} not found");
        return None;
    };
    let scene = Scene::load(&root, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("loading {}: {e}", root.display()));
    println!("{}", scene.summary());
    Some(scene)
}

#[test]
fn llff_fern_loads() {
    let Some(scene) = load("llff_fern") else {
        return;
    };
    assert_eq!(scene.pose_source, PoseSource::LlffPosesBounds);
    assert_eq!(scene.views.len(), 20);
    assert_eq!(scene.cameras.len(), 1);
    let cam = scene.camera(&scene.views[0]);
    assert_eq!((cam.width, cam.height), (504, 378));
    // hwf at 4032×3024 scaled by 1/8; principal point at the centre.
    assert_eq!((cam.cx(), cam.cy()), (252.0, 189.0));
    assert!(cam.fx() > 300.0 && cam.fx() < 600.0, "fx {}", cam.fx());
    assert!(!scene.points.is_empty(), "fern ships points3D.bin");
    let test: Vec<usize> = (0..scene.views.len())
        .filter(|&i| scene.views[i].split == Split::Test)
        .collect();
    assert_eq!(test, vec![0, 8, 16]);
    for view in &scene.views {
        let r = view.cam_to_world.rotation;
        assert!(
            (r.determinant() - 1.0).abs() < 1e-6,
            "{}: not a rotation",
            view.name
        );
    }
}

#[test]
fn dtu_scan24_loads_with_masks() {
    let Some(scene) = load("dtu_scan24") else {
        return;
    };
    assert_eq!(scene.pose_source, PoseSource::LlffPosesBounds);
    assert_eq!(scene.views.len(), 49);
    let cam = scene.camera(&scene.views[0]);
    assert_eq!((cam.width, cam.height), (400, 300));
    assert!(scene.views.iter().all(|v| v.mask_path.is_some()));
    let mask = scene.load_mask(0).unwrap().unwrap();
    assert!(mask.count() > 0 && mask.count() < 400 * 300);
    assert!(scene.points.is_empty());
}
