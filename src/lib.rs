//! homer: homography-based multi-view object removal.
//!
//! The data flows one way: scene → prompts → masks → inpainted views → field → renders → metrics.
//! Each stage is a module here; no stage reads a later one, and the binary (`src/main.rs`) only
//! parses arguments and calls into this library.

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
pub mod points;
pub mod progress;
pub mod render;
pub mod report;
pub mod scene;
pub mod serve;
pub mod synth;
pub mod train;
