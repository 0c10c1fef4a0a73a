//! `homer info`: prints a loaded scene.

use std::path::PathBuf;

use clap::Args;

use super::CommonArgs;

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Scene folder.
    #[arg(long)]
    pub scene: PathBuf,
}

pub fn run(_common: &CommonArgs, args: InfoArgs) -> anyhow::Result<()> {
    anyhow::bail!("scene loading not built yet: {}", args.scene.display())
}
