//! Radiance fields the trainer can fit: 3D Gaussian Splatting (`gs`) and a nerfacto-style
//! hash-grid NeRF (`nerf`); both are trained from views handed over in memory.

pub mod gs;
pub mod nerf;
