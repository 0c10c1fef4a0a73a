//! Exact ray casting of a generated scene: per view the image with the objects, the ground truth
//! without them, and each object's visible mask.
//!
//! Shading is Lambertian plus ambient with a directional light and no shadows, so removing an
//! object changes nothing but the pixels it covered: the ground truth is exact. Colour uses 2×2
//! supersampling (sub-pixel offsets ¼ and ¾); masks come from the single pixel-centre ray. Hence
//! the image and the ground truth are bit-identical wherever none of a pixel's four sub-rays hits
//! an object; the only differing pixels outside the union mask are anti-aliased edge pixels, which
//! lie within one pixel of it for these convex, many-pixel silhouettes.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::geometry::{Hit, Ray, intersect_plane};
use super::layout::{SynthObject, WALL_Z, light_direction};
use super::texture::{self, Colour};
use crate::image::{Mask, RgbImage};
use crate::scene::{Camera, Pose};

const AMBIENT: f64 = 0.35;
/// Sub-pixel offsets of the 2×2 supersampling pattern.
const SUBPIXEL: [f64; 2] = [0.25, 0.75];
/// Colour above the wall's top, should a ray ever miss everything (it cannot with the default
/// path: the wall is infinite).
const SKY: [f64; 3] = [0.6, 0.75, 0.9];

/// The static content every view sees.
pub struct World<'a> {
    pub objects: &'a [SynthObject],
    pub seed: u64,
    pub light: Vector3<f64>,
}

/// The first surface a ray meets: `None` for the background, `Some(k)` for object k.
pub struct Sample {
    pub colour: Colour,
    pub t: f64,
    pub point: Point3<f64>,
    pub object: Option<usize>,
}

impl<'a> World<'a> {
    pub fn new(objects: &'a [SynthObject], seed: u64) -> Self {
        Self {
            objects,
            seed,
            light: light_direction(),
        }
    }

    fn shade(&self, albedo: Colour, normal: &Vector3<f64>) -> Colour {
        albedo * (AMBIENT + (1.0 - AMBIENT) * normal.dot(&self.light).max(0.0))
    }

    /// The background surface along `ray`: the nearer of ground and wall, with whether it is the
    /// ground; `None` if the ray misses both.
    fn background_hit(ray: &Ray) -> Option<(Hit, bool)> {
        let ground = intersect_plane(ray, Vector3::y(), 0.0).filter(|h| h.t.is_finite());
        let wall = intersect_plane(ray, Vector3::z(), WALL_Z).filter(|h| h.t.is_finite());
        match (ground, wall) {
            (Some(g), Some(w)) if g.t <= w.t => Some((g, true)),
            (Some(g), None) => Some((g, true)),
            (_, Some(w)) => Some((w, false)),
            (None, None) => None,
        }
    }

    /// The background (ground or wall) along `ray`, shaded.
    pub fn background(&self, ray: &Ray) -> Sample {
        let Some((hit, is_ground)) = Self::background_hit(ray) else {
            return Sample {
                colour: Colour::new(SKY[0], SKY[1], SKY[2]),
                t: f64::INFINITY,
                point: ray.origin,
                object: None,
            };
        };
        let albedo = if is_ground {
            texture::ground(hit.point.coords, self.seed)
        } else {
            texture::brick_wall(hit.point.coords, self.seed)
        };
        Sample {
            colour: self.shade(albedo, &hit.normal),
            t: hit.t,
            point: hit.point,
            object: None,
        }
    }

    /// First surface along `ray` (objects included) without shading it: distance, point and
    /// which object, if any. What masks and depth bounds need, at a fraction of `trace`'s cost.
    pub fn locate(&self, ray: &Ray) -> (f64, Point3<f64>, Option<usize>) {
        let (bg_t, bg_point) =
            Self::background_hit(ray).map_or((f64::INFINITY, ray.origin), |(h, _)| (h.t, h.point));
        match self.nearest_object_hit(ray, bg_t) {
            Some((k, hit)) => (hit.t, ray.origin + ray.dir * hit.t, Some(k)),
            None => (bg_t, bg_point, None),
        }
    }

    fn nearest_object_hit(&self, ray: &Ray, max_t: f64) -> Option<(usize, Hit)> {
        let mut best: Option<(usize, Hit)> = None;
        for obj in self.objects {
            let base = obj.base_point();
            let local = Ray {
                origin: Point3::from(ray.origin - base),
                dir: ray.dir,
            };
            if let Some(hit) = obj.shape.intersect_local(&local)
                && hit.t < max_t
                && best.as_ref().is_none_or(|(_, b)| hit.t < b.t)
            {
                best = Some((obj.index, hit));
            }
        }
        best
    }

