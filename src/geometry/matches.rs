//! Point correspondences between two images: what a matcher (`models::matcher`) produces and
//! what the homography estimation, the epipolar checks and triangulation consume. The type lives
//! with the geometry so that the geometry needs nothing from the learned models.

/// One correspondence: `a` in the first image, `b` in the second, `score` higher = more reliable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    pub a: [f32; 2],
    pub b: [f32; 2],
    pub score: f32,
}
