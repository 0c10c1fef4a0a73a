//! Checks of the rasteriser: the tiled forward against a brute-force f64 reference, and the
//! hand-written backward against central finite differences.

use super::*;
use crate::field::gs::splats::{SplatInit, logit};
use crate::scene::CameraModel;
use nalgebra::{Matrix2, Matrix3, Point3, Quaternion, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};

pub(crate) fn test_camera(width: u32, height: u32, f: f64) -> (Camera, Pose) {
    let cam = Camera::pinhole(
        1,
        width,
        height,
        f,
        f * 1.05,
        width as f64 * 0.48,
        height as f64 * 0.53,
    );
    let pose = Pose::look_at(
        Point3::new(0.3, -0.2, -4.0),
        Point3::new(0.0, 0.0, 0.0),
        Vector3::new(0.0, -1.0, 0.0),
    );
    (cam, pose)
}

/// Random splats around the origin whose means project inside the image.
pub(crate) fn random_splats(
    rng: &mut impl Rng,
    n: usize,
    log_scale: (f32, f32),
    opacity: (f32, f32),
    degree: u32,
) -> Splats {
    let mut s = Splats::default();
    for _ in 0..n {
        let mut sh_c = [[0.0f32; 3]; sh::MAX_COEFFS];
        for (k, c) in sh_c.iter_mut().enumerate().take(sh::num_coeffs(degree)) {
            for v in c.iter_mut() {
                *v = if k == 0 {
                    sh::rgb_to_dc(rng.random_range(0.25..0.75))
                } else {
                    rng.random_range(-0.05..0.05)
                };
            }
        }
        s.push(&SplatInit {
            mean: [
                rng.random_range(-0.8..0.8),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.8..0.8),
            ],
            log_scale: [
                rng.random_range(log_scale.0..log_scale.1),
                rng.random_range(log_scale.0..log_scale.1),
                rng.random_range(log_scale.0..log_scale.1),
            ],
            quat: [
                rng.random_range(0.3..1.0),
                rng.random_range(-0.7..0.7),
                rng.random_range(-0.7..0.7),
                rng.random_range(-0.7..0.7),
            ],
            opacity_logit: logit(rng.random_range(opacity.0..opacity.1)),
            sh: sh_c,
        });
    }
    s
}

