//! The points a splat run starts from, as a pipeline stage: `gs.init` decides between the scene's
//! own sparse points and points homer triangulates from matches between the training views
//! (building the points matcher only when it triangulates, since XFeat loads weights). `homer
//! points` writes what this chooses; `homer train` starts from it.

use std::path::Path;

use super::error::{Context, PipelineError};
use super::models::{build_points_matcher, session_options};
use crate::config::Config;
use crate::models::matcher::Matcher;
use crate::points::{PointsOrigin, PosedImage, resolve_points, triangulates};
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
