//! `homer masks`: HoMM mask propagation from prompts on one view to every view of a scene.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;

use homer::homm::{self, HommConfig, Prompts};
use homer::models::matcher::Matcher;
use homer::models::onnx::SessionOptions;
use homer::scene::{Scene, Split};

#[derive(Args, Debug)]
pub struct MasksArgs {
    /// Scene folder (COLMAP, LLFF or transforms.json).
    #[arg(long)]
    pub scene: PathBuf,
    /// Prompt file (JSON; see `homer::homm::prompts` for the format).
    #[arg(long, required_unless_present = "prompt_from_mask")]
    pub prompts: Option<PathBuf>,
    /// Instead of a prompt file: prompt one object on view NAME from that view's mask in the
    /// scene (its box and a few interior points, as a user would click). For evaluations.
    #[arg(long, value_name = "NAME", conflicts_with = "prompts")]
    pub prompt_from_mask: Option<String>,
    /// Compare the propagated union masks with the scene's own masks (where views have one):
    /// per-view IoU in summary.json, mean and worst printed (the source view excluded).
    #[arg(long)]
    pub evaluate: bool,
    /// Output folder; masks go to OUT/masks/.
    #[arg(long)]
    pub out: PathBuf,
    /// Image folder under the scene (e.g. images_4); default: the loader's choice.
    #[arg(long)]
    pub images: Option<String>,
    /// Propagate through test views too (by default test views are left out when they are
    /// object-free: SPIn-NeRF layout or split.json; LLFF-style held-out views are always in).
    #[arg(long)]
    pub all_views: bool,
}

/// `<image name>.png`: the view's file name with its extension replaced, so masks line up with
/// images by name whatever the image format.
pub fn mask_file_name(view_name: &str) -> String {
    let file = Path::new(view_name)
        .file_name()
        .map(PathBuf::from)
        .unwrap_or_else(|| view_name.into());
    file.with_extension("png").to_string_lossy().into_owned()
}

/// What `homer masks` and `homer remove` both start from: the scene, the views taking part (in
/// scene order), their images and the prompts.
pub(super) struct LoadedViews {
    pub scene: Scene,
    pub indices: Vec<usize>,
    pub names: Vec<String>,
    pub images: Vec<homer::image::RgbImage>,
    pub prompts: Prompts,
}

/// Loads the scene, picks the views (training views when the scene has a split, plus the source
/// view) and reads their images and the prompts.
pub(super) fn load_views(
    args: &MasksArgs,
    report: &mut homer::report::RunReport,
) -> anyhow::Result<LoadedViews> {
    let options = homer::scene::LoadOptions {
        image_folder: args.images.clone(),
    };
    let scene = Scene::load(&args.scene, &options)
        .with_context(|| format!("loading scene {}", args.scene.display()))?;
    let prompts = match (&args.prompts, &args.prompt_from_mask) {
        (Some(path), _) => Prompts::load(path)?,
        (None, Some(view)) => prompts_from_scene_mask(&scene, view)?,
        (None, None) => bail!("give --prompts FILE or --prompt-from-mask VIEW"),
    };
    // Test views are left out only where they are photographed without the objects (a
    // SPIn-NeRF layout, or a split.json as homer's generator writes); LLFF's every-8th held-out
    // views show the objects like every other view, so they get masks too.
    let has_split = scene.views.iter().any(|v| v.split == Split::Train)
        && scene.views.iter().any(|v| v.split == Split::Test)
        && scene.split_rule() != homer::scene::SplitRule::LlffEvery8;
    let indices: Vec<usize> = (0..scene.views.len())
        .filter(|&i| {
            args.all_views
                || !has_split
                || scene.views[i].split == Split::Train
                || scene.views[i].name == prompts.view
        })
        .collect();
    if indices.is_empty() {
        bail!("scene {} has no views", args.scene.display());
    }
    let names: Vec<String> = indices
        .iter()
        .map(|&i| scene.views[i].name.clone())
        .collect();
    if !names.contains(&prompts.view) {
        bail!(
            "{}: view {} is not among the scene's {} views (e.g. {})",
            args.prompts
                .as_deref()
                .unwrap_or(Path::new("--prompt-from-mask"))
                .display(),
            prompts.view,
            names.len(),
            names[0]
        );
    }
    let images = report.stage("load_images", || {
        indices
            .iter()
            .map(|&i| {
                scene
                    .load_image(i)
                    .with_context(|| format!("loading image of view {}", scene.views[i].name))
            })
            .collect::<anyhow::Result<Vec<_>>>()
    })?;
    Ok(LoadedViews {
        scene,
        indices,
        names,
        images,
        prompts,
    })
}