    /// The nearest object along `ray`, if any is in front of `max_t`.
    pub fn nearest_object(&self, ray: &Ray, max_t: f64) -> Option<Sample> {
        self.nearest_object_hit(ray, max_t).map(|(k, hit)| {
            let obj = &self.objects[k];
            let albedo =
                texture::object_surface(hit.point.coords, obj.hue_colour(), obj.texture_seed);
            Sample {
                colour: self.shade(albedo, &hit.normal),
                t: hit.t,
                point: ray.origin + ray.dir * hit.t,
                object: Some(k),
            }
        })
    }

    /// First hit along `ray`, with or without the objects.
    pub fn trace(&self, ray: &Ray, with_objects: bool) -> Sample {
        let bg = self.background(ray);
        if with_objects && let Some(obj) = self.nearest_object(ray, bg.t) {
            return obj;
        }
        bg
    }
}

/// World-space ray through continuous pixel coordinates (u, v) (pixel centres at +0.5).
pub fn pixel_ray(camera: &Camera, pose: &Pose, u: f64, v: f64) -> Ray {
    let dir = camera.ray_direction(pose, u, v);
    Ray {
        origin: pose.center(),
        dir: dir.normalize(),
    }
}

/// Everything rendered for one view.
pub struct RenderedView {
    /// With the objects when `with_objects`, else equal to `ground_truth`.
    pub image: RgbImage,
    pub ground_truth: RgbImage,
    /// Per object: pixels whose centre ray first meets that object (computed for every view,
    /// also where the objects are not rendered, so test views know where they would be).
    pub object_masks: Vec<Mask>,
    /// Smallest and largest camera-space depth seen by the centre rays (background included).
    pub depth_range: (f64, f64),
}

/// Renders one view. Rows are cast in parallel; every pixel is a pure function of its
/// coordinates, so the result does not depend on the thread schedule.
pub fn render_view(
    world: &World,
    camera: &Camera,
    pose: &Pose,
    with_objects: bool,
) -> RenderedView {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let forward = pose.rotation.column(2).into_owned();
    struct Px {
        image: [f32; 3],
        gt: [f32; 3],
        object: Option<usize>,
        depth: f64,
    }
    let pixels: Vec<Px> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let (mut img, mut gt) = (Colour::zeros(), Colour::zeros());
                for dy in SUBPIXEL {
                    for dx in SUBPIXEL {
                        let ray = pixel_ray(camera, pose, x as f64 + dx, y as f64 + dy);
                        let bg = world.background(&ray);
                        let fg = if with_objects {
                            world.nearest_object(&ray, bg.t)
                        } else {
                            None
                        };
                        img += fg.as_ref().map_or(bg.colour, |s| s.colour);
                        gt += bg.colour;
                    }
                }
                let centre = pixel_ray(camera, pose, x as f64 + 0.5, y as f64 + 0.5);
                let (_, first_point, first_object) = world.locate(&centre);
                let to_rgb = |c: Colour| {
                    let c = c / 4.0;
                    [c.x as f32, c.y as f32, c.z as f32].map(|v| v.clamp(0.0, 1.0))
                };
                Px {
                    image: to_rgb(img),
                    gt: to_rgb(gt),
                    object: first_object,
                    depth: (first_point - centre.origin).dot(&forward),
                }
            })
        })
        .collect();
    let mut image = RgbImage::new(w as u32, h as u32);
    let mut ground_truth = RgbImage::new(w as u32, h as u32);
    let mut object_masks = vec![Mask::new(w as u32, h as u32); world.objects.len()];
    let (mut near, mut far) = (f64::INFINITY, 0.0f64);
    for (i, px) in pixels.iter().enumerate() {
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        image.put_pixel(x, y, ::image::Rgb(px.image));
        ground_truth.put_pixel(x, y, ::image::Rgb(px.gt));
        if let Some(k) = px.object {
            object_masks[k].set(x, y, true);
        }
        if px.depth.is_finite() && px.depth > 0.0 {
            near = near.min(px.depth);
            far = far.max(px.depth);
        }
    }
    RenderedView {
        image,
        ground_truth,
        object_masks,
        depth_range: (near, far),
    }
}
