//! The one path from a scene and a prompt file to masks, fills, points, a trained field, renders
//! and scores, as library functions: `homer masks`, `homer remove`, `homer train --backend
//! gs|nerf`, `homer points`, `homer demo` and the prompt page (`serve`) all call these, so none of
//! them keeps a copy of the orchestration and all of them write the same files.
//!
//! Each stage is one module, in the order data flows: [`views`] (the scene, the views taking
//! part, the prompts) → [`masks`] (HoMM) → [`remove`] (masks + fills, written) → [`points`] (what
//! a splat run starts from) → [`train`] (either trainer, renders, [`score`]s, pages) → [`demo`]
//! (all of it on a generated scene); [`export`] turns a trained model into the viewers' splat
//! files. [`models`] builds the learned parts a configuration names,
//! here rather than beside the models, so the models never read the stages' configurations.
//! Errors are one typed [`PipelineError`] carrying what the pipeline was doing.

pub mod demo;
pub mod error;
pub mod export;
pub mod masks;
pub mod models;
pub mod pages;
pub mod points;
pub mod remove;
pub mod render;
pub mod reveal;
pub mod score;
pub mod train;
pub mod views;

pub use error::{Context, PipelineError};
