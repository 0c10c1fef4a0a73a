//! Plane-to-plane geometry for the pose-free mask propagation (HoMM): homographies, their robust
//! estimation from matches, and the shape-context distance between masks; and, for captures
//! whose poses are known but which ship no points, triangulation of matched pixels.
//!
//! Everything here works in continuous pixel coordinates with pixel centres at integer + 0.5
//! (COLMAP's convention, the same as `scene::Camera`), so a homography estimated from matcher
//! output can be handed to the warps in `warp` without half-pixel corrections.

pub mod homography;
pub mod hungarian;
pub mod matches;
pub mod ransac;
pub mod reproject;
pub mod shape_context;
pub mod triangulate;
pub mod warp;

pub use homography::{Homography, fit_homography_dlt};
pub use matches::Match;
pub use ransac::{Degeneracy, HomographyError, HomographyFit, RansacParams, estimate_homography};
pub use reproject::{Plane, PosedCamera};
pub use shape_context::{ShapeContextParams, shape_context_distance};
