//! `homer train`: fits a radiance field to a scene's training views, then renders and scores
//! the held-out views (`homer::pipeline::train`). The splats write OUT/model.ply, the NeRF
//! OUT/model (the format of `homer::field::nerf::model`); both write OUT/renders/test/<name>.png,
//! OUT/metrics.json (the same scores: PSNR, SSIM, LPIPS, FID/KID, full image and mask box),
//! OUT/before_after.mp4 (each training view as captured beside its render from the model),
//! OUT/run.json, OUT/report.html and OUT/checkpoint.bin (for `--resume`).

use std::path::PathBuf;

use clap::Args;

use homer::pipeline::train::{Backend, TrainRequest};

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(long, value_enum, default_value = "gs")]
    pub backend: Backend,
    /// Scene folder (COLMAP, LLFF, nerfstudio or SPIn-NeRF layout).
    #[arg(long)]
    pub scene: PathBuf,
    /// Image folder under the scene (e.g. images_8); default: the loader's preference.
    #[arg(long)]
    pub images: Option<String>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Training steps (overrides gs.steps or nerf.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Continue from OUT/checkpoint.bin.
    #[arg(long)]
    pub resume: bool,
    /// Ignore the pixels of each training view's mask (e.g. the objects to remove).
    #[arg(long)]
    pub ignore_masks: bool,
    /// Images with an alpha channel: leave their transparent pixels (alpha < 0.5) out of the
    /// loss, as Brush's masked alpha mode does, instead of training on them composited on black.
    #[arg(long)]
    pub alpha_mask: bool,
    /// Remove the prompted objects first (`homer remove`) and train on the inpainted views.
    #[arg(long)]
    pub prompts: Option<PathBuf>,
    /// Where to train: `auto` takes a hardware GPU when homer is built with `--features gpu`
    /// (both trainers have GPU kernels), else the CPU; `gpu` insists (lavapipe included).
    #[arg(long, value_enum, default_value = "auto")]
    pub device: homer::compute::DeviceRequest,
    /// Skip OUT/before_after.mp4 (it renders every training view once more after training).
    #[arg(long)]
    pub no_video: bool,
}

pub fn run(common: &super::CommonArgs, args: TrainArgs) -> anyhow::Result<()> {
    // `--steps N` as a configuration override of the backend's section.
    let steps: Vec<String> = args
        .steps
        .map(|s| format!("{}.steps={s}", args.backend.section()))
        .into_iter()
        .collect();
    let config = common.load_config(&steps)?;
    let request = TrainRequest {
        backend: args.backend,
        scene: args.scene,
        images: args.images,
        out: args.out,
        resume: args.resume,
        ignore_masks: args.ignore_masks,
        alpha_mask: args.alpha_mask,
        prompts: args.prompts,
        device: args.device,
        before_after: !args.no_video,
    };
    let outcome = homer::pipeline::train::train(&config, &request)?;
    println!("{}", outcome.summary);
    if outcome.test_views > 0 {
        println!("held-out {}", outcome.scores.summary_line());
    }
    Ok(())
}
