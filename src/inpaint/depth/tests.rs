//! The depth of a hole and the fill carried through it, on a generated scene whose hidden surface
//! is known: a V-shaped wall (two planes meeting at a vertical ridge, `z = 6 + 0.8 |x|`) seen by
//! cameras side by side, a hole over the ridge in view 0, and points sampled on the wall.

use super::*;
use crate::geometry::fit_homography_dlt;
use crate::scene::{Camera, Pose};
use nalgebra::Vector3;

const W: u32 = 160;
const H: u32 = 120;
const SLOPE: f64 = 0.5;

fn camera(x: f64) -> PosedCamera {
    PosedCamera {
        camera: Camera::pinhole(1, W, H, 140.0, 140.0, 80.0, 60.0),
        pose: Pose::look_at(
            Point3::new(x, 0.0, 0.0),
            Point3::new(x, 0.0, 1.0),
            Vector3::new(0.0, -1.0, 0.0),
        ),
    }
}

/// The wall's depth along the optical axis at pixel centre (u, v) of `cam`.
fn true_depth(cam: &PosedCamera, u: f64, v: f64) -> f64 {
    let c = cam.pose.center();
    let d = cam.camera.ray_direction(&cam.pose, u, v);
    let mut best = f64::MAX;
    for s in [-1.0, 1.0] {
        let t = (6.0 + SLOPE * s * c.x - c.z) / (d.z - SLOPE * s * d.x);
        if t > 0.0 && s * (c.x + t * d.x) >= -1e-9 {
            best = best.min(t);
        }
    }
    // The rays' direction has z = 1 in camera space and the cameras look along +z.
    best
}

fn texture(p: &Point3<f64>) -> [f32; 3] {
    [
        (0.5 + 0.4 * (3.1 * p.x).sin() * (2.3 * p.y).cos()) as f32,
        (0.5 + 0.4 * (1.7 * p.y + 0.5 * p.x).sin()) as f32,
        (0.3 + 0.2 * (5.0 * p.x - 2.0 * p.y).cos()) as f32,
    ]
}

fn render(cam: &PosedCamera) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| {
        let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
        ::image::Rgb(texture(&cam.unproject(u, v, true_depth(cam, u, v))))
    })
}

