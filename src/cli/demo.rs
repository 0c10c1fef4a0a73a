//! `homer demo`: the whole pipeline, end to end, on a scene homer generates itself
//! (`homer::pipeline::demo` says what it does). Short-run training settings
//! (`configs/fast.toml`) are built in as the demo's preset; `--config` and `--set` still
//! override them.

use std::path::PathBuf;

use clap::Args;

use homer::config::Preset;

use super::CommonArgs;

const DEMO_PRESET: Preset<'static> = Preset {
    name: "configs/fast.toml",
    toml: include_str!("../../configs/fast.toml"),
};

const DEFAULT_DEMO_STEPS: u64 = 600;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder (created; must be empty or absent: nothing is overwritten).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Training views of the generated scene.
    #[arg(long)]
    pub views: Option<u32>,
    /// Held-out test views (photographed without the objects).
    #[arg(long)]
    pub test_views: Option<u32>,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Objects to remove.
    #[arg(long)]
    pub objects: Option<u32>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Splat training steps (default: 600, unless `--config` or `--set gs.steps=` says otherwise).
    #[arg(long)]
    pub steps: Option<u64>,
}

pub fn run(common: &CommonArgs, args: DemoArgs) -> anyhow::Result<()> {
    // The fast preset's 1500 steps take a quarter of an hour on two cores; the demo is meant to
    // show every stage in a few minutes, so it trains less unless told otherwise.
    let user_sets_steps = common.config.is_some()
        || common
            .overrides
            .iter()
            .any(|o| o.trim_start().starts_with("gs.steps"));
    let steps = args
        .steps
        .or((!user_sets_steps).then_some(DEFAULT_DEMO_STEPS));
    let extra = super::flag_overrides(&[
        ("synth.views", args.views.map(|v| v.to_string())),
        ("synth.test_views", args.test_views.map(|v| v.to_string())),
        ("synth.width", args.width.map(|v| v.to_string())),
        ("synth.height", args.height.map(|v| v.to_string())),
        ("synth.objects", args.objects.map(|v| v.to_string())),
        ("synth.seed", args.seed.map(|v| v.to_string())),
        ("gs.steps", steps.map(|v| v.to_string())),
    ]);
    let config = common.load_config_with_preset(Some(DEMO_PRESET), &extra)?;
    let outcome = homer::pipeline::demo::run(&config, &args.out)?;
    println!("{}", outcome.scene_line);
    println!(
        "masks      IoU against ground truth: mean {:.3}, worst {:.3}",
        outcome.removal.mask_iou_mean, outcome.removal.mask_iou_worst
    );
    println!(
        "inpainting PSNR inside the true masks: {:.2} dB",
        outcome.removal.inpaint_psnr_in_mask
    );
    println!("splats     held-out {}", outcome.scores.summary_line());
    for line in &outcome.scores.absent {
        println!("absent     {line}");
    }
    println!("outputs    {} (open report.html)", args.out.display());
    Ok(())
}
