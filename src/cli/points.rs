//! `homer points`: the sparse points a splat run would start from, written as a standard PLY
//! for inspection (`gs.init` decides: the scene's own, or triangulated by homer from matches
//! between its training views). Also the hook `homer train` uses to choose its points.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use homer::config::Config;
use homer::models::onnx::SessionOptions;
use homer::points::{PointsOrigin, PosedImage, resolve_points, triangulates};
use homer::report::RunReport;
use homer::scene::{LoadOptions, Scene};
use homer::train::{TrainInput, scene_input};

use super::CommonArgs;

#[derive(Args, Debug)]
pub struct PointsArgs {
    /// Scene folder.
    #[arg(long)]
    pub scene: PathBuf,
    /// Image folder under the scene (e.g. images_8); default: the loader's preference.
    #[arg(long)]
    pub images: Option<String>,
    /// Output PLY file (a JSON record of how the points were made is written beside it).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(common: &CommonArgs, args: PointsArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let mut report = RunReport::new("points", &config);
    let scene = Scene::load(
        &args.scene,
        &LoadOptions {
            image_folder: args.images.clone(),
        },
    )
    .with_context(|| format!("loading the scene {}", args.scene.display()))?;
    let mut input =
        scene_input::train_input(&scene, false).context("reading the training views")?;
    let origin = choose_points(&config, &mut input, None, &mut report)?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        homer::fsutil::ensure_dir(parent)?;
    }
    homer::points::ply::save(&input.points, &args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    report.write(&args.out.with_extension("json"))?;
    println!("{} -> {}", origin.describe(), args.out.display());
    Ok(())
}

/// Replaces `input.points` by the points `gs.init` asks for (triangulating, with a cache in
/// `cache_dir`, when needed) and records where they came from.
pub(super) fn choose_points(
    config: &Config,
    input: &mut TrainInput,
    cache_dir: Option<&Path>,
    report: &mut RunReport,
) -> anyhow::Result<PointsOrigin> {
    let session = SessionOptions {
        library: config.homm.onnx_library.clone(),
        threads: 0,
    };
    let scene_points = std::mem::take(&mut input.points);
    let needs_matcher = triangulates(config.gs.init, !scene_points.is_empty());
    let views: Vec<PosedImage> = input.views.iter().map(PosedImage::from).collect();
    let mut matcher_choice = None;
    let (points, origin) = report.stage("points", || -> anyhow::Result<_> {
        // The matcher is only built when triangulation runs (XFeat loads weights); otherwise
        // resolve_points never calls the stand-in.
        let matcher: Box<dyn homer::models::matcher::Matcher> = if needs_matcher {
            let built = homer::models::build_points_matcher(&config.points, &config.homm, &session)
                .context("setting up the points matcher (points.matcher)")?;
            built.choice.log();
            matcher_choice = Some(built.choice);
            built.matcher
        } else {
            Box::new(homer::models::matcher_builtin::BuiltinMatcher::new(
                config.homm.builtin_matcher.clone(),
            ))
        };
        Ok(resolve_points(
            config.gs.init,
            scene_points,
            &views,
            matcher.as_ref(),
            &config.points,
            cache_dir,
            true,
        )?)
    })?;
    input.points = points;
    if let Some(choice) = matcher_choice {
        report.metric("points_matcher", &choice);
    }
    tracing::info!("initial points: {}", origin.describe());
    report.metric("points", &origin);
    Ok(origin)
}
