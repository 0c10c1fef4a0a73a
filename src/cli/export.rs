//! `homer export`: writes a trained splat model as a file the web viewers open — `.splat`
//! (antimatter15), `.spz` (Niantic, version 3) or PlayCanvas's compressed PLY — through
//! `homer::pipeline::export`.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use homer::field::gs::export::Format;

use super::CommonArgs;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FormatArg {
    /// antimatter15's .splat: 32 bytes a splat, no view-dependent colour.
    Splat,
    /// Niantic's .spz (version 3, gzip): about a tenth of the PLY, SH kept.
    Spz,
    /// PlayCanvas/SuperSplat's chunked .compressed.ply, SH kept.
    PlyCompressed,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Splat => Format::Splat,
            FormatArg::Spz => Format::Spz,
            FormatArg::PlyCompressed => Format::PlyCompressed,
        }
    }
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The splat model: homer's model.ply (any 3DGS .ply), or a .splat or .spz.
    #[arg(long)]
    pub model: PathBuf,
    /// The file format to write.
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// The output file (written atomically; viewers expect .splat, .spz or .compressed.ply).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(_common: &CommonArgs, args: ExportArgs) -> anyhow::Result<()> {
    let format = Format::from(args.format);
    let done = homer::pipeline::export::export_model(&args.model, format, &args.out)?;
    println!(
        "{} splats (SH degree {}) -> {} ({}, {:.1} MB, {:.2} s)",
        done.splats,
        if format == Format::Splat {
            0
        } else {
            done.sh_degree
        },
        args.out.display(),
        format.name(),
        done.bytes as f64 / 1e6,
        done.seconds
    );
    Ok(())
}