pub fn run(common: &super::CommonArgs, args: MasksArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let cfg: &HommConfig = &config.homm;
    let mut report = homer::report::RunReport::new("masks", &config);
    let views = load_views(&args, &mut report)?;
    let session = SessionOptions {
        library: cfg.onnx_library.clone(),
        threads: 0,
    };
    let matcher = make_matcher(cfg, &session)?;
    let built = make_segmenter(cfg, &session)?;
    report.metric("segmenter", &built.choice);
    let segmenter = built.segmenter;
    tracing::info!(
        "{} views, matcher {}, segmenter {}",
        views.names.len(),
        matcher.name(),
        segmenter.name()
    );
    let result = report.stage("propagate", || {
        homm::propagate_masks(
            &views.images,
            &views.names,
            &views.prompts,
            matcher.as_ref(),
            segmenter.as_ref(),
            cfg,
        )
    })?;

    let evaluation = if args.evaluate {
        Some(evaluate(&views.scene, &views.indices, &result)?)
    } else {
        None
    };
    let masks_dir = args.out.join("masks");
    report.stage("write", || {
        write_masks(
            &result,
            &views.prompts,
            matcher.name(),
            segmenter.name(),
            evaluation.as_ref(),
            &masks_dir,
        )
    })?;
    let flagged = result.view_status.iter().filter(|s| !s.is_ok()).count();
    report.metric("views", result.view_names.len());
    report.metric("flagged_views", flagged);
    let per_view: f64 = result
        .view_status
        .iter()
        .map(|s| s.matching_ms + s.segmentation_ms)
        .sum::<f64>()
        / result.view_status.len() as f64;
    report.metric("mean_ms_per_view", per_view);
    if let Some(e) = &evaluation {
        report.metric("iou_mean", e.mean);
        report.metric("iou_worst", e.worst);
        println!(
            "IoU against the scene masks over {} views (source excluded): mean {:.4}, worst {:.4} ({})",
            e.per_view.len(),
            e.mean,
            e.worst,
            e.worst_view
        );
    }
    report.write(&masks_dir.join("run.json"))?;
    println!(
        "{} views → {} ({} flagged, {:.0} ms/view)",
        result.view_names.len(),
        masks_dir.display(),
        flagged,
        per_view
    );
    Ok(())
}

/// Writes HoMM's masks as `homer masks` lays them out: `masks_dir/union/<name>.png`,
/// `masks_dir/object_<k>/<name>.png`, `masks_dir/prompts.json` and `masks_dir/summary.json`.
/// Shared with `homer remove`.
pub(super) fn write_masks(
    result: &homm::MaskPropagation,
    prompts: &Prompts,
    matcher: &str,
    segmenter: &str,
    evaluation: Option<&Evaluation>,
    masks_dir: &Path,
) -> anyhow::Result<()> {
    let union_dir = masks_dir.join("union");
    homer::fsutil::ensure_dir(&union_dir)?;
    for (v, name) in result.view_names.iter().enumerate() {
        let file = mask_file_name(name);
        homer::image::save_mask(&result.union_masks[v], &union_dir.join(&file))?;
        for (k, m) in result.object_masks[v].iter().enumerate() {
            let dir = masks_dir.join(format!("object_{k}"));
            homer::fsutil::ensure_dir(&dir)?;
            homer::image::save_mask(m, &dir.join(&file))?;
        }
    }
    homer::fsutil::write_json_atomic(&masks_dir.join("prompts.json"), prompts)?;
    let summary = serde_json::json!({
        "evaluation": evaluation,
        "source_view": result.view_names[result.source_index],
        "matcher": matcher,
        "segmenter": segmenter,
        // Views to review: a homography that fell back, a refined mask far from its warped
        // mask (homm.flag_refined_iou), the coarse mask kept, or an empty source segmentation.
        "flagged_views": result.view_status.iter().filter(|s| !s.is_ok()).map(|s| &s.view).collect::<Vec<_>>(),
        "views": result.view_status,
        "pairs": result.pair_homographies.iter().map(|h| h.as_ref().map(|h| {
            let m = h.matrix();
            (0..3).map(|r| (0..3).map(|c| m[(r, c)]).collect::<Vec<f64>>()).collect::<Vec<_>>()
        })).collect::<Vec<_>>(),
    });
    homer::fsutil::write_json_atomic(&masks_dir.join("summary.json"), &summary)?;
    Ok(())
}

pub(super) fn make_matcher(
    cfg: &HommConfig,
    session: &SessionOptions,
) -> anyhow::Result<Box<dyn Matcher>> {
    homer::models::build_matcher(cfg, session).context("setting up the matcher (homm.matcher)")
}

/// The segmenter the configuration names (the library's factory), its choice logged.
pub(super) fn make_segmenter(
    cfg: &HommConfig,
    session: &SessionOptions,
) -> anyhow::Result<homer::models::BuiltSegmenter> {
    let built = homer::models::build_segmenter(cfg, session).context("setting up the segmenter")?;
    built.choice.log();
    Ok(built)
}

fn prompts_from_scene_mask(scene: &Scene, view: &str) -> anyhow::Result<Prompts> {
    let index = scene
        .views
        .iter()
        .position(|v| v.name == view)
        .with_context(|| format!("--prompt-from-mask: no view named {view}"))?;
    let mask = scene
        .load_mask(index)?
        .with_context(|| format!("--prompt-from-mask: view {view} has no mask in the scene"))?;
    let object = homm::ObjectPrompt::from_mask(&mask)
        .with_context(|| format!("--prompt-from-mask: the mask of {view} is empty"))?;
    Ok(Prompts {
        view: view.to_string(),
        objects: vec![object],
        keep_points: Vec::new(),
    })
}

#[derive(serde::Serialize)]
pub(super) struct Evaluation {
    mean: f64,
    worst: f64,
    worst_view: String,
    per_view: Vec<(String, f64)>,
}

/// IoU of each non-source view's union mask against the scene's mask of that view.
fn evaluate(
    scene: &Scene,
    indices: &[usize],
    result: &homm::MaskPropagation,
) -> anyhow::Result<Evaluation> {
    let mut per_view = Vec::new();
    for (v, &i) in indices.iter().enumerate() {
        if v == result.source_index {
            continue;
        }
        if let Some(truth) = scene.load_mask(i)? {
            per_view.push((
                result.view_names[v].clone(),
                result.union_masks[v].iou(&truth),
            ));
        }
    }
    if per_view.is_empty() {
        bail!("--evaluate: the scene has no masks for the propagated views");
    }
    let mean = per_view.iter().map(|p| p.1).sum::<f64>() / per_view.len() as f64;
    let (worst_view, worst) = per_view
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .cloned()
        .unwrap_or_default();
    Ok(Evaluation {
        mean,
        worst,
        worst_view,
        per_view,
    })
}
