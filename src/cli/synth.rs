//! `homer synth`: writes a generated scene.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::CommonArgs;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Output folder (created; must not already hold a scene).
    #[arg(long)]
    pub out: PathBuf,
    /// Training views (with objects).
    #[arg(long)]
    pub views: Option<u32>,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Number of removable objects.
    #[arg(long)]
    pub objects: Option<u32>,
    #[arg(long)]
    pub seed: Option<u64>,
}

pub fn run(common: &CommonArgs, args: SynthArgs) -> anyhow::Result<()> {
    let extra = super::flag_overrides(&[
        ("synth.views", args.views.map(|v| v.to_string())),
        ("synth.width", args.width.map(|v| v.to_string())),
        ("synth.height", args.height.map(|v| v.to_string())),
        ("synth.objects", args.objects.map(|v| v.to_string())),
        ("synth.seed", args.seed.map(|v| v.to_string())),
    ]);
    let config = common.load_config(&extra)?;
    let synth = &config.synth;
    let mut report = homer::report::RunReport::new("synth", &config);
    let total = u64::from(synth.views + synth.test_views);
    let bar = homer::progress::bar(total, "render");
    let scene = report
        .stage("generate", || {
            homer::synth::generate_with_progress(synth, || bar.inc(1))
        })
        .context("generating the scene")?;
    bar.finish_and_clear();
    report
        .stage("write", || homer::synth::write(&scene, &args.out))
        .with_context(|| format!("writing the scene to {}", args.out.display()))?;
    report.metric("views", scene.views.len());
    report.metric("points", scene.scene.points.len());
    let object_pixels: Vec<usize> = scene.views.iter().map(|v| v.union_mask.count()).collect();
    report.metric("union_mask_pixels", object_pixels);
    let record = args.out.join("run.json");
    report
        .write(&record)
        .with_context(|| format!("writing {}", record.display()))?;
    tracing::info!(
        out = %args.out.display(),
        views = scene.views.len(),
        seconds = scene.render_seconds,
        "scene written"
    );
    Ok(())
}
