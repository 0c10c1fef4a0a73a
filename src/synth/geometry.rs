//! Exact ray intersection with the generated scene: the ground plane, the back wall, and the
//! removable objects (yawed boxes, spheres, vertical cylinders standing on the ground).
//!
//! World frame: x right, y up, cameras look towards −z. Intersections are closed-form, so masks
//! and ground truth are exact rather than the product of a rasteriser's approximations.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Rays closer than this are ignored (no self-hits at the camera).
const T_MIN: f64 = 1e-6;

#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Point3<f64>,
    /// Unit length.
    pub dir: Vector3<f64>,
}

/// A surface hit: distance along the ray, the point and the outward unit normal.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f64,
    pub point: Point3<f64>,
    pub normal: Vector3<f64>,
}

/// A removable object's shape, standing on the ground (y = 0) at `(x, z)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// Axis-aligned box rotated by `yaw` radians about the vertical axis.
    Box {
        half_x: f64,
        half_z: f64,
        height: f64,
        yaw: f64,
    },
    /// A sphere resting on the ground.
    Sphere { radius: f64 },
    /// A vertical cylinder with a flat top.
    Cylinder { radius: f64, height: f64 },
}

impl Shape {
    /// Radius of the smallest vertical cylinder around the shape: two objects whose footprint
    /// circles do not overlap do not intersect.
    pub fn footprint_radius(&self) -> f64 {
        match *self {
            Shape::Box { half_x, half_z, .. } => half_x.hypot(half_z),
            Shape::Sphere { radius } | Shape::Cylinder { radius, .. } => radius,
        }
    }

    pub fn height(&self) -> f64 {
        match *self {
            Shape::Box { height, .. } | Shape::Cylinder { height, .. } => height,
            Shape::Sphere { radius } => 2.0 * radius,
        }
    }

    /// Nearest hit of a ray given in the object's frame (origin on the ground at the object's
    /// base centre, axes as the world's).
    pub fn intersect_local(&self, ray: &Ray) -> Option<Hit> {
        match *self {
            Shape::Sphere { radius } => {
                intersect_sphere(ray, Point3::new(0.0, radius, 0.0), radius)
            }
            Shape::Cylinder { radius, height } => intersect_cylinder(ray, radius, height),
            Shape::Box {
                half_x,
                half_z,
                height,
                yaw,
            } => {
                // Rotate into the box's own axes, intersect the slab, rotate the normal back.
                let (s, c) = yaw.sin_cos();
                let to_box =
                    |v: Vector3<f64>| Vector3::new(c * v.x - s * v.z, v.y, s * v.x + c * v.z);
                let from_box =
                    |v: Vector3<f64>| Vector3::new(c * v.x + s * v.z, v.y, -s * v.x + c * v.z);
                let local = Ray {
                    origin: Point3::from(to_box(ray.origin.coords)),
                    dir: to_box(ray.dir),
                };
                let lo = Vector3::new(-half_x, 0.0, -half_z);
                let hi = Vector3::new(half_x, height, half_z);
                let (t, normal) = intersect_slab(&local, lo, hi)?;
                Some(Hit {
                    t,
                    point: ray.origin + ray.dir * t,
                    normal: from_box(normal),
                })
            }
        }
    }
}

fn intersect_sphere(ray: &Ray, centre: Point3<f64>, radius: f64) -> Option<Hit> {
    let oc = ray.origin - centre;
    let b = oc.dot(&ray.dir);
    let c = oc.norm_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t = [-b - sq, -b + sq].into_iter().find(|&t| t > T_MIN)?;
    let point = ray.origin + ray.dir * t;
    Some(Hit {
        t,
        point,
        normal: (point - centre) / radius,
    })
}

fn intersect_cylinder(ray: &Ray, radius: f64, height: f64) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut consider = |hit: Hit| {
        if hit.t > T_MIN && best.is_none_or(|b| hit.t < b.t) {
            best = Some(hit);
        }
    };
    // Side: |(o + t d)_xz| = r.
    let (ox, oz, dx, dz) = (ray.origin.x, ray.origin.z, ray.dir.x, ray.dir.z);
    let a = dx * dx + dz * dz;
    if a > 1e-15 {
        let b = ox * dx + oz * dz;
        let c = ox * ox + oz * oz - radius * radius;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            for t in [(-b - sq) / a, (-b + sq) / a] {
                let p = ray.origin + ray.dir * t;
                if (0.0..=height).contains(&p.y) {
                    consider(Hit {
                        t,
                        point: p,
                        normal: Vector3::new(p.x / radius, 0.0, p.z / radius),
                    });
                }
            }
        }
    }
    // Top cap (the bottom one rests on the ground and is never seen).
    if ray.dir.y.abs() > 1e-15 {
        let t = (height - ray.origin.y) / ray.dir.y;
        let p = ray.origin + ray.dir * t;
        if p.x * p.x + p.z * p.z <= radius * radius {
            consider(Hit {
                t,
                point: p,
                normal: Vector3::y(),
            });
        }
    }
    best
}

