//! The JSON record every run writes next to its outputs: what ran, with which configuration, how
//! long each stage took, and the resulting metrics. One type so every subcommand reports alike.
//! `html` turns a run into the `report.html` page a person looks at (`plot` draws its curves).

pub mod html;
pub mod plot;

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::fsutil::{self, WriteError};

/// Wall time of one stage.
#[derive(Clone, Debug, Serialize)]
pub struct StageTiming {
    pub stage: String,
    pub seconds: f64,
}

/// A run's record, written as `run.json` (or another name) beside its outputs.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    pub command: String,
    pub homer_version: &'static str,
    pub started_unix: u64,
    pub config: serde_json::Value,
    pub timings: Vec<StageTiming>,
    pub metrics: serde_json::Map<String, serde_json::Value>,
}

impl RunReport {
    pub fn new(command: &str, config: &impl Serialize) -> Self {
        Self {
            command: command.to_string(),
            homer_version: env!("CARGO_PKG_VERSION"),
            started_unix: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
            config: serde_json::to_value(config).unwrap_or(serde_json::Value::Null),
            timings: Vec::new(),
            metrics: serde_json::Map::new(),
        }
    }

    /// Runs `f` as the stage `name` and records its wall time.
    pub fn stage<T>(&mut self, name: &str, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        tracing::info!(stage = name, "start");
        let out = f();
        let seconds = start.elapsed().as_secs_f64();
        tracing::info!(stage = name, seconds, "done");
        self.timings.push(StageTiming {
            stage: name.to_string(),
            seconds,
        });
        out
    }

    /// Records a metric (any serialisable value).
    pub fn metric(&mut self, key: &str, value: impl Serialize) {
        self.metrics.insert(
            key.to_string(),
            serde_json::to_value(value).unwrap_or(serde_json::Value::Null),
        );
    }

    pub fn write(&self, path: &Path) -> Result<(), WriteError> {
        fsutil::write_json_atomic(path, self)
    }
}
