//! `homer remove`: masks (HoMM) and inpainting for every view, written as
//! `OUT/inpainted/<image name>.png`, `OUT/masks/` (as `homer masks` lays it out) and
//! `OUT/report.json` (per-stage timings; per view: its role, which views filled it, the
//! fraction invented) and `OUT/report.html` (per view: input, mask overlay, result).
//! [`remove_and_write`] is shared with `homer train --prompts` and `homer demo`, which keep the
//! result in memory for training.

use std::path::Path;

use anyhow::Context;
use clap::Args;

use homer::config::Config;
use homer::homm::Prompts;
use homer::image::RgbImage;
use homer::inpaint::{self, Removal, build_inpainter};
use homer::models::onnx::SessionOptions;
use homer::report::{RunReport, StageTiming};

use super::masks::{self, MasksArgs, mask_file_name};

#[derive(Args, Debug)]
pub struct RemoveArgs {
    #[command(flatten)]
    pub views: MasksArgs,
}

pub fn run(common: &super::CommonArgs, args: RemoveArgs) -> anyhow::Result<()> {
    let config = common.load_config(&[])?;
    let mut report = RunReport::new("remove", &config);
    let views = masks::load_views(&args.views, &mut report)?;
    let out = &args.views.out;
    remove_and_write(
        &config,
        &views.images,
        &views.names,
        &views.prompts,
        out,
        &mut report,
    )?;
    report.write(&out.join("report.json"))?;
    Ok(())
}

/// `out/report.html` of a removal: per view the input, its mask overlaid and the result.
fn removal_page(
    out: &Path,
    images: &[RgbImage],
    removal: &Removal,
    report: &RunReport,
) -> anyhow::Result<()> {
    let mut page =
        homer::report::html::Report::new(out, &format!("homer remove — {}", out.display()));
    let invented = report
        .metrics
        .get("mean_fraction_invented")
        .and_then(|v| v.as_f64());
    page.table(
        "Removal",
        &[
            "views",
            "masks (s)",
            "inpainting (s)",
            "masked pixels invented",
        ],
        vec![vec![
            removal.masks.view_names.len().to_string(),
            format!("{:.1}", removal.masks_seconds),
            format!("{:.1}", removal.inpaint_seconds),
            invented.map_or("—".into(), |f| format!("{:.1} %", 100.0 * f)),
        ]],
    );
    super::pages::removal_grid(
        &mut page,
        &removal.masks.view_names,
        images,
        &removal.masks.union_masks,
        &removal.fill.images,
        None,
    )?;
    super::pages::finish(page, report)
}

/// Builds the matcher, segmenter and inpainter the configuration names, removes the prompted
/// objects from `images` and writes the inpainted views and masks under `out`. Timings and
/// per-view records go into `report`; the removal is returned for training in memory.
pub(super) fn remove_and_write(
    config: &Config,
    images: &[RgbImage],
    names: &[String],
    prompts: &Prompts,
    out: &Path,
    report: &mut RunReport,
) -> anyhow::Result<Removal> {
    let session = SessionOptions {
        library: config.homm.onnx_library.clone(),
        threads: 0,
    };
    let matcher = masks::make_matcher(&config.homm, &session)?;
    let built = masks::make_segmenter(&config.homm, &session)?;
    let segmenter = built.segmenter;
    let built_inpainter =
        build_inpainter(&config.inpaint, &session).context("setting up the inpainter")?;
    built_inpainter.choice.log();
    let inpainter = &built_inpainter.inpainter;
    report.metric("segmenter", &built.choice);
    tracing::info!(
        "{} views, matcher {}, segmenter {}, inpainter {}",
        names.len(),
        matcher.name(),
        segmenter.name(),
        inpainter.name()
    );
    let removal = inpaint::remove(
        images,
        names,
        prompts,
        matcher.as_ref(),
        segmenter.as_ref(),
        inpainter.as_ref(),
        &config.homm,
        &config.inpaint,
    )?;
    for (stage, seconds) in [
        ("masks", removal.masks_seconds),
        ("inpaint", removal.inpaint_seconds),
    ] {
        report.timings.push(StageTiming {
            stage: stage.to_string(),
            seconds,
        });
    }

    report.stage("write", || -> anyhow::Result<()> {
        masks::write_masks(
            &removal.masks,
            prompts,
            matcher.name(),
            segmenter.name(),
            None,
            &out.join("masks"),
        )?;
        let dir = out.join("inpainted");
        homer::fsutil::ensure_dir(&dir)?;
        for (name, image) in removal.masks.view_names.iter().zip(&removal.fill.images) {
            let path = dir.join(mask_file_name(name));
            homer::image::save_rgb(image, &path)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    })?;
    let reports = &removal.fill.reports;
    let invented = reports.iter().map(|r| r.fraction_invented).sum::<f64>() / reports.len() as f64;
    report.metric("views", reports.len());
    report.metric("inpainter", &built_inpainter.choice);
    if let Some(check) = &built_inpainter.fill_check {
        report.metric("inpaint_fill_check", check.summary());
    }
    report.metric("mean_fraction_invented", invented);
    report.metric("view_fill", reports);
    report.metric("mask_status", &removal.masks.view_status);
    removal_page(out, images, &removal, report)?;
    println!(
        "{} views → {} (masks {:.1} s, inpainting {:.1} s, {:.1} % of masked pixels invented)",
        reports.len(),
        out.display(),
        removal.masks_seconds,
        removal.inpaint_seconds,
        100.0 * invented
    );
    Ok(removal)
}
