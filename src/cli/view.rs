//! `homer view MODEL [--scene DIR]`: a local page showing a trained model in 3D (`homer::serve::view`):
//! the splats rendered in the browser by Spark from the set-up cache, starting at a training pose,
//! with a before/after toggle to the captured photograph; a NeRF model's path video. The model is
//! read and checked before the server starts, so a bad file is an error here, naming it.

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use clap::Args;

use homer::serve::view::{ModelKind, ViewOptions, ViewSite};
use homer::serve::{Listener, ServeOptions};

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// The trained model: homer's model.ply or model.spz (any 3DGS .ply, .spz or .splat), or a
    /// NeRF `model` (its renders/path.mp4 is played).
    pub model: PathBuf,
    /// The scene it was trained on: the camera starts at its first training pose, and the
    /// before/after toggle shows its photographs.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Image folder under the scene (e.g. images_4); default: the loader's choice.
    #[arg(long, requires = "scene")]
    pub images: Option<String>,
    /// The view to start at (default: the first training view).
    #[arg(long, requires = "scene")]
    pub start: Option<String>,
    /// Port to listen on (0: any free port; the address is printed).
    #[arg(long, default_value_t = 8641)]
    pub port: u16,
    /// Address to listen on. The page has no login: keep it on the loopback unless the network
    /// is yours.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// The renderer's folder (what scripts/fetch_viewer.sh fills; default: $HOMER_VIEWER_DIR,
    /// else .cache/viewer).
    #[arg(long)]
    pub assets: Option<PathBuf>,
}

pub fn run(_common: &super::CommonArgs, args: ViewArgs) -> anyhow::Result<()> {
    let site = ViewSite::load(
        &args.model,
        &ViewOptions {
            scene: args.scene.clone(),
            images: args.images.clone(),
            assets: args.assets.clone(),
            start: args.start.clone(),
        },
    )
    .with_context(|| format!("setting up the viewer for {}", args.model.display()))?;
    let listener = Listener::bind(&args.host, args.port)?;
    if !listener.local_addr().ip().is_loopback() {
        tracing::warn!(
            "listening on {}: anyone who can reach this address can use the page (no login)",
            listener.local_addr()
        );
    }
    let what = match &site.kind {
        ModelKind::Splats { count, ext, .. } => format!("{count} splats ({ext})"),
        ModelKind::Nerf { video: Some(v) } => format!("a NeRF, playing {}", v.display()),
        ModelKind::Nerf { video: None } => {
            "a NeRF with no path video (the page says how to make one)".into()
        }
    };
    let poses = site
        .views
        .as_ref()
        .map(|v| format!(", {} poses of {}", v.cameras.len(), v.scene.root.display()))
        .unwrap_or_default();
    println!(
        "homer view: {} — {what}{poses}\nopen {}  (Ctrl-C stops)",
        args.model.display(),
        listener.url()
    );
    std::io::stdout().flush().ok();
    let stop = AtomicBool::new(false);
    homer::serve::view::serve(&listener, &site, &ServeOptions::default(), &stop);
    Ok(())
}
