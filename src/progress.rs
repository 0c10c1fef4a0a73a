//! Progress bars and logging set-up, so every long job reports the same way: an `indicatif` bar
//! on the terminal and `tracing` events for the log.
//!
//! Console hygiene: bars draw only when stderr is a terminal (indicatif hides them otherwise, so
//! CI logs and tests get none), log lines carry ANSI colour codes only when stderr is a terminal
//! and `NO_COLOR` is unset, and per-stage chatter (`info`) is shown only with `-v`: by default
//! only warnings and errors are logged, and each command prints its results on stdout.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// The default log filter: warnings only, or with `verbose` homer's info and debug events.
pub fn default_filter(verbose: bool) -> &'static str {
    if verbose { "info,homer=debug" } else { "warn" }
}

/// Whether log output may use colour codes: a terminal, and `NO_COLOR` unset.
pub fn use_ansi() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none()
}

/// Installs the tracing subscriber (RUST_LOG overrides the level). Safe to call more than once.
pub fn init_logging(verbose: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter(verbose)));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(use_ansi())
        .with_target(false)
        .try_init();
}

/// A bar of `len` steps labelled `what` (drawn on stderr only when it is a terminal).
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
