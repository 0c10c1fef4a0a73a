//! `homer eval`: scores a folder of renders against ground truth (PSNR, SSIM; full image and
//! inside each mask's bounding box) and writes the scores as JSON.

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
    /// Masks named like the renders; their bounding boxes give the bbox scores.
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// JSON file to write.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(_common: &CommonArgs, args: EvalArgs) -> anyhow::Result<()> {
    let scores = homer::render::evaluate_folders(&args.renders, &args.gt, args.masks.as_deref())
        .context("evaluating renders")?;
    homer::fsutil::write_json_atomic(&args.out, &scores)?;
    println!(
        "{} images: PSNR {:.2} dB, SSIM {:.4}{}",
        scores.images.len(),
        scores.mean_psnr,
        scores.mean_ssim,
        match (scores.mean_bbox_psnr, scores.mean_bbox_ssim) {
            (Some(p), Some(s)) => format!("; bbox PSNR {p:.2} dB, SSIM {s:.4}"),
            (Some(p), None) => format!("; bbox PSNR {p:.2} dB"),
            _ => String::new(),
        }
    );
    Ok(())
}
