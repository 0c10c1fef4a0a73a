//! HoMM end to end on generated scenes: prompts on one view from its ground-truth mask (box +
//! interior points, what a user would click), propagated with the built-in matcher and segmenter,
//! compared with the exact per-view object masks.
//!
//! Threshold: the target is a mean IoU ≥ 0.90 over seeds and object counts (measured
//! with `scripts/` / the bench, reported in the branch notes). This test runs one small scene per
//! object count to stay fast, so it asserts a margin below that target (0.85 mean) plus a floor
//! per view (0.6) that catches a propagation that loses an object somewhere along the chain —
//! the failure mode a mean hides.

use homer::homm::{HommConfig, ObjectPrompt, Prompts, propagate_masks};
use homer::image::Mask;
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::models::segment_builtin::BuiltinSegmenter;
use homer::scene::Split;
use homer::synth::{SynthConfig, generate};

/// A user-like prompt for `mask`: its box and up to three interior points far from the edge.
pub fn prompt_from_mask(mask: &Mask) -> Option<ObjectPrompt> {
    let b = mask.bounding_box()?;
    let inner = mask.eroded(2);
    let source = if inner.is_empty() { mask } else { &inner };
    let (cx, cy) = source.centroid()?;
    let mut points = Vec::new();
    for (dx, dy) in [(0.0, 0.0), (-0.2, 0.0), (0.2, 0.0)] {
        let (x, y) = (cx + dx * b.width() as f64, cy + dy * b.height() as f64);
        if source.get(x.round() as i64, y.round() as i64) {
            points.push([x + 0.5, y + 0.5]);
        }
    }
    Some(ObjectPrompt {
        bbox: Some([
            b.x0 as f64,
            b.y0 as f64,
            b.x1 as f64 + 1.0,
            b.y1 as f64 + 1.0,
        ]),
        polygon: Vec::new(),
        points,
    })
}

fn run_scene(objects: u32, seed: u64) -> (f64, f64) {
    let synth = generate(&SynthConfig {
        views: 10,
        test_views: 0,
        width: 256,
        height: 192,
        objects,
        seed,
        ..Default::default()
    })
    .expect("generate");
    let views: Vec<_> = synth
        .views
        .iter()
        .filter(|v| v.split == Split::Train)
        .collect();
    let source = views.len() / 2;
    let prompts = Prompts {
        view: views[source].name.clone(),
        objects: views[source]
            .object_masks
            .iter()
            .map(|m| prompt_from_mask(m).expect("object visible in the source view"))
            .collect(),
        keep_points: Vec::new(),
    };
    let images: Vec<_> = views.iter().map(|v| v.image.clone()).collect();
    let names: Vec<_> = views.iter().map(|v| v.name.clone()).collect();
    let result = propagate_masks(
        &images,
        &names,
        &prompts,
        &BuiltinMatcher::default(),
        &BuiltinSegmenter::default(),
        &HommConfig::default(),
    )
    .expect("propagate");
    assert_eq!(result.union_masks.len(), views.len());
    assert_eq!(result.pair_homographies.len(), views.len() - 1);
    let mut ious = Vec::new();
    for (v, view) in views.iter().enumerate() {
        for (k, truth) in view.object_masks.iter().enumerate() {
            ious.push(result.object_masks[v][k].iou(truth));
        }
    }
    let mean = ious.iter().sum::<f64>() / ious.len() as f64;
    let worst = ious.iter().cloned().fold(1.0, f64::min);
    eprintln!("objects {objects} seed {seed}: mean IoU {mean:.3}, worst {worst:.3}");
    (mean, worst)
}

#[test]
fn propagated_masks_match_ground_truth() {
    for (objects, seed) in [(1, 1), (3, 2)] {
        let (mean, worst) = run_scene(objects, seed);
        assert!(mean >= 0.85, "objects {objects}: mean IoU {mean:.3}");
        assert!(worst >= 0.6, "objects {objects}: worst IoU {worst:.3}");
    }
}
