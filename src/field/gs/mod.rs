//! 3D Gaussian Splatting: the splat set, spherical harmonics, the tile rasteriser with its
//! hand-written backward pass, and the standard `.ply` format.
//!
//! The kernels are plain Rust over flat `f32` slices with rayon across tiles and splats
//! (`raster`); `op` makes them a burn custom operation with autodiff on the flex backend, which
//! is how training calls them. Built with `--features gpu`, the same op renders on burn's Cube
//! (wgpu) backend instead: the projection as burn tensor code (`project_gpu`) and the tile
//! lists, forward and backward as CubeCL kernels (`raster_gpu`, sorting with `sort_gpu`). `depth`
//! renders the alpha-weighted depth through that same op, on either device.

pub mod constants;
pub mod depth;
pub mod export;
pub mod op;
pub mod ply;
#[cfg(feature = "gpu")]
pub mod project_gpu;
pub mod raster;
#[cfg(feature = "gpu")]
pub mod raster_gpu;
pub mod sh;
#[cfg(feature = "gpu")]
pub(crate) mod sort_gpu;
pub mod splats;
pub mod tensors;

pub use raster::{Gradients, RasterError, RenderCamera, Rendered, backward, render};
pub use splats::{Group, Splats};
pub use tensors::{RasterSettings, SplatTensors};
