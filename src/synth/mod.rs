//! Procedural removal scenes with exact ground truth (filled in by the synth work).

use serde::{Deserialize, Serialize};

/// Parameters of a generated scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Number of training views (with the objects).
    pub views: u32,
    /// Number of held-out test views (without the objects).
    pub test_views: u32,
    pub width: u32,
    pub height: u32,
    /// Number of removable objects.
    pub objects: u32,
    pub seed: u64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            views: 24,
            test_views: 8,
            width: 320,
            height: 240,
            objects: 1,
            seed: 0,
        }
    }
}
