//! HoMM benchmark: time per view (matching, segmentation) and mask IoU against ground truth on
//! generated scenes, for the built-in matcher and XFeat (when its weights are present).
//!
//! `cargo bench --profile dev --bench homm -- [--width 1008] [--height 567] [--views 10] [--objects 1,3]
//! [--seeds 0,1,2] [--matchers builtin,xfeat]`. Prompts come from the source view's exact masks
//! (box + interior points), the source view is the middle one, and IoU is taken over the other
//! views. Scene generation is not timed. Also `--refits`, `--work-pixels`, `--grid`, `--refine`
//! (segmenter / radius-search overrides), `--segmenter builtin|sam|auto` (default builtin; `sam`
//! needs scripts/fetch_models.sh) and `--verbose` (per-view IoU and status).

use std::time::Instant;

use homer::homm::{HommConfig, ObjectPrompt, Prompts, propagate_masks};
use homer::models::matcher::Matcher;
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::models::onnx::SessionOptions;
use homer::models::xfeat::{XFeatMatcher, XFeatParams};
use homer::pipeline::models::build_segmenter;
use homer::synth::{SynthConfig, generate};

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn list(name: &str, default: &str) -> Vec<String> {
    arg(name, default.to_string())
        .split(',')
        .map(str::to_string)
        .collect()
}

fn main() {
    let (width, height, views) = (
        arg("--width", 1008u32),
        arg("--height", 567u32),
        arg("--views", 10u32),
    );
    let objects: Vec<u32> = list("--objects", "1,3")
        .iter()
        .filter_map(|s| s.parse().ok())
        .collect();
    let seeds: Vec<u64> = list("--seeds", "0,1,2")
        .iter()
        .filter_map(|s| s.parse().ok())
        .collect();
    let mut config = HommConfig::default();
    config.builtin.refits = arg("--refits", config.builtin.refits);
    config.builtin.work_pixels = arg("--work-pixels", config.builtin.work_pixels);
    config.anchor.grid_steps = arg("--grid", config.anchor.grid_steps);
    config.anchor.refine_steps = arg("--refine", config.anchor.refine_steps);
    let verbose = std::env::args().any(|a| a == "--verbose");
    let mut matchers: Vec<Box<dyn Matcher>> = Vec::new();
    for m in list("--matchers", "builtin,xfeat") {
        match m.as_str() {
            "builtin" => matchers.push(Box::new(BuiltinMatcher::new(
                config.builtin_matcher.clone(),
            ))),
            "xfeat" => match XFeatMatcher::new(&XFeatParams::default()) {
                Ok(x) => matchers.push(Box::new(x)),
                Err(e) => eprintln!("xfeat skipped: {e}"),
            },
            other => eprintln!("unknown matcher {other}"),
        }
    }
    let kind: String = arg("--segmenter", "builtin".to_string());
    config.segmenter = match serde_json::from_value(serde_json::Value::String(kind.clone())) {
        Ok(k) => k,
        Err(e) => {
            eprintln!("--segmenter {kind}: {e}");
            std::process::exit(2);
        }
    };
    let built = match build_segmenter(&config, &SessionOptions::default()) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("segmenter {kind}: {e}");
            std::process::exit(1);
        }
    };
    let segmenter = built.segmenter;
    println!(
        "HoMM bench: {width}×{height}, {views} views, segmenter {}, threads {}",
        built.choice.used,
        rayon::current_num_threads()
    );
    println!(
        "matcher   objects seed   mean IoU  worst IoU  union IoU   match ms/view   segment ms/view   total ms/view"
    );
    let mut all: Vec<(String, f64, f64)> = Vec::new();
    for &k in &objects {
        for &seed in &seeds {
            let synth = match generate(&SynthConfig {
                views,
                test_views: 0,
                width,
                height,
                objects: k,
                seed,
                ..Default::default()
            }) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("objects {k} seed {seed}: {e}");
                    continue;
                }
            };
            let source = synth.views.len() / 2;
            let Some(objs) = synth.views[source]
                .object_masks
                .iter()
                .map(ObjectPrompt::from_mask)
                .collect::<Option<Vec<_>>>()
            else {
                eprintln!("objects {k} seed {seed}: an object is not visible in the source view");
                continue;
            };
            let prompts = Prompts {
                view: synth.views[source].name.clone(),
                objects: objs,
                keep_points: Vec::new(),
            };
            let images: Vec<_> = synth.views.iter().map(|v| v.image.clone()).collect();
            let names: Vec<_> = synth.views.iter().map(|v| v.name.clone()).collect();
            for matcher in &matchers {
                let start = Instant::now();
                let r = match propagate_masks(
                    &images,
                    &names,
                    &prompts,
                    matcher.as_ref(),
                    segmenter.as_ref(),
                    &config,
                ) {
                    Ok(r) => r,
                    Err(e) => {
                        eprintln!("{} objects {k} seed {seed}: {e}", matcher.name());
                        continue;
                    }
                };
                let total = start.elapsed().as_secs_f64() * 1e3 / names.len() as f64;
                let mut ious = Vec::new();
                for (v, view) in synth.views.iter().enumerate() {
                    if v == source {
                        continue;
                    }
                    for (o, truth) in view.object_masks.iter().enumerate() {
                        ious.push(r.object_masks[v][o].iou(truth));
                    }
                }
                if verbose {
                    for (v, view) in synth.views.iter().enumerate() {
                        let per: Vec<String> = view
                            .object_masks
                            .iter()
                            .enumerate()
                            .map(|(o, t)| {
                                format!("{:.3} ({}px)", r.object_masks[v][o].iou(t), t.count())
                            })
                            .collect();
                        println!(
                            "  view {v}: {} {:?}",
                            per.join(" "),
                            r.view_status[v].objects
                        );
                    }
                }
                let union_ious: Vec<f64> = (0..synth.views.len())
                    .filter(|&v| v != source)
                    .map(|v| r.union_masks[v].iou(&synth.views[v].union_mask))
                    .collect();
                let union_mean = union_ious.iter().sum::<f64>() / union_ious.len().max(1) as f64;
                let mean = ious.iter().sum::<f64>() / ious.len().max(1) as f64;
                let worst = ious.iter().cloned().fold(1.0, f64::min);
                let n = r.view_status.len() as f64;
                let matching = r.view_status.iter().map(|s| s.matching_ms).sum::<f64>() / n;
                let segmentation = r.view_status.iter().map(|s| s.segmentation_ms).sum::<f64>() / n;
                println!(
                    "{:<9} {k:>7} {seed:>4}   {mean:>8.4}  {worst:>9.4}  {union_mean:>9.4}   {matching:>13.0}   {segmentation:>15.0}   {total:>13.0}",
                    matcher.name()
                );
                all.push((matcher.name().to_string(), mean, worst));
            }
        }
    }
    for m in &matchers {
        let rows: Vec<_> = all.iter().filter(|r| r.0 == m.name()).collect();
        if !rows.is_empty() {
            let mean = rows.iter().map(|r| r.1).sum::<f64>() / rows.len() as f64;
            let worst = rows.iter().map(|r| r.2).fold(1.0, f64::min);
            println!(
                "{}: mean IoU over {} scenes {mean:.4}, worst view {worst:.4}",
                m.name(),
                rows.len()
            );
        }
    }
}
