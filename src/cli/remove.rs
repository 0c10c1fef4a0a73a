//! `homer remove`: masks (HoMM) and inpainting for every view (`homer::pipeline::remove`),
//! written as `OUT/inpainted/<image name>.png`, `OUT/masks/` (as `homer masks` lays it out),
//! `OUT/report.json` (per-stage timings; per view: its role, which views filled it, the fraction
//! invented) and `OUT/report.html` (per view: input, mask overlay, result).

use clap::Args;

use homer::pipeline::views::load_views;
use homer::report::RunReport;

use super::masks::MasksArgs;

#[derive(Args, Debug)]
pub struct RemoveArgs {
    #[command(flatten)]
    pub views: MasksArgs,
}

pub fn run(common: &super::CommonArgs, args: RemoveArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let mut report = RunReport::new("remove", &config);
    let views = load_views(&args.views.request()?, &mut report)?;
    let out = &args.views.out;
    let geometry = homer::pipeline::points::removal_geometry(&config, &views, &mut report)?;
    let outcome = homer::pipeline::remove::remove_and_write(
        &config,
        &views.images,
        &views.names,
        &views.prompts,
        Some(&geometry),
        None,
        out,
        &mut report,
    )?;
    report.write(&out.join("report.json"))?;
    println!("{}", outcome.summary_line(out));
    Ok(())
}
