//! Progress bars and logging set-up, so every long job reports the same way: an `indicatif` bar
//! on the terminal and `tracing` events for the log. Bars are hidden when stderr is not a terminal
//! (CI, tests), where the tracing log is what remains.

use indicatif::{ProgressBar, ProgressStyle};

/// Installs the tracing subscriber (RUST_LOG controls the level; default `info`). Safe to call
/// more than once.
pub fn init_logging(verbose: bool) {
    let default = if verbose { "debug" } else { "info" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// A bar of `len` steps labelled `what`.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix:>12} [{bar:32}] {pos}/{len} {elapsed_precise} eta {eta} {msg}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}