/// Brute force in f64 with nalgebra: every pixel walks every splat in depth order.
fn reference_render(
    splats: &Splats,
    camera: &Camera,
    pose: &Pose,
    degree: u32,
    bg: [f32; 3],
) -> Vec<f64> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    struct P {
        depth: f64,
        mean: Vector2<f64>,
        conic: Matrix2<f64>,
        opacity: f64,
        color: [f64; 3],
    }
    let mut ps = Vec::new();
    for i in 0..splats.len() {
        let m = splats.mean(i);
        let world = Point3::new(m[0] as f64, m[1] as f64, m[2] as f64);
        let pc = pose.world_to_camera(&world);
        if pc.z <= 0.01 {
            continue;
        }
        let q = splats.get(Group::Quats, i);
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(
            q[0] as f64,
            q[1] as f64,
            q[2] as f64,
            q[3] as f64,
        ))
        .to_rotation_matrix()
        .into_inner();
        let ls = splats.get(Group::LogScales, i);
        let s = Matrix3::from_diagonal(&Vector3::new(
            (ls[0] as f64).exp(),
            (ls[1] as f64).exp(),
            (ls[2] as f64).exp(),
        ));
        let cov = rot * s * s * rot.transpose();
        let (fx, fy) = (camera.fx(), camera.fy());
        let j = nalgebra::Matrix2x3::new(
            fx / pc.z,
            0.0,
            -fx * pc.x / (pc.z * pc.z),
            0.0,
            fy / pc.z,
            -fy * pc.y / (pc.z * pc.z),
        );
        let wr = pose.rotation.transpose();
        let cov2 = j * wr * cov * wr.transpose() * j.transpose() + Matrix2::identity() * 0.3;
        let Some(conic) = cov2.try_inverse() else {
            continue;
        };
        let (u, v) = camera.project_pinhole(&pc).unwrap();
        let dir = (world - pose.center()).normalize();
        let y = sh::basis(degree, [dir.x as f32, dir.y as f32, dir.z as f32]);
        let mut color = [0.5f64; 3];
        for (k, yk) in y.iter().enumerate().take(sh::num_coeffs(degree)) {
            let c = splats.sh_coeff(i, k);
            for ch in 0..3 {
                color[ch] += *yk as f64 * c[ch] as f64;
            }
        }
        ps.push(P {
            depth: pc.z,
            mean: Vector2::new(u, v),
            conic,
            opacity: splats.opacity(i) as f64,
            color: color.map(|c| c.max(0.0)),
        });
    }
    ps.sort_by(|a, b| a.depth.total_cmp(&b.depth));
    let mut img = vec![0.0; w * h * 3];
    for py in 0..h {
        for px in 0..w {
            let x = Vector2::new(px as f64 + 0.5, py as f64 + 0.5);
            let mut t = 1.0;
            let mut c = [0.0; 3];
            for p in &ps {
                let d = x - p.mean;
                let power = -0.5 * (d.transpose() * p.conic * d)[0];
                let alpha = (p.opacity * power.exp()).min(0.99);
                if alpha < 1.0 / 255.0 {
                    continue;
                }
                let next = t * (1.0 - alpha);
                if next < 1e-4 {
                    break;
                }
                for ch in 0..3 {
                    c[ch] += p.color[ch] * alpha * t;
                }
                t = next;
            }
            for ch in 0..3 {
                img[(py * w + px) * 3 + ch] = c[ch] + t * bg[ch] as f64;
            }
        }
    }
    img
}

#[test]
fn tiled_forward_matches_brute_force_reference() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    // 70×50 leaves partial tiles on both edges.
    let (cam, pose) = test_camera(70, 50, 60.0);
    let rc = RenderCamera::new(&cam, &pose).unwrap();
    for (degree, n) in [(0, 150), (3, 300)] {
        let splats = random_splats(&mut rng, n, (-3.5, -1.5), (0.05, 0.95), degree);
        let bg = [0.1, 0.4, 0.7];
        let fast = render(&splats, &rc, degree, bg);
        let slow = reference_render(&splats, &cam, &pose, degree, bg);
        let mut max_err = 0.0f64;
        let mut sum_err = 0.0;
        for (a, b) in fast.image.iter().zip(&slow) {
            let e = (*a as f64 - b).abs();
            max_err = max_err.max(e);
            sum_err += e;
        }
        let mean_err = sum_err / slow.len() as f64;
        // f32 against f64 can flip a pixel at the 1/255 cut-off (a jump of ≤ 1/255 · colour);
        // anything systematic (projection, ordering, compositing) shows up far above these.
        assert!(max_err < 1e-2, "degree {degree}: max error {max_err}");
        assert!(mean_err < 1e-4, "degree {degree}: mean error {mean_err}");
        let contrast = slow.iter().map(|v| (v - slow[0]).abs()).fold(0.0, f64::max);
        assert!(contrast > 0.2, "the scene must actually cover the image");
    }
}

#[test]
fn distorted_cameras_are_rejected_and_undistorted_ones_accepted() {
    let (mut cam, pose) = test_camera(32, 32, 30.0);
    cam.model = CameraModel::OpenCv;
    cam.params.extend_from_slice(&[0.1, 0.0, 0.0, 0.0]);
    let err = RenderCamera::new(&cam, &pose).unwrap_err().to_string();
    assert!(err.contains("OPENCV") && err.contains("pinhole"), "{err}");
    cam.params[4] = 0.0;
    assert!(RenderCamera::new(&cam, &pose).is_ok());
}

