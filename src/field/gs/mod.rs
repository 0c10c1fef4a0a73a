//! 3D Gaussian Splatting: the splat set, spherical harmonics, the tile rasteriser with its
//! hand-written backward pass, and the standard `.ply` format.
//!
//! Everything here is plain Rust over flat `f32` slices with rayon across tiles and splats:
//! on this project's CPU-only machines that is faster than burn-wgpu on lavapipe (see
//! DESIGN.md), and it keeps the forward and backward in one readable place.

pub mod ply;
pub mod raster;
pub mod sh;
pub mod splats;

pub use raster::{Gradients, RasterError, RenderCamera, Rendered, backward, render};
pub use splats::{Group, Splats};
