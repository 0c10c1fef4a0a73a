//! homer: homography-based multi-view object removal.
//!
//! The data flows one way: scene → prompts → masks → inpainted views → field → renders → metrics.
//! Each stage is a module here; no stage reads a later one. [`pipeline`] is the one path through
//! the stages that every front end calls, and the binary (`src/main.rs`, `src/cli/`) only parses
//! arguments, prints and sets the exit code.
//!
//! Layers, lowest first. A module may import from its own layer or a lower one, never a higher
//! one, and never in a circle (`tests/architecture.rs` reads this list and checks every import):
//!
//! 1. `fsutil`, `progress`, `memory`, `cnn` — files written atomically, progress bars and logs,
//!    the allocator's settings, the CPU convolution engine under the perceptual metrics and models
//! 2. `image`, `video` — image buffers, masks, reading and writing them, sampling; H.264/MP4
//!    videos of frames
//! 3. `scene` — cameras, poses and the dataset loaders (COLMAP, LLFF, nerfstudio, SPIn-NeRF)
//! 4. `geometry`, `compute` — homographies and their estimation, matches, warps, shape context,
//!    triangulation; the device choice and the glue every custom kernel shares
//! 5. `synth`, `report`, `eval` — the scene generator, run records and pages, the metrics
//! 6. `models` — matchers and segmenters behind traits (built-in and ONNX)
//! 7. `homm`, `points` — pose-free mask propagation; the points a splat run starts from
//! 8. `inpaint`, `field` — fills across views; the radiance fields (splats, NeRF) and kernels
//! 9. `train`, `render` — both trainers and their shared contract; renders and folder scores
//! 10. `config` — the configuration file, one section per stage
//! 11. `pipeline` — the stages in order, for every front end
//! 12. `serve`, `cli` — the prompt page's server; the binary's commands

pub mod cnn;
pub mod compute;
pub mod config;
pub mod eval;
pub mod field;
pub mod fsutil;
pub mod geometry;
pub mod homm;
pub mod image;
pub mod inpaint;
pub mod memory;
pub mod models;
pub mod pipeline;
pub mod points;
pub mod progress;
pub mod render;
pub mod report;
pub mod scene;
pub mod serve;
pub mod synth;
pub mod train;
pub mod video;
