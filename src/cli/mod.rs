//! Subcommands of the `homer` binary. Each lives in its own file with its arguments; this file
//! only dispatches. Errors are `anyhow` with context and end the process with a message, never a
//! panic.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

mod demo;
mod eval;
mod export;
mod info;
mod masks;
mod points;
mod prompt;
mod remove;
mod render;
mod synth;
mod train;
mod view;

#[derive(Parser, Debug)]
#[command(
    name = "homer",
    version,
    about = "Remove objects from a multi-view capture and rebuild the scene without them"
)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    command: Command,
}

/// Options every subcommand takes.
#[derive(Args, Debug, Clone)]
pub struct CommonArgs {
    /// TOML configuration (see configs/); sections not given keep their defaults.
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    /// Override any configuration field, e.g. `--set synth.views=12` (repeatable).
    #[arg(long = "set", value_name = "SECTION.FIELD=VALUE", global = true)]
    pub overrides: Vec<String>,
    /// More log output (RUST_LOG overrides).
    #[arg(short, long, global = true)]
    pub verbose: bool,
}

impl CommonArgs {
    /// Loads the configuration, with `extra` overrides (from subcommand flags) applied last.
    pub fn load_config(&self, extra: &[String]) -> anyhow::Result<homer::config::Config> {
        self.load_config_with_preset(None, extra)
    }

    /// Like `load_config`, with a built-in preset under the `--config` file.
    pub fn load_config_with_preset(
        &self,
        preset: Option<homer::config::Preset<'_>>,
        extra: &[String],
    ) -> anyhow::Result<homer::config::Config> {
        let mut all = self.overrides.clone();
        all.extend_from_slice(extra);
        Ok(homer::config::load_with_preset(
            preset,
            self.config.as_deref(),
            &all,
        )?)
    }
}

/// Subcommand flags given on the command line, as `section.field=value` overrides applied after
/// `--config` and `--set` (flags left out are skipped).
pub fn flag_overrides(flags: &[(&str, Option<String>)]) -> Vec<String> {
    flags
        .iter()
        .filter_map(|(key, value)| value.as_ref().map(|v| format!("{key}={v}")))
        .collect()
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate a procedural removal scene with exact ground truth.
    Synth(synth::SynthArgs),
    /// Run the whole pipeline on a generated scene: synth, masks, removal, splats, renders, scores.
    Demo(demo::DemoArgs),
    /// Print what a scene folder contains, as homer loads it.
    Info(info::InfoArgs),
    /// Propagate object masks from prompts on one view to every view (HoMM).
    Masks(masks::MasksArgs),
    /// Remove the prompted objects from every view: masks, then inpainting across views.
    Remove(remove::RemoveArgs),
    /// Mark the objects on a view in the browser, see the masks, propagate and remove them.
    Prompt(prompt::PromptArgs),
    /// Show a trained model in 3D in the browser, with the scene's photographs to compare.
    View(view::ViewArgs),
    /// Train a radiance field on a scene's training views and score its held-out views.
    Train(train::TrainArgs),
    /// Render a trained model at a scene's test poses or along a camera path.
    Render(render::RenderArgs),
    /// Write the sparse points a splat run starts from (the scene's, or triangulated) as PLY.
    Points(points::PointsArgs),
    /// Write a trained splat model as a viewer file: .splat, .spz or compressed PLY.
    Export(export::ExportArgs),
    /// Score renders against ground truth (PSNR, SSIM, LPIPS, FID; full image and mask bbox).
    Eval(eval::EvalArgs),
}

pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    homer::progress::init_logging(cli.common.verbose);
    let result = match cli.command {
        Command::Synth(args) => synth::run(&cli.common, args),
        Command::Demo(args) => demo::run(&cli.common, args),
        Command::Info(args) => info::run(&cli.common, args),
        Command::Masks(args) => masks::run(&cli.common, args),
        Command::Remove(args) => remove::run(&cli.common, args),
        Command::Prompt(args) => prompt::run(&cli.common, args),
        Command::View(args) => view::run(&cli.common, args),
        Command::Train(args) => train::run(&cli.common, args),
        Command::Render(args) => render::run(&cli.common, args),
        Command::Eval(args) => eval::run(&cli.common, args),
        Command::Points(args) => points::run(&cli.common, args),
        Command::Export(args) => export::run(&cli.common, args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
