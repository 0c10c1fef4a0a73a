//! `homer points`: the sparse points a splat run would start from, written as a standard PLY
//! for inspection (`gs.init` decides: the scene's own, or triangulated by homer from matches
//! between its training views; `homer::pipeline::points` chooses, as for `homer train`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use homer::pipeline::points::choose_points;
use homer::report::RunReport;
use homer::scene::{LoadOptions, Scene};
use homer::train::scene_input;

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
    let mut input = scene_input::train_input(&scene, Default::default())
        .context("reading the training views")?;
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