#[test]
fn compositing_stops_before_transmittance_falls_below_threshold() {
    let (cam, pose) = test_camera(32, 32, 30.0);
    let rc = RenderCamera::new(&cam, &pose).unwrap();
    // Huge splats of opacity 0.95 stacked along the view: after three, T ≈ 0.05³ = 1.25e-4, and
    // a fourth would take it below 1e-4, so it must not contribute at all.
    let stack = |count: usize| {
        let mut s = Splats::default();
        for k in 0..count {
            let mut shc = [[0.0f32; 3]; sh::MAX_COEFFS];
            shc[0] = [sh::rgb_to_dc(0.2 + 0.2 * k as f32); 3];
            s.push(&SplatInit {
                mean: [0.0, 0.0, -1.0 + k as f32],
                log_scale: [2.0; 3],
                quat: [1.0, 0.0, 0.0, 0.0],
                opacity_logit: logit(0.95),
                sh: shc,
            });
        }
        render(&s, &rc, 0, [1.0; 3])
    };
    let three = stack(3);
    let four = stack(4);
    let centre = 16 * 32 + 16;
    // Away from the centre the splats are fainter and the fourth may count; at the centre not.
    assert_eq!(
        three.image[centre * 3],
        four.image[centre * 3],
        "the fourth splat must be skipped"
    );
    let t = 1.0 - four.alpha[centre];
    assert!((1e-4..2e-4).contains(&t), "final transmittance {t}");
    let two = stack(2);
    assert!(
        (two.image[centre * 3] - three.image[centre * 3]).abs() > 3e-4,
        "the third splat contributes"
    );
}

/// Σ over pixels of weight · image, accumulated in f64.
fn weighted_sum(out: &Rendered, weights: &[f32]) -> f64 {
    out.image
        .iter()
        .zip(weights)
        .map(|(a, b)| *a as f64 * *b as f64)
        .sum()
}