/// Slab test against the box [lo, hi]; returns the entry distance and the face normal.
fn intersect_slab(ray: &Ray, lo: Vector3<f64>, hi: Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
    let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut near_axis = 0;
    let mut near_sign = 0.0;
    for axis in 0..3 {
        let (o, d) = (ray.origin[axis], ray.dir[axis]);
        if d.abs() < 1e-15 {
            if o < lo[axis] || o > hi[axis] {
                return None;
            }
            continue;
        }
        let (mut t0, mut t1) = ((lo[axis] - o) / d, (hi[axis] - o) / d);
        // Entering through the low face means the outward normal points to −axis.
        let mut sign = -1.0;
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
            sign = 1.0;
        }
        if t0 > t_near {
            t_near = t0;
            near_axis = axis;
            near_sign = sign;
        }
        t_far = t_far.min(t1);
    }
    if t_near > t_far || t_near <= T_MIN {
        // Starting inside a box does not happen for cameras outside every object.
        return None;
    }
    let mut normal = Vector3::zeros();
    normal[near_axis] = near_sign;
    Some((t_near, normal))
}

/// Hit of an infinite plane `n·x = offset`, seen from either side.
pub fn intersect_plane(ray: &Ray, normal: Vector3<f64>, offset: f64) -> Option<Hit> {
    let denom = normal.dot(&ray.dir);
    if denom.abs() < 1e-15 {
        return None;
    }
    let t = (offset - normal.dot(&ray.origin.coords)) / denom;
    (t > T_MIN).then(|| Hit {
        t,
        point: ray.origin + ray.dir * t,
        normal: if denom < 0.0 { normal } else { -normal },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray {
            origin: Point3::new(o[0], o[1], o[2]),
            dir: Vector3::new(d[0], d[1], d[2]).normalize(),
        }
    }

    #[test]
    fn shapes_are_hit_at_their_surfaces() {
        let r = ray([0.0, 0.5, 5.0], [0.0, 0.0, -1.0]);
        let sphere = Shape::Sphere { radius: 0.5 }.intersect_local(&r).unwrap();
        assert!((sphere.t - 4.5).abs() < 1e-12);
        assert!((sphere.normal - Vector3::z()).norm() < 1e-12);
        let cyl = Shape::Cylinder {
            radius: 0.3,
            height: 1.0,
        }
        .intersect_local(&r)
        .unwrap();
        assert!((cyl.t - 4.7).abs() < 1e-12);
        let top = Shape::Cylinder {
            radius: 0.3,
            height: 1.0,
        }
        .intersect_local(&ray([0.1, 3.0, 0.0], [0.0, -1.0, 0.0]))
        .unwrap();
        assert!((top.t - 2.0).abs() < 1e-12 && top.normal == Vector3::y());
        let boxed = Shape::Box {
            half_x: 0.2,
            half_z: 0.4,
            height: 1.0,
            yaw: std::f64::consts::FRAC_PI_2,
        };
        // Rotated by 90°, the box's long side (0.4) faces the ray along z... its z extent is 0.2.
        let hit = boxed.intersect_local(&r).unwrap();
        assert!((hit.t - 4.8).abs() < 1e-12, "{}", hit.t);
        assert!(
            (hit.normal - Vector3::z()).norm() < 1e-12,
            "{:?}",
            hit.normal
        );
        assert!(
            boxed
                .intersect_local(&ray([0.0, 1.5, 5.0], [0.0, 0.0, -1.0]))
                .is_none()
        );
    }

    #[test]
    fn planes_face_the_ray() {
        let r = ray([0.0, 1.0, 0.0], [0.0, -1.0, -1.0]);
        let hit = intersect_plane(&r, Vector3::y(), 0.0).unwrap();
        assert!((hit.point.y).abs() < 1e-12 && (hit.point.z + 1.0).abs() < 1e-12);
        assert_eq!(hit.normal, Vector3::y());
        assert!(
            intersect_plane(&ray([0.0, 1.0, 0.0], [0.0, 1.0, 0.0]), Vector3::y(), 0.0).is_none()
        );
    }
}
