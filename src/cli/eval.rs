//! `homer eval`: scores a folder of renders against ground truth with the shared protocol
//! (`homer::eval::protocol`): PSNR, SSIM and LPIPS per view, full image and inside each mask's
//! bounding box, and FID/KID over the set (full images and box crops). Writes the scores, with
//! the protocol stated, as JSON.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::CommonArgs;

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[arg(long)]
    pub renders: PathBuf,
    #[arg(long)]
    pub gt: PathBuf,
    /// Masks, one for every render: named like it, or numbered (`out_00001.png` …) in the renders'
    /// sorted order as SPIn-NeRF's test_label/; within 2 % of the render's size they are resized.
    /// Their bounding boxes give the bbox scores.
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// JSON file to write (e.g. metrics.json).
    #[arg(long)]
    pub out: PathBuf,
    /// LPIPS: auto (when its weights are there), on (missing weights are an error), off.
    #[arg(long, value_name = "auto|on|off")]
    pub lpips: Option<String>,
    /// FID and KID: auto, on, off.
    #[arg(long, value_name = "auto|on|off")]
    pub fid: Option<String>,
    /// LPIPS backbone: alex (default) or vgg.
    #[arg(long, value_name = "alex|vgg")]
    pub lpips_net: Option<String>,
}

pub fn run(common: &CommonArgs, args: EvalArgs) -> anyhow::Result<()> {
    let config = common.load_config(&super::flag_overrides(&[
        ("eval.lpips", args.lpips.clone()),
        ("eval.fid", args.fid.clone()),
        ("eval.lpips_net", args.lpips_net.clone()),
    ]))?;
    let models = homer::eval::PerceptualModels::load(&config.eval)
        .context("loading the perceptual metrics")?;
    let scores = homer::render::evaluate_folders_with(
        &args.renders,
        &args.gt,
        args.masks.as_deref(),
        &models,
        true,
    )
    .context("evaluating renders")?;
    homer::fsutil::write_json_atomic(&args.out, &scores)?;
    println!("{}", scores.summary_line());
    for line in &scores.absent {
        println!("absent: {line}");
    }
    Ok(())
}