/// Checks every parameter of `groups` against central differences of a random linear loss.
fn check_gradients(splats: &Splats, degree: u32, groups: &[Group]) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let (cam, pose) = test_camera(24, 20, 20.0);
    let rc = RenderCamera::new(&cam, &pose).unwrap();
    let bg = [0.3, 0.2, 0.6];
    let fwd = render(splats, &rc, degree, bg);
    let weights: Vec<f32> = (0..fwd.image.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let grads = backward(splats, &rc, &fwd, &weights);
    let eps = 1e-3f32;
    let mut checked = 0;
    for &g in groups {
        let stride = g.stride();
        let count = if g == Group::ShRest {
            sh::num_coeffs(degree) * 3 - 3
        } else {
            stride
        };
        for i in 0..splats.len() {
            for k in 0..count {
                let idx = i * stride + k;
                let mut plus = splats.clone();
                plus.group_mut(g)[idx] += eps;
                let mut minus = splats.clone();
                minus.group_mut(g)[idx] -= eps;
                let lp = weighted_sum(&render(&plus, &rc, degree, bg), &weights);
                let lm = weighted_sum(&render(&minus, &rc, degree, bg), &weights);
                let fd = ((lp - lm) / (2.0 * eps as f64)) as f32;
                let an = grads.group(g)[idx];
                let tol = 2e-2 + 2e-2 * fd.abs().max(an.abs());
                assert!(
                    (fd - an).abs() <= tol,
                    "{} splat {i} component {k}: analytic {an}, finite difference {fd}",
                    g.name()
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 0);
}

/// Splats whose 1/255 contour lies outside the small image, so the rendered image is a smooth
/// function of every parameter and finite differences are exact up to rounding.
pub(crate) fn smooth_scene(degree: u32) -> Splats {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    random_splats(&mut rng, 5, (0.3, 0.7), (0.2, 0.7), degree)
}

#[test]
fn gradients_match_finite_differences_for_geometry_opacity_and_colour() {
    let splats = smooth_scene(0);
    let (cam, pose) = test_camera(24, 20, 20.0);
    let rc = RenderCamera::new(&cam, &pose).unwrap();
    let fwd = render(&splats, &rc, 0, [0.0; 3]);
    assert_eq!(fwd.visible_count(), splats.len());
    check_gradients(
        &splats,
        0,
        &[
            Group::Means,
            Group::LogScales,
            Group::Quats,
            Group::OpacityLogits,
            Group::ShDc,
        ],
    );
}

#[test]
fn gradients_match_finite_differences_for_higher_sh_bands() {
    // Means included: at degree 3 colour depends on the mean through the view direction.
    check_gradients(
        &smooth_scene(3),
        3,
        &[Group::Means, Group::ShDc, Group::ShRest],
    );
}

#[test]
fn mean2d_gradient_norm_is_reported_for_visible_splats() {
    let splats = smooth_scene(0);
    let (cam, pose) = test_camera(24, 20, 20.0);
    let rc = RenderCamera::new(&cam, &pose).unwrap();
    let fwd = render(&splats, &rc, 0, [0.0; 3]);
    let ones = vec![1.0; fwd.image.len()];
    let g = backward(&splats, &rc, &fwd, &ones);
    assert!(g.visible.iter().all(|v| *v));
    assert!(g.mean2d_norm.iter().any(|v| *v > 0.0));
    assert!(g.all_finite());
    // The size statistic is the projected radius over the larger image side.
    for (r, p) in g.radius2d.iter().zip(&fwd.projected) {
        assert!(
            (r - p.radius / 24.0).abs() < 1e-6 && *r > 0.0,
            "{r} vs {}",
            p.radius
        );
    }
}

/// The AVX2 pixel loops against the scalar ones on scenes dense enough that pixels saturate
/// (so early termination and the walked counts matter) and with partial tiles on both edges.
#[test]
fn simd_and_scalar_pixel_loops_agree() {
    if !simd_available() {
        eprintln!("no AVX2/FMA on this CPU: only the scalar loops exist here");
        return;
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(21);
    let (cam, pose) = test_camera(53, 37, 45.0);
    let rc = RenderCamera::new(&cam, &pose).unwrap();
    for (degree, n, opacity) in [(0, 200, (0.05, 0.95)), (3, 600, (0.6, 0.99))] {
        let splats = random_splats(&mut rng, n, (-3.0, -1.2), opacity, degree);
        let bg = [0.2, 0.5, 0.3];
        let scalar = render_with(&splats, &rc, degree, bg, false);
        let vector = render_with(&splats, &rc, degree, bg, true);
        let max_err = scalar
            .image
            .iter()
            .zip(&vector.image)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max_err < 1e-4, "forward differs by {max_err}");
        let same_walk = scalar
            .n_walked
            .iter()
            .zip(&vector.n_walked)
            .filter(|(a, b)| a == b)
            .count();
        assert!(
            same_walk as f64 >= 0.99 * scalar.n_walked.len() as f64,
            "walked counts differ at {} pixels",
            scalar.n_walked.len() - same_walk
        );
        if opacity.0 > 0.5 {
            let saturated = vector.final_t.iter().filter(|&&t| t < 1e-3).count();
            assert!(
                saturated > 100,
                "the dense scene must saturate pixels ({saturated})"
            );
        }
        let weights: Vec<f32> = (0..scalar.image.len())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let gs = backward_with(&splats, &rc, &scalar, &weights, false);
        let gv = backward_with(&splats, &rc, &vector, &weights, true);
        for g in Group::ALL {
            let (a, b) = (gs.group(g), gv.group(g));
            let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(
                worst <= 2e-3 * scale + 1e-6,
                "{}: {worst} of {scale}",
                g.name()
            );
        }
        assert_eq!(gs.visible, gv.visible);
    }
}
