//! `homer synth`: writes a generated scene.

use std::path::PathBuf;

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
    let mut extra = Vec::new();
    let pairs = [
        ("views", args.views.map(|v| v.to_string())),
        ("width", args.width.map(|v| v.to_string())),
        ("height", args.height.map(|v| v.to_string())),
        ("objects", args.objects.map(|v| v.to_string())),
        ("seed", args.seed.map(|v| v.to_string())),
    ];
    for (k, v) in pairs {
        if let Some(v) = v {
            extra.push(format!("synth.{k}={v}"));
        }
    }
    let config = common.load_config(&extra)?;
    anyhow::bail!(
        "synth generator not built yet (config {:?}, out {})",
        config.synth,
        args.out.display()
    )
}
