//! Where things are in a generated scene: the fixed background (ground, back wall, light), the
//! seeded placement of the removable objects, and the forward-facing camera path.
//!
//! The camera path is LLFF-like: eyes on a small ellipse in a plane facing the scene, all looking
//! at one target in the middle of the objects. The baseline is small against the wall distance,
//! so neighbouring views are related almost by a homography on the background, as HoMM assumes.

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use super::geometry::Shape;
use super::texture::Colour;

/// Height of the camera path's centre above the ground.
pub const EYE_HEIGHT: f64 = 1.6;
/// The point every camera looks at.
pub const TARGET: [f64; 3] = [0.0, 0.6, -6.0];
/// The back wall is the plane z = WALL_Z.
pub const WALL_Z: f64 = -10.0;
/// Objects are placed no nearer than this depth (z = −OBJECT_NEAR).
const OBJECT_NEAR: f64 = 5.0;
/// Footprint gap kept between objects, so masks of different objects rarely touch.
const OBJECT_GAP: f64 = 0.2;

/// One removable object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthObject {
    /// 0-based; masks are written under `objects/object_<index>/`.
    pub index: usize,
    pub shape: Shape,
    /// Where the object stands on the ground (y = 0).
    pub base: [f64; 3],
    /// Base hue of its texture.
    pub hue: [f64; 3],
    /// Seed of its texture noise.
    pub texture_seed: u64,
}

impl SynthObject {
    pub fn base_point(&self) -> Point3<f64> {
        Point3::new(self.base[0], self.base[1], self.base[2])
    }
    pub fn hue_colour(&self) -> Colour {
        Colour::new(self.hue[0], self.hue[1], self.hue[2])
    }
}

/// Saturated hues far from the background's browns and greys.
const PALETTE: [[f64; 3]; 6] = [
    [0.15, 0.45, 0.95],
    [0.95, 0.85, 0.15],
    [0.85, 0.20, 0.75],
    [0.20, 0.90, 0.85],
    [0.95, 0.45, 0.10],
    [0.55, 0.95, 0.25],
];

/// Places `count` non-overlapping objects in the middle of the view. The region widens with the
/// count so that rejection sampling finds room; `None` when it still does not after many tries.
pub fn place_objects(count: usize, rng: &mut Pcg64) -> Option<Vec<SynthObject>> {
    let spread_x = (0.6 + 0.45 * count as f64).min(2.2);
    let depth = (0.8 + 0.5 * count as f64).min(3.0);
    let first_kind = rng.random_range(0..3usize);
    let mut objects: Vec<SynthObject> = Vec::with_capacity(count);
    for index in 0..count {
        let shape = match (first_kind + index) % 3 {
            0 => Shape::Box {
                half_x: rng.random_range(0.25..0.42),
                half_z: rng.random_range(0.25..0.42),
                height: rng.random_range(0.5..1.0),
                yaw: rng.random_range(0.0..std::f64::consts::FRAC_PI_2),
            },
            1 => Shape::Sphere {
                radius: rng.random_range(0.32..0.5),
            },
            _ => Shape::Cylinder {
                radius: rng.random_range(0.22..0.4),
                height: rng.random_range(0.6..1.2),
            },
        };
        let r = shape.footprint_radius();
        let mut placed = None;
        for _ in 0..2000 {
            let x = rng.random_range(-spread_x..=spread_x);
            let z = -OBJECT_NEAR - rng.random_range(0.0..=depth);
            let free = objects.iter().all(|o| {
                let d = (o.base[0] - x).hypot(o.base[2] - z);
                d > o.shape.footprint_radius() + r + OBJECT_GAP
            });
            if free {
                placed = Some([x, 0.0, z]);
                break;
            }
        }
        let hue = PALETTE[(index + rng.random_range(0..PALETTE.len())) % PALETTE.len()];
        objects.push(SynthObject {
            index,
            shape,
            base: placed?,
            hue,
            texture_seed: rng.random(),
        });
    }
    Some(objects)
}

/// Camera centre of path position `i` of `total`: one turn of an ellipse of half-axes
/// (`radius`, `radius`/2) around (0, EYE_HEIGHT, 0).
pub fn eye_on_path(i: usize, total: usize, radius: f64) -> Point3<f64> {
    let phi = std::f64::consts::TAU * i as f64 / total.max(1) as f64;
    Point3::new(
        radius * phi.cos(),
        EYE_HEIGHT + 0.5 * radius * phi.sin(),
        0.0,
    )
}

/// Which path positions are test views: `test` of `total`, spread evenly and interleaved with
/// the training ones (never two test views side by side while there are enough training views).
pub fn test_positions(test: usize, total: usize) -> Vec<bool> {
    let mut is_test = vec![false; total];
    for j in 0..test {
        let i = ((j as f64 + 0.5) * total as f64 / test as f64).floor() as usize;
        is_test[i.min(total - 1)] = true;
    }
    is_test
}

/// Direction towards the light (upper left, in front of the scene).
pub fn light_direction() -> Vector3<f64> {
    Vector3::new(-0.4, 0.8, 0.45).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn objects_do_not_overlap() {
        for seed in 0..20 {
            let mut rng = Pcg64::seed_from_u64(seed);
            let objects = place_objects(4, &mut rng).unwrap();
            for a in &objects {
                for b in objects.iter().filter(|b| b.index > a.index) {
                    let d = (a.base[0] - b.base[0]).hypot(a.base[2] - b.base[2]);
                    assert!(d > a.shape.footprint_radius() + b.shape.footprint_radius());
                }
            }
        }
    }

    #[test]
    fn test_views_are_interleaved() {
        let t = test_positions(8, 32);
        assert_eq!(t.iter().filter(|&&b| b).count(), 8);
        assert!(t.windows(2).all(|w| !(w[0] && w[1])));
        assert_eq!(test_positions(0, 5), vec![false; 5]);
    }
}
