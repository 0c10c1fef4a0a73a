//! 3D Gaussian Splatting: the splat set, spherical harmonics, the tile rasteriser with its
//! hand-written backward pass, and the standard `.ply` format.
//!
//! The kernels are plain Rust over flat `f32` slices with rayon across tiles and splats
//! (`raster`); `op` makes them a burn custom operation with autodiff on the flex backend, which
//! is how training calls them. On this project's CPU-only machines that is faster than
//! burn-wgpu on lavapipe (see DESIGN.md and `op`'s header).

pub mod op;
pub mod ply;
pub mod raster;
pub mod sh;
pub mod splats;

pub use raster::{Gradients, RasterError, RenderCamera, Rendered, backward, render};
pub use splats::{Group, Splats};
