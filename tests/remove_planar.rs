//! Multi-view inpainting on a generated textured plane with ground truth: real background from
//! other views must beat invented pixels by far, and no mode may touch pixels outside the masks.

use homer::image::Mask;
use homer::inpaint::modes::{Mode, format_scores, score_modes};
use homer::inpaint::{InpaintConfig, PatchMatchInpainter, ViewSet};
use homer::synth::planar::{PlanarParams, planar_scene};

#[test]
fn background_from_views_beats_invention_on_a_textured_plane() {
    let scene = planar_scene(&PlanarParams::default());
    let objects: Vec<Vec<Mask>> = scene.masks.iter().map(|m| vec![m.clone()]).collect();
    let set = ViewSet {
        images: &scene.images,
        view_names: &scene.view_names,
        source_index: scene.images.len() / 2,
        object_masks: &objects,
        union_masks: &scene.masks,
        pair_homographies: &scene.pair_homographies,
        geometry: None,
    };
    let config = InpaintConfig::default();
    let inpainter = PatchMatchInpainter::new(config.patchmatch.clone());
    let scores = score_modes(&set, &scene.truth, &inpainter, &config).unwrap();
    println!(
        "{}",
        format_scores("planar scene, exact homographies", &scores)
    );
    let psnr = |m: Mode| scores.iter().find(|s| s.mode == m).unwrap().psnr_in_mask;
    for s in &scores {
        assert_eq!(
            s.max_change_outside, 0.0,
            "{:?} changed pixels outside the mask",
            s.mode
        );
    }
    // The wall behind the object is visible in other views, so copying it is exact but for
    // resampling. The ceiling: the true background of the neighbouring view, warped by the exact
    // homography (bilinear, as every warp here), scored the same way.
    let mut ceiling = 0.0;
    for v in 0..set.images.len() {
        let u = if v + 1 < set.images.len() {
            v + 1
        } else {
            v - 1
        };
        let h = set.chain(u, v).unwrap();
        let (w, ht) = scene.truth[v].dimensions();
        let (warped, _) = homer::geometry::warp::warp_rgb(&scene.truth[u], &h, w, ht);
        ceiling += homer::eval::metrics::psnr_masked(&warped, &scene.truth[v], &scene.masks[v])
            .unwrap()
            / set.images.len() as f64;
    }
    println!("resampling ceiling (true background of a neighbour, warped): {ceiling:.2} dB");
    let best = psnr(Mode::WarpBackground);
    assert!(
        best >= 28.0 && best >= ceiling - 1.5,
        "{best} vs ceiling {ceiling}: {scores:?}"
    );
    // Invented bricks are plausible but not the true ones: several dB lower.
    assert!(
        psnr(Mode::WarpBackground) > psnr(Mode::Warp) + 5.0,
        "{scores:?}"
    );
    assert!(
        psnr(Mode::WarpBackground) > psnr(Mode::PerView) + 5.0,
        "{scores:?}"
    );
}
