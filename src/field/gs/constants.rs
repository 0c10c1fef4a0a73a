//! The rasteriser's constants, written once for the CPU kernels (`raster`), the GPU projection
//! (`project_gpu`) and the GPU tile kernels (`raster_gpu`): the two implementations are tested
//! against each other, so they must not be able to drift apart.

/// Tile side in pixels: splats are binned and composited per 16×16 tile (as 3DGS and gsplat).
pub const TILE: usize = 16;
/// Per-splat opacity ceiling: α ≤ 0.99 keeps the backward's division by (1 − α) stable.
pub const ALPHA_MAX: f32 = 0.99;
/// Contributions below 1/255 are skipped (they cannot change an 8-bit pixel).
pub const ALPHA_MIN: f32 = 1.0 / 255.0;
/// Compositing stops before the transmittance would fall below this.
pub const T_MIN: f32 = 1e-4;
/// The screen-space low-pass filter added to the 2D covariance's diagonal, in px².
pub const LOW_PASS: f32 = 0.3;
/// Splats at or behind this camera-space depth are culled.
pub const NEAR: f32 = 0.01;
/// Splat centres may lie this fraction of the half image beyond the frustum's sides and still
/// be projected (the Jacobian is evaluated at the clamped position there).
pub const FRUSTUM_MARGIN: f32 = 0.3;