/// Points on the wall seen by view 0, one per 3×3 pixels (as a sparse reconstruction gives).
fn wall_points() -> Vec<[f32; 3]> {
    let cam = camera(0.0);
    let mut points = Vec::new();
    for y in (1..H).step_by(3) {
        for x in (1..W).step_by(3) {
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            let p = cam.unproject(u, v, true_depth(&cam, u, v));
            points.push([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    points
}

fn hole() -> Mask {
    Mask::from_fn(W, H, |x, y| (56..104).contains(&x) && (36..84).contains(&y))
}

#[test]
fn the_depth_behind_a_hole_follows_the_hidden_ridge() {
    let cam = camera(0.0);
    let mask = hole();
    let depth = hole_depth(&cam, &mask, &wall_points(), &DepthFillConfig::default()).unwrap();
    assert!(depth.support > 100, "support {}", depth.support);
    let (mut err, mut err_flat, mut n) = (0.0, 0.0, 0usize);
    // The baseline: one depth for the whole hole (the median of the band's points).
    let mut band: Vec<f64> = wall_points()
        .iter()
        .filter_map(|p| {
            let (u, v, z) = cam.project(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))?;
            let near = mask.dilated(32).get(u as i64, v as i64) && !mask.get(u as i64, v as i64);
            near.then_some(z)
        })
        .collect();
    band.sort_by(f64::total_cmp);
    let flat = band[band.len() / 2];
    for y in 0..H {
        for x in 0..W {
            if !mask.get(x as i64, y as i64) {
                continue;
            }
            let truth = true_depth(&cam, x as f64 + 0.5, y as f64 + 0.5);
            let got = depth.depth(x, y).expect("every hole pixel has a depth");
            err += (got - truth).abs() / truth;
            err_flat += (flat - truth).abs() / truth;
            n += 1;
        }
    }
    let (err, err_flat) = (err / n as f64, err_flat / n as f64);
    // The crease itself is rounded off (a quadric cannot bend sharply): about 2 %.
    assert!(err < 0.03, "mean relative depth error {err:.4}");
    assert!(
        err < 0.25 * err_flat,
        "{err:.4} against one depth's {err_flat:.4}"
    );
}

/// A texture with detail a few pixels across (the finest a photograph's fill has).
fn fine_texture(p: &Point3<f64>) -> [f32; 3] {
    let v = (0.5 + 0.35 * (26.0 * p.x).sin() * (21.0 * p.y).cos()) as f32;
    [v, 1.0 - v, 0.5]
}

/// What `cam` sees of the wall painted with [`fine_texture`].
fn render_fine(cam: &PosedCamera) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| {
        let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
        ::image::Rgb(fine_texture(&cam.unproject(u, v, true_depth(cam, u, v))))
    })
}

/// Two views of the wall half a unit apart, with the wall's points.
fn two_views_of_the_wall() -> (Vec<PosedCamera>, FillGeometry) {
    let cameras = vec![camera(0.0), camera(0.5)];
    let geometry = FillGeometry {
        cameras: cameras.clone(),
        points: wall_points(),
    };
    (cameras, geometry)
}

/// `error` (mean error against the truth of what a carry with that interpolation gave) is
/// lower by a tenth at least when the carry reads bicubically.
fn assert_bicubic_clearly_nearer(error: impl Fn(Interpolation) -> f32) {
    let (bilinear, bicubic) = (
        error(Interpolation::Bilinear),
        error(Interpolation::Bicubic),
    );
    assert!(
        bicubic < 0.9 * bilinear,
        "bicubic {bicubic:.4} against bilinear {bilinear:.4}"
    );
}

/// The fine texture carried into view 1's hole by depth is nearer its truth when the warp reads
/// the source bicubically (`inpaint.carried_fill_interpolation`) than bilinearly, which averages it.
#[test]
fn bicubic_carries_fine_texture_nearer_the_truth_than_bilinear() {
    let (a, b) = (camera(0.0), camera(0.5));
    let mask_b = hole();
    let depth_b = hole_depth(&b, &mask_b, &wall_points(), &DepthFillConfig::default()).unwrap();
    let (source, truth_b) = (render_fine(&a), render_fine(&b));
    let error = |interpolation: Interpolation| {
        let (warped, valid) = warp_rgb_by_depth(&source, &a, &b, &depth_b, interpolation);
        let (mut sum, mut n) = (0.0f32, 0usize);
        for (x, y, p) in warped.enumerate_pixels() {
            if mask_b.get(x as i64, y as i64) && valid.get(x as i64, y as i64) {
                sum += (p[0] - truth_b.get_pixel(x, y).0[0]).abs();
                n += 1;
            }
        }
        assert!(n > 0);
        sum / n as f32
    };
    assert_bicubic_clearly_nearer(error);
}

#[test]
fn a_hole_without_points_around_it_has_no_depth() {
    let cam = camera(0.0);
    let few: Vec<[f32; 3]> = wall_points().into_iter().take(5).collect();
    assert!(hole_depth(&cam, &hole(), &few, &DepthFillConfig::default()).is_none());
    assert!(
        hole_depth(
            &cam,
            &Mask::new(W, H),
            &wall_points(),
            &DepthFillConfig::default()
        )
        .is_none()
    );
}

/// View 1's hole pixels, carried to view 0 through the estimated depth, land where the wall really
/// is; the best single homography between the views (fitted to every pixel's true motion, better
/// than any estimate from matches) cannot, because the wall is two planes.
#[test]
fn the_fill_carried_by_depth_lands_where_the_truth_does() {
    let (a, b) = (camera(0.0), camera(0.5));
    let mask_b = hole();
    let depth_b = hole_depth(&b, &mask_b, &wall_points(), &DepthFillConfig::default()).unwrap();
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for y in (0..H).step_by(2) {
        for x in (0..W).step_by(2) {
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            if let Some(p) = b.reproject(u, v, true_depth(&b, u, v), &a) {
                from.push([u, v]);
                to.push([p.0, p.1]);
            }
        }
    }
    let h_ba = fit_homography_dlt(&from, &to).unwrap();
    let (mut err_depth, mut err_h, mut n) = (0.0, 0.0, 0usize);
    for y in 0..H {
        for x in 0..W {
            if !mask_b.get(x as i64, y as i64) {
                continue;
            }
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            let truth = b.reproject(u, v, true_depth(&b, u, v), &a).unwrap();
            let by_depth = b.reproject(u, v, depth_b.depth(x, y).unwrap(), &a).unwrap();
            let by_h = h_ba.apply(u, v).unwrap();
            err_depth += (by_depth.0 - truth.0).hypot(by_depth.1 - truth.1);
            err_h += (by_h.0 - truth.0).hypot(by_h.1 - truth.1);
            n += 1;
        }
    }
    let (err_depth, err_h) = (err_depth / n as f64, err_h / n as f64);
    assert!(err_depth < 0.3, "depth path off by {err_depth:.3} px");
    assert!(
        err_depth < 0.5 * err_h,
        "depth {err_depth:.3} px, homography {err_h:.3} px"
    );

    // And the colours: view 0 warped into view 1's hole by depth matches view 1's truth.
    let (warped, valid) = warp_rgb_by_depth(&render(&a), &a, &b, &depth_b, Interpolation::Bilinear);
    let truth_b = render(&b);
    let (mut colour_err, mut m) = (0.0f32, 0usize);
    for (x, y, p) in warped.enumerate_pixels() {
        if mask_b.get(x as i64, y as i64) && valid.get(x as i64, y as i64) {
            let q = truth_b.get_pixel(x, y).0;
            colour_err += (0..3).map(|c| (p[c] - q[c]).abs()).sum::<f32>() / 3.0;
            m += 1;
        }
    }
    assert_eq!(
        m,
        mask_b.count(),
        "every hole pixel has a preimage in view 0"
    );
    assert!(
        colour_err / (m as f32) < 0.02,
        "colour error {}",
        colour_err / m as f32
    );
}

#[test]
fn seeds_lie_on_the_hidden_surface_and_respect_the_budget() {
    let cams = [camera(0.0), camera(0.5)];
    let images: Vec<RgbImage> = cams.iter().map(render).collect();
    let holes = [hole(), hole()];
    let depths: Vec<Option<HoleDepth>> = cams
        .iter()
        .zip(&holes)
        .map(|(c, m)| hole_depth(c, m, &wall_points(), &DepthFillConfig::default()))
        .collect();
    let seeds = unproject_fill(&images, &holes, &depths, &cams, 500);
    assert!(
        seeds.len() <= 500 && seeds.len() > 400,
        "{} seeds",
        seeds.len()
    );
    let mut off = 0.0;
    for (p, rgb) in &seeds {
        let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let wall_z = 6.0 + SLOPE * p.x.abs();
        off += (p.z - wall_z).abs();
        assert!(
            (p.z - wall_z).abs() < 0.4,
            "seed {p:?} off the wall by {}",
            p.z - wall_z
        );
        let expected = texture(&p);
        for c in 0..3 {
            assert!(
                (rgb[c] - expected[c]).abs() < 0.1,
                "{rgb:?} vs {expected:?}"
            );
        }
    }
    let off = off / seeds.len() as f64;
    assert!(off < 0.15, "seeds off the wall by {off:.3} on average");
    assert!(unproject_fill(&images, &holes, &depths, &cams, 0).is_empty());
}

/// View 1's own estimate is made wrong on purpose (its points pushed 0.8 behind the wall, as a
/// different set of neighbours can pull a fit); on the source's surface its hole's rays land on
/// the surface view 0 describes, so a colour carried from view 0 has one place in 3D, and that
/// place is the wall's (view 0's estimate is the good one here).
#[test]
fn on_the_source_surface_every_ray_meets_the_source_views_hidden_surface() {
    let (source_cam, cam) = (camera(0.0), camera(0.5));
    let config = DepthFillConfig::default();
    let source = hole_depth(&source_cam, &hole(), &wall_points(), &config).unwrap();
    let pushed: Vec<[f32; 3]> = wall_points()
        .iter()
        .map(|p| [p[0], p[1], p[2] + 0.8])
        .collect();
    let own = hole_depth(&cam, &hole(), &pushed, &config).unwrap();
    let shared = on_source_surface(&own, &cam, &source, &source_cam);
    let mask = hole();
    let (mut gap, mut err_own, mut err_shared, mut n) = (0.0, 0.0, 0.0, 0usize);
    for y in 0..H {
        for x in 0..W {
            if !mask.get(x as i64, y as i64) {
                continue;
            }
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            let z = shared.depth(x, y).expect("the hole keeps a depth");
            let (su, sv, sz) = source_cam.project(&cam.unproject(u, v, z)).unwrap();
            let on_surface = source.inverse_at(su, sv).expect("inside view 0's estimate");
            gap += ((1.0 / sz - on_surface) / on_surface).abs();
            let truth = true_depth(&cam, u, v);
            err_own += (own.depth(x, y).unwrap() - truth).abs() / truth;
            err_shared += (z - truth).abs() / truth;
            n += 1;
        }
    }
    let (gap, err_own, err_shared) = (gap / n as f64, err_own / n as f64, err_shared / n as f64);
    assert!(
        shared.on_source_surface >= mask.count(),
        "{} pixels on the source's surface",
        shared.on_source_surface
    );
    assert!(gap < 1e-3, "relative gap to view 0's surface {gap:.2e}");
    assert!(err_own > 0.08, "the pushed estimate is off by {err_own:.4}");
    assert!(
        err_shared < 0.03,
        "on the source's surface: {err_shared:.4}"
    );

    // Rays that never meet the source's surface (its estimate covers only view 0's hole and
    // band) keep their own depth: from x = 3 the hole's right side looks past it.
    let aside = camera(3.0);
    let aside_own = hole_depth(&aside, &hole(), &pushed, &config).expect("points around it");
    let partly = on_source_surface(&aside_own, &aside, &source, &source_cam);
    let region = aside_own.inverse.iter().filter(|&&r| r > 0.0).count();
    assert!(
        partly.on_source_surface > 0 && partly.on_source_surface < region,
        "{} of {region} pixels on the source's surface",
        partly.on_source_surface
    );
    assert_eq!(partly.depth(103, 60), aside_own.depth(103, 60));
}

/// Two views of the wall, the fill of view 0's hole carried into view 1's by depth: accepted
/// where view 1's surroundings lie on the surface the carry assumes, refused (and view 1's hole
/// invented afresh) where they do not, here because view 1 was really taken from elsewhere.
#[test]
fn a_carried_fill_is_refused_where_the_surroundings_disagree_with_its_surface() {
    use crate::inpaint::{InpaintConfig, PatchMatchInpainter, Propagation, ViewSet, fill_views};
    let (cameras, geometry) = two_views_of_the_wall();
    let names = vec!["a.png".to_string(), "b.png".to_string()];
    let masks = vec![hole(), hole()];
    let objects: Vec<Vec<Mask>> = masks.iter().map(|m| vec![m.clone()]).collect();
    let config = InpaintConfig {
        propagation: Propagation::Depth,
        background_from_views: false,
        depth: DepthFillConfig {
            carry_max_ring_error: 0.05,
            ..DepthFillConfig::default()
        },
        ..InpaintConfig::default()
    };
    let fill = |images: &[RgbImage]| {
        let set = ViewSet {
            images,
            view_names: &names,
            source_index: 0,
            object_masks: &objects,
            union_masks: &masks,
            pair_homographies: &[None],
            geometry: Some(&geometry),
        };
        fill_views(&set, &PatchMatchInpainter::new(Default::default()), &config).unwrap()
    };

    let right = fill(&[render(&cameras[0]), render(&cameras[1])]);
    let report = &right.reports[1];
    let check = &report.carry_checks[0];
    assert_eq!(check.from, "a.png");
    let error = check.ring_error.expect("the ring is judged");
    assert!(error < 0.04 && !check.refused, "{check:?}");
    assert_eq!(
        (report.from_previous_px, report.invented_px),
        (masks[1].count(), 0)
    );

    // View 1's photograph actually from 1.5 to the side: its surroundings are not where the
    // surface puts view 0's.
    let wrong = fill(&[render(&cameras[0]), render(&camera(1.5))]);
    let report = &wrong.reports[1];
    let check = &report.carry_checks[0];
    assert!(check.refused, "{check:?}");
    assert!(check.ring_error.unwrap() > 0.05, "{check:?}");
    assert_eq!(
        (report.from_previous_px, report.invented_px),
        (0, masks[1].count())
    );
}

/// `inpaint.carried_fill_interpolation` reaches the carry: through `fill_views`, the part of
/// view 1's hole carried from real pixels of view 0 (outside view 0's own hole) is nearer its
/// truth with the default `bicubic` than with `bilinear`.
#[test]
fn the_multi_view_fill_carries_fills_with_the_configured_interpolation() {
    use crate::inpaint::{InpaintConfig, PatchMatchInpainter, Propagation, ViewSet, fill_views};
    let (cameras, geometry) = two_views_of_the_wall();
    let images = vec![render_fine(&cameras[0]), render_fine(&cameras[1])];
    let names = vec!["a.png".to_string(), "b.png".to_string()];
    let masks = vec![hole(), hole()];
    let objects: Vec<Vec<Mask>> = masks.iter().map(|m| vec![m.clone()]).collect();
    let set = ViewSet {
        images: &images,
        view_names: &names,
        source_index: 0,
        object_masks: &objects,
        union_masks: &masks,
        pair_homographies: &[None],
        geometry: Some(&geometry),
    };
    // View 1's hole pixels whose preimage in view 0 is real, clear of the bicubic taps' reach
    // into view 0's invented fill.
    let invented_in_a = masks[0].dilated(3);
    let (a, b) = (&cameras[0], &cameras[1]);
    let real_preimage: Vec<(u32, u32)> = (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .filter(|&(x, y)| masks[1].get(x as i64, y as i64))
        .filter(|&(x, y)| {
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            b.reproject(u, v, true_depth(b, u, v), a)
                .is_some_and(|(px, py)| !invented_in_a.get(px.floor() as i64, py.floor() as i64))
        })
        .collect();
    assert!(real_preimage.len() > 200, "{} pixels", real_preimage.len());
    let error = |interpolation: Interpolation| {
        let config = InpaintConfig {
            propagation: Propagation::Depth,
            background_from_views: false,
            carried_fill_interpolation: interpolation,
            ..InpaintConfig::default()
        };
        let fill =
            fill_views(&set, &PatchMatchInpainter::new(Default::default()), &config).unwrap();
        assert_eq!(
            fill.reports[1].from_previous_px,
            masks[1].count(),
            "all carried"
        );
        let sum: f32 = real_preimage
            .iter()
            .map(|&(x, y)| {
                (fill.images[1].get_pixel(x, y).0[0] - images[1].get_pixel(x, y).0[0]).abs()
            })
            .sum();
        sum / real_preimage.len() as f32
    };
    assert_eq!(
        InpaintConfig::default().carried_fill_interpolation,
        Interpolation::Bicubic
    );
    assert_bicubic_clearly_nearer(error);
}
