//! `homer prompt`: a local web page to mark the objects to remove on one view, see the masks as
//! one clicks, propagate them and run the removal (see `homer::serve`). The server borrows the
//! models the pipeline's factories build for the configuration (as `homer masks` does) and runs
//! `homer remove`'s own function, so the page writes exactly what the command would.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use clap::Args;

use homer::serve::{Listener, Models, ServeOptions, Workspace, WorkspaceOptions};

#[derive(Args, Debug)]
pub struct PromptArgs {
    /// Scene folder (COLMAP, LLFF or transforms.json).
    #[arg(long)]
    pub scene: PathBuf,
    /// Output folder: Save writes OUT/prompts.json, Remove writes what `homer remove --out OUT`
    /// writes. Default: out/prompt-<scene folder name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Port to listen on (0: any free port; the address is printed).
    #[arg(long, default_value_t = 8640)]
    pub port: u16,
    /// Address to listen on. The page has no login: keep it on the loopback unless the network
    /// is yours.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Image folder under the scene (e.g. images_4); default: the loader's choice.
    #[arg(long)]
    pub images: Option<String>,
    /// Offer test views too (by default only training views when the scene has a split).
    #[arg(long)]
    pub all_views: bool,
    /// Prompt file to start from (default: OUT/prompts.json when it exists).
    #[arg(long)]
    pub prompts: Option<PathBuf>,
}

pub fn run(common: &super::CommonArgs, args: PromptArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let out = args.out.clone().unwrap_or_else(|| default_out(&args.scene));
    let mut workspace = Workspace::load(
        &args.scene,
        &out,
        &WorkspaceOptions {
            images: args.images.clone(),
            all_views: args.all_views,
            prompts: args.prompts.clone(),
        },
    )
    .with_context(|| format!("setting up the page for {}", args.scene.display()))?;
    workspace
        .complete_points_for_the_check(&config)
        .with_context(|| format!("setting up the page for {}", args.scene.display()))?;
    let models = Models::from_config(&config, &workspace)?;
    let listener = Listener::bind(&args.host, args.port)?;
    if !listener.local_addr().ip().is_loopback() {
        tracing::warn!(
            "listening on {}: anyone who can reach this address can use the page (no login)",
            listener.local_addr()
        );
    }
    println!(
        "homer prompt: {} views of {}, segmenter {}, output {}\nopen {}  (Ctrl-C stops)",
        workspace.names.len(),
        args.scene.display(),
        models.segmenter.name(),
        out.display(),
        listener.url()
    );
    std::io::stdout().flush().ok();
    // Runs until the process is interrupted: nothing is left half-written by a stop, because
    // every output goes through a temporary name.
    let stop = AtomicBool::new(false);
    homer::serve::serve(
        &listener,
        &workspace,
        &models,
        &ServeOptions::default(),
        &stop,
    );
    Ok(())
}

/// `out/prompt-<scene folder name>` under the working directory.
fn default_out(scene: &Path) -> PathBuf {
    let name = std::fs::canonicalize(scene)
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "scene".into());
    PathBuf::from("out").join(format!("prompt-{name}"))
}
