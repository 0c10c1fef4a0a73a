//! Where a splat run starts: the scene scale (the means' learning rate and the grow/prune
//! size thresholds are multiples of it) and the initial splats, from the scene's sparse
//! points, with random splats in the image cells no point covers, or random ones in the
//! training frustums when there are no points. Sampling in the frustums (rather than a cube
//! around the scene) puts every initial splat where some view can see and correct it.

use rand::Rng;

use super::config::{GsConfig, SceneScaleMode};
use crate::field::gs::splats::{self, Splats};
use crate::train::{TrainInput, TrainView};

/// The run's scene scale, measured as `cfg.scene_scale` says.
pub fn run_scene_scale(input: &TrainInput, cfg: &GsConfig) -> f32 {
    match cfg.scene_scale {
        SceneScaleMode::Cameras => scene_scale(&input.views),
        SceneScaleMode::Depth => depth_aware_scene_scale(input),
    }
}

/// The scene scale gsplat uses: 1.1 × the largest distance of a camera centre from their mean.
pub fn scene_scale(views: &[TrainView]) -> f32 {
    let centers: Vec<[f64; 3]> = views
        .iter()
        .map(|v| {
            let c = v.cam_to_world.translation;
            [c.x, c.y, c.z]
        })
        .collect();
    let n = centers.len().max(1) as f64;
    let mean = [0, 1, 2].map(|k| centers.iter().map(|c| c[k]).sum::<f64>() / n);
    let max = centers
        .iter()
        .map(|c| {
            ((c[0] - mean[0]).powi(2) + (c[1] - mean[1]).powi(2) + (c[2] - mean[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    // A single camera (or all at one spot) has no extent: fall back to unit scale.
    if max > 1e-9 { (1.1 * max) as f32 } else { 1.0 }
}

/// A scene scale that also fits forward-facing captures: at least 1.1 × the median distance of
/// the scene's content from the camera centres' mean (from the sparse points when there are
/// any, else from each view's near/far bounds as √(near·far)), never below the camera-spread
/// scale. On LLFF-style captures the depth (tens to hundreds of units) dwarfs the camera
/// spread, and a camera-spread scale makes every grown splat "large" (split, never cloned) and
/// the means' learning rate too small to move far splats.
pub fn depth_aware_scene_scale(input: &TrainInput) -> f32 {
    let cameras = scene_scale(&input.views);
    let n = input.views.len().max(1) as f64;
    let mean = input
        .views
        .iter()
        .fold(nalgebra::Vector3::zeros(), |acc, v| {
            acc + v.cam_to_world.translation
        })
        / n;
    let mut depths: Vec<f64> = if input.points.is_empty() {
        input
            .views
            .iter()
            .filter_map(|v| v.near_far)
            .filter(|&(near, far)| near > 0.0 && far > near && far.is_finite())
            .map(|(near, far)| (near * far).sqrt())
            .collect()
    } else {
        input
            .points
            .iter()
            .map(|(p, _)| {
                let p = nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                (p - mean).norm()
            })
            .filter(|d| d.is_finite())
            .collect()
    };
    if depths.is_empty() {
        return cameras;
    }
    depths.sort_by(f64::total_cmp);
    let median = depths[depths.len() / 2];
    cameras.max((1.1 * median) as f32)
}

/// Random splats along the rays of random training pixels, coloured by those pixels; used when
/// the scene has no sparse points. Sampling in the frustums (rather than a cube around the
/// scene) puts every initial splat where some view can see and correct it.
fn random_frustum_init(
    input: &TrainInput,
    cfg: &GsConfig,
    scale: f32,
    rng: &mut impl Rng,
) -> Splats {
    let (points, colors) =
        frustum_samples(input, cfg, scale, cfg.init_random_count, rng, |_, _| true);
    splats::from_points(&points, &colors, cfg.init_opacity, rng)
}

/// `count` points along the rays of random training pixels for which `wanted(view, (x, y))`
/// holds (at random depths within the view's bounds), coloured by those pixels. Gives up after
/// 20 × `count` draws, so a predicate that holds almost nowhere yields fewer points.
fn frustum_samples(
    input: &TrainInput,
    cfg: &GsConfig,
    scale: f32,
    count: usize,
    rng: &mut impl Rng,
    wanted: impl Fn(usize, (u32, u32)) -> bool,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut points = Vec::with_capacity(count);
    let mut colors = Vec::with_capacity(count);
    let mut draws = 0usize;
    while points.len() < count && draws < count.saturating_mul(20) {
        draws += 1;
        let index = rng.random_range(0..input.views.len());
        let view = &input.views[index];
        let (w, h) = view.image.dimensions();
        let (u, v) = (
            rng.random_range(0.0..w as f64),
            rng.random_range(0.0..h as f64),
        );
        let pixel = ((u as u32).min(w - 1), (v as u32).min(h - 1));
        if !wanted(index, pixel) {
            continue;
        }
        let (near, far) = view.near_far.unwrap_or((
            (cfg.init_depth[0] * scale) as f64,
            (cfg.init_depth[1] * scale) as f64,
        ));
        let depth = rng.random_range(near..far.max(near + 1e-6));
        let dir = view.camera.unproject_pinhole(u, v);
        let p = view
            .cam_to_world
            .camera_to_world(&nalgebra::Point3::from(dir * depth));
        points.push([p.x as f32, p.y as f32, p.z as f32]);
        let px = view.image.get_pixel(pixel.0, pixel.1);
        colors.push([px[0], px[1], px[2]]);
    }
    (points, colors)
}

/// Per view, which `cell × cell` image cells at least one of `points` projects into (in front
/// of the camera), row-major; and the fraction of cells covered over all views.
fn point_coverage(input: &TrainInput, points: &[[f32; 3]], cell: u32) -> (Vec<Vec<bool>>, f64) {
    use rayon::prelude::*;
    let grids: Vec<Vec<bool>> = input
        .views
        .par_iter()
        .map(|view| {
            let (w, h) = view.image.dimensions();
            let (gw, gh) = (w.div_ceil(cell) as usize, h.div_ceil(cell) as usize);
            let mut grid = vec![false; gw * gh];
            for p in points {
                let world = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                let Some((u, v)) = view
                    .camera
                    .project_pinhole(&view.cam_to_world.world_to_camera(&world))
                else {
                    continue;
                };
                if u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64 {
                    grid[(v as u32 / cell) as usize * gw + (u as u32 / cell) as usize] = true;
                }
            }
            grid
        })
        .collect();
    let total: usize = grids.iter().map(Vec::len).sum();
    let covered: usize = grids.iter().map(|g| g.iter().filter(|&&c| c).count()).sum();
    (grids, covered as f64 / total.max(1) as f64)
}

/// The initial splats for a fresh run, and how they were made (for the log and the run
/// record's `init`).
pub fn initial_splats(
    input: &TrainInput,
    cfg: &GsConfig,
    scale: f32,
    rng: &mut impl Rng,
) -> (Splats, String) {
    if input.points.is_empty() || cfg.init == crate::points::InitMode::Random {
        return (
            random_frustum_init(input, cfg, scale, rng),
            "random in the training frustums".to_string(),
        );
    }
    let mut pts: Vec<&([f32; 3], [f32; 3])> = input.points.iter().collect();
    if pts.len() > cfg.max_splats {
        // Partial Fisher–Yates: a uniform subset under the cap.
        for i in 0..cfg.max_splats {
            let j = rng.random_range(i..pts.len());
            pts.swap(i, j);
        }
        pts.truncate(cfg.max_splats);
    }
    let mut positions: Vec<[f32; 3]> = pts.iter().map(|p| p.0).collect();
    let mut colors: Vec<[f32; 3]> = pts.iter().map(|p| p.1).collect();
    let mut how = "sparse points".to_string();
    if cfg.init_fill_cell_px > 0 {
        let cell = cfg.init_fill_cell_px;
        let (grids, covered) = point_coverage(input, &positions, cell);
        let want = ((1.0 - covered) * cfg.init_random_count as f64).round() as usize;
        let room = cfg.max_splats.saturating_sub(positions.len());
        let (fill, fill_colors) =
            frustum_samples(input, cfg, scale, want.min(room), rng, |view, (x, y)| {
                let gw = input.views[view].image.width().div_ceil(cell);
                !grids[view][((y / cell) * gw + x / cell) as usize]
            });
        how = format!(
            "{} sparse points (covering {:.1} % of the {cell}-px image cells) + {} random in \
             the uncovered cells",
            positions.len(),
            100.0 * covered,
            fill.len()
        );
        positions.extend(fill);
        colors.extend(fill_colors);
    }
    (
        splats::from_points(&positions, &colors, cfg.init_opacity, rng),
        how,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Camera;
    use crate::train::input::tests::view;
    use rand::SeedableRng;

    #[test]
    fn depth_aware_scale_follows_the_scene_depth_never_below_the_cameras() {
        let at = |x: f64, near_far| {
            let mut v = view(8, 6);
            v.cam_to_world.translation = nalgebra::Vector3::new(x, 0.0, 0.0);
            v.near_far = near_far;
            v
        };
        // Cameras 2 apart (camera scale 1.1), content ~40 away: the depth wins.
        let mut input = TrainInput {
            views: vec![at(-1.0, Some((10.0, 160.0))), at(1.0, Some((10.0, 160.0)))],
            points: Vec::new(),
        };
        assert!((depth_aware_scene_scale(&input) - 1.1 * 40.0).abs() < 1e-3);
        // Points, when there are any, decide instead of the bounds (median distance 5).
        input.points = [3.0f32, 5.0, 7.0]
            .iter()
            .map(|&z| ([0.0, 0.0, z], [0.5; 3]))
            .collect();
        assert!((depth_aware_scene_scale(&input) - 5.5).abs() < 1e-5);
        // Content closer than the camera spread: the camera scale stays.
        input.points = vec![([0.0, 0.0, 0.1], [0.5; 3])];
        assert!((depth_aware_scene_scale(&input) - 1.1).abs() < 1e-6);
        // Nothing to measure depth from: the camera scale.
        let bare = TrainInput {
            views: vec![at(-1.0, None), at(1.0, None)],
            points: Vec::new(),
        };
        assert!((depth_aware_scene_scale(&bare) - 1.1).abs() < 1e-6);
    }

    #[test]
    fn starting_from_points_fills_only_the_cells_no_point_covers() {
        // One 64×48 view looking down +z; points at depth 2 cover the left half of its image.
        let mut v = view(64, 48);
        v.camera = Camera::pinhole(1, 64, 48, 40.0, 40.0, 32.0, 24.0);
        v.near_far = Some((1.0, 3.0));
        let points: Vec<([f32; 3], [f32; 3])> = (0..32)
            .flat_map(|x| (0..48).map(move |y| (x, y)))
            .map(|(x, y)| {
                let (u, w) = (x as f64 + 0.5, y as f64 + 0.5);
                let d = v.camera.unproject_pinhole(u, w) * 2.0;
                ([d.x as f32, d.y as f32, d.z as f32], [0.5; 3])
            })
            .collect();
        let input = TrainInput {
            views: vec![v.clone()],
            points: points.clone(),
        };
        let cfg = GsConfig {
            init_random_count: 400,
            ..GsConfig::default()
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let (splats, how) = initial_splats(&input, &cfg, 1.0, &mut rng);
        let fill = splats.len() - points.len();
        // Half the cells are uncovered: half the random budget.
        assert_eq!(fill, 200, "{how}");
        assert!(
            how.contains("50.0 %") && how.contains("200 random"),
            "{how}"
        );
        for i in points.len()..splats.len() {
            let m = splats.mean(i);
            let p = nalgebra::Point3::new(m[0] as f64, m[1] as f64, m[2] as f64);
            let (u, _) = v.camera.project_pinhole(&p).unwrap();
            assert!(
                u >= 32.0 - 1e-3,
                "fill splat {i} projects to u = {u}, a covered cell"
            );
            assert!(
                (1.0..=3.0 + 1e-3).contains(&p.z),
                "depth {} outside near/far",
                p.z
            );
        }
        // Off: the points alone.
        let off = GsConfig {
            init_fill_cell_px: 0,
            ..cfg
        };
        let (splats, how) = initial_splats(&input, &off, 1.0, &mut rng);
        assert_eq!(
            (splats.len(), how.as_str()),
            (points.len(), "sparse points")
        );
    }

    #[test]
    fn scene_scale_follows_camera_spread() {
        let mut a = view(8, 6);
        let mut b = view(8, 6);
        a.cam_to_world.translation = nalgebra::Vector3::new(-1.0, 0.0, 0.0);
        b.cam_to_world.translation = nalgebra::Vector3::new(1.0, 0.0, 0.0);
        assert!((scene_scale(&[a, b]) - 1.1).abs() < 1e-6);
        assert_eq!(scene_scale(&[view(8, 6)]), 1.0);
    }
}
