//! The points a splat run starts from, as a pipeline stage: `gs.init` decides between the scene's
//! own sparse points and points homer triangulates from matches between the training views
//! (building the points matcher only when it triangulates, since XFeat loads weights). `homer
//! points` writes what this chooses; `homer train` starts from it.

use std::path::Path;

use super::error::{Context, PipelineError};
use super::models::{build_points_matcher, session_options};
use super::views::LoadedViews;
use crate::config::Config;
use crate::image::RgbImage;
use crate::inpaint::FillGeometry;
use crate::models::matcher::Matcher;
use crate::points::{InitMode, PointsOrigin, PosedImage, resolve_points, triangulates};
use crate::report::RunReport;
use crate::train::TrainInput;

/// Replaces `input.points` by the points `gs.init` asks for (triangulating, with a cache in
/// `cache_dir`, when needed) and records where they came from.
pub fn choose_points(
    config: &Config,
    input: &mut TrainInput,
    cache_dir: Option<&Path>,
    report: &mut RunReport,
) -> Result<PointsOrigin, PipelineError> {
    let session = session_options(&config.homm);
    let scene_points = std::mem::take(&mut input.points);
    let needs_matcher = triangulates(config.gs.init, !scene_points.is_empty());
    let views: Vec<PosedImage> = input.views.iter().map(PosedImage::from).collect();
    let mut matcher_choice = None;
    let (points, origin) = report.stage("points", || -> Result<_, PipelineError> {
        // The matcher is only built when triangulation runs; otherwise resolve_points never
        // calls the stand-in.
        let matcher: Box<dyn Matcher> = if needs_matcher {
            let built = build_points_matcher(&config.points, &config.homm, &session)
                .context("setting up the points matcher (points.matcher)")?;
            built.choice.log();
            matcher_choice = Some(built.choice);
            built.matcher
        } else {
            Box::new(crate::models::matcher_builtin::BuiltinMatcher::new(
                config.homm.builtin_matcher.clone(),
            ))
        };
        Ok(resolve_points(
            config.gs.init,
            scene_points,
            &views,
            matcher.as_ref(),
            &config.points,
            cache_dir,
            true,
        )?)
    })?;
    input.points = points;
    if let Some(choice) = matcher_choice {
        report.metric("points_matcher", &choice);
    }
    tracing::info!("initial points: {}", origin.describe());
    report.metric("points", &origin);
    Ok(origin)
}

/// The cameras and points `homer masks` and `homer remove` check and fill by: the views'
/// cameras and the scene's points, completed by [`complete_for_the_check`].
pub fn removal_geometry(
    config: &Config,
    views: &LoadedViews,
    report: &mut RunReport,
) -> Result<FillGeometry, PipelineError> {
    let mut geometry = views.fill_geometry();
    complete_for_the_check(config, &views.images, &mut geometry, report)?;
    Ok(geometry)
}

/// Where `geometry` has no points and `homm.posed` is on, points homer triangulates from
/// `images` and its cameras (as `gs.init = "auto"` does before splat training), because the
/// check by the cameras takes the object's relief from them: without it, dtu_scan24's deep
/// house disagrees with any one plane in the far views and good masks were re-segmented into
/// worse ones (docs/BENCHMARKS.md). Timed as the run's `points` stage and recorded as its
/// `check_points` metric.
pub fn complete_for_the_check(
    config: &Config,
    images: &[RgbImage],
    geometry: &mut FillGeometry,
    report: &mut RunReport,
) -> Result<(), PipelineError> {
    if !needs_points_for_the_check(config, geometry) {
        return Ok(());
    }
    let origin = report.stage("points", || {
        triangulate_for_the_check(config, images, geometry)
    })?;
    report.metric("check_points", &origin);
    Ok(())
}

/// [`complete_for_the_check`] without a run record, for the prompt page, which has none until
/// its Remove runs: the triangulated points' origin when it triangulated, `None` when the
/// geometry already had points or the check is off.
pub fn complete_for_the_check_unrecorded(
    config: &Config,
    images: &[RgbImage],
    geometry: &mut FillGeometry,
) -> Result<Option<PointsOrigin>, PipelineError> {
    if !needs_points_for_the_check(config, geometry) {
        return Ok(None);
    }
    triangulate_for_the_check(config, images, geometry).map(Some)
}

fn needs_points_for_the_check(config: &Config, geometry: &FillGeometry) -> bool {
    config.homm.posed.enabled && geometry.points.is_empty()
}

fn triangulate_for_the_check(
    config: &Config,
    images: &[RgbImage],
    geometry: &mut FillGeometry,
) -> Result<PointsOrigin, PipelineError> {
    let session = session_options(&config.homm);
    let posed: Vec<PosedImage> = images
        .iter()
        .zip(&geometry.cameras)
        .map(|(image, c)| PosedImage {
            image,
            camera: &c.camera,
            pose: &c.pose,
        })
        .collect();
    let built = build_points_matcher(&config.points, &config.homm, &session)
        .context("setting up the points matcher (points.matcher)")?;
    built.choice.log();
    let (points, origin) = resolve_points(
        InitMode::Auto,
        Vec::new(),
        &posed,
        built.matcher.as_ref(),
        &config.points,
        None,
        true,
    )?;
    tracing::info!("points for the check by the cameras: {}", origin.describe());
    geometry.points = points.into_iter().map(|(p, _)| p).collect();
    Ok(origin)
}
