//! A planar removal scene with exact answers, for the inpainting tests, benchmark and
//! evaluation: a textured wall seen by a camera sliding sideways, and a disc-shaped object
//! floating in front of it that moves across the image faster than the wall (parallax), so the
//! wall behind it in one view is visible in others.
//!
//! Because the background is one plane, the true homographies between views are known in closed
//! form, which separates the inpainting's own quality from matching error; the other scenes
//! this generator makes (ground and wall, real 3D) cover the rest. Texture comes from `texture`
//! so the wall is the same brick pattern as there.

use nalgebra::{Matrix3, Vector3};

use super::texture::brick_wall;
use crate::geometry::Homography;
use crate::image::{Mask, RgbImage};

/// One generated planar scene.
pub struct PlanarScene {
    pub view_names: Vec<String>,
    /// With the object.
    pub images: Vec<RgbImage>,
    /// Without it (the ground truth).
    pub truth: Vec<RgbImage>,
    /// The object's pixels, dilated by `mask_dilation` like real datasets' masks.
    pub masks: Vec<Mask>,
    /// `[i]`: exact view i → view i + 1 homography of the wall.
    pub pair_homographies: Vec<Option<Homography>>,
}

#[derive(Clone, Debug)]
pub struct PlanarParams {
    pub width: u32,
    pub height: u32,
    pub views: usize,
    /// Object radius as a fraction of the image height.
    pub object_radius: f64,
    /// How far the object moves across the image over the sequence, as a fraction of the
    /// width, relative to the wall.
    pub parallax: f64,
    pub mask_dilation: u32,
    pub seed: u64,
}

impl Default for PlanarParams {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            views: 12,
            object_radius: 0.2,
            parallax: 0.9,
            mask_dilation: 3,
            seed: 7,
        }
    }
}

/// Pixel (continuous coordinates) of view `i` → wall coordinates (world units): a sideways
/// slide plus a slight pan-like perspective that changes with the view, so the homographies are
/// truly projective.
fn image_to_wall(p: &PlanarParams, i: usize) -> Matrix3<f64> {
    let t = i as f64 / (p.views.max(2) - 1) as f64 - 0.5;
    let scale = 3.0 / p.width as f64; // the image spans 3 wall units
    let shift = 0.8 * t;
    let tilt = 0.08 * t / p.width as f64;
    Matrix3::new(
        scale,
        0.0,
        shift - 1.5,
        0.0,
        scale,
        1.0,
        tilt,
        0.0,
        1.0 - tilt * p.width as f64 / 2.0,
    )
}

pub fn planar_scene(p: &PlanarParams) -> PlanarScene {
    let (w, h) = (p.width, p.height);
    let mut scene = PlanarScene {
        view_names: Vec::new(),
        images: Vec::new(),
        truth: Vec::new(),
        masks: Vec::new(),
        pair_homographies: Vec::new(),
    };
    let radius = p.object_radius * h as f64;
    for i in 0..p.views {
        let g = image_to_wall(p, i);
        let t = i as f64 / (p.views.max(2) - 1) as f64 - 0.5;
        let (ox, oy) = (w as f64 * (0.5 - p.parallax * t), h as f64 * 0.55);
        let wall = |x: f64, y: f64| -> Vector3<f64> {
            let q = g * Vector3::new(x, y, 1.0);
            brick_wall(Vector3::new(q.x / q.z, q.y / q.z, 0.0), p.seed)
        };
        // 2×2 supersampling keeps the brick texture from aliasing differently in each view.
        let render = |x: u32, y: u32, with_object: bool| -> ::image::Rgb<f32> {
            let mut sum = Vector3::zeros();
            for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let (sx, sy) = (x as f64 + dx, y as f64 + dy);
                let r2 = (sx - ox).powi(2) + (sy - oy).powi(2);
                sum += if with_object && r2 < radius * radius {
                    let shade = 0.6 + 0.4 * (1.0 - r2 / (radius * radius)).sqrt();
                    Vector3::new(0.2, 0.45, 0.85) * shade
                } else {
                    wall(sx, sy)
                };
            }
            let c = sum / 4.0;
            ::image::Rgb([c.x as f32, c.y as f32, c.z as f32].map(|v| v.clamp(0.0, 1.0)))
        };
        scene
            .truth
            .push(RgbImage::from_fn(w, h, |x, y| render(x, y, false)));
        scene
            .images
            .push(RgbImage::from_fn(w, h, |x, y| render(x, y, true)));
        let object = Mask::from_fn(w, h, |x, y| {
            let (sx, sy) = (x as f64 + 0.5 - ox, y as f64 + 0.5 - oy);
            sx * sx + sy * sy < (radius + 0.75) * (radius + 0.75)
        });
        scene.masks.push(object.dilated(p.mask_dilation));
        scene.view_names.push(format!("view_{i:03}.png"));
        if i + 1 < p.views {
            let next = image_to_wall(p, i + 1);
            let h_pair = next.try_inverse().map(|inv| inv * g);
            scene
                .pair_homographies
                .push(h_pair.and_then(Homography::from_matrix));
        }
    }
    scene
}
