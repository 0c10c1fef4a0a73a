//! `homer masks`: HoMM mask propagation from prompts on one view to every view of a scene
//! (`homer::pipeline::masks`).

use std::path::PathBuf;

use clap::Args;

use homer::pipeline::views::{PromptSource, ViewsRequest, load_views};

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

impl MasksArgs {
    /// The pipeline's request for these arguments.
    pub fn request(&self) -> anyhow::Result<ViewsRequest> {
        let prompts = match (&self.prompts, &self.prompt_from_mask) {
            (Some(path), _) => PromptSource::File(path.clone()),
            (None, Some(view)) => PromptSource::SceneMask(view.clone()),
            (None, None) => anyhow::bail!("give --prompts FILE or --prompt-from-mask VIEW"),
        };
        Ok(ViewsRequest {
            scene: self.scene.clone(),
            prompts,
            images: self.images.clone(),
            all_views: self.all_views,
        })
    }
}

pub fn run(common: &super::CommonArgs, args: MasksArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let mut report = homer::report::RunReport::new("masks", &config);
    let views = load_views(&args.request()?, &mut report)?;
    let masks_dir = args.out.join("masks");
    let outcome = homer::pipeline::masks::propagate_and_write(
        &config,
        &views,
        args.evaluate,
        &masks_dir,
        &mut report,
    )?;
    if let Some(e) = &outcome.evaluation {
        println!(
            "IoU against the scene masks over {} views (source excluded): mean {:.4}, worst {:.4} ({})",
            e.per_view.len(),
            e.mean,
            e.worst,
            e.worst_view
        );
    }
    println!(
        "{} views → {} ({} flagged, {:.0} ms/view)",
        outcome.propagation.view_names.len(),
        masks_dir.display(),
        outcome.flagged,
        outcome.mean_ms_per_view
    );
    Ok(())
}
