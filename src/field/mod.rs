//! Radiance fields the trainer can fit: 3D Gaussian Splatting (`gs`). A NeRF lives beside it
//! once built; both are trained by `crate::train` from views handed over in memory.

pub mod gs;
