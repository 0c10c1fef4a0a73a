//! Splat rendering on burn's `Cube` (wgpu) backend: projection as burn tensor code, the
//! per-pixel work as one custom op over the kernels of `raster_gpu.rs` (built with
//! `--features gpu`).
//!
//! The split follows gsplat's (project, then rasterise): the projection is per splat and
//! elementwise, so written as burn tensor operations it runs on the device as it is and burn's
//! autodiff differentiates it (the EWA covariance, the clamped Jacobian, the quaternion, the SH
//! colour and its view direction), which leaves one hand-written backward, the rasteriser's.
//! The arithmetic is that of `raster.rs` (`project_parts`, `project`), term for term, and the
//! tests hold the two to each other: images, every gradient group and the densification
//! statistics.
//!
//! Culling happens in the projection as in `raster::project`: a splat behind the near plane,
//! with a degenerate covariance, an opacity below 1/255 or a footprint off the image gets
//! radius 0 and never enters a tile list; its screen-space gradients are then exactly zero, and
//! the projection is evaluated with safe stand-ins (depth 1, determinant 1) so nothing
//! upstream of them is infinite.

// burn's extension API names the inputs one by one.
#![allow(clippy::too_many_arguments)]

use std::sync::Arc;

use burn::backend::Cube;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients as AutodiffGradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, backend_extension};
use burn::tensor::activation::sigmoid;
use burn::tensor::{Bool, Tensor};

use super::raster_gpu::{self, ForwardState, Frame, ScreenSplats};
use super::sh;
use super::tensors::{RasterSettings, SplatTensors};

use super::constants::{ALPHA_MIN, FRUSTUM_MARGIN, LOW_PASS, NEAR};

/// What the screen-space rasteriser needs besides the splats.
#[derive(Clone, Debug, PartialEq)]
pub struct ScreenSettings {
    pub frame: Frame,
    pub background: [f32; 3],
}

/// The per-pixel half of the rasteriser as a burn backend extension.
#[backend_extension(Cube, Autodiff)]
pub trait ScreenRasterOps: Backend {
    /// Renders projected splats: `mean2d [N, 2]`, `conic [N, 3]`, `color [N, 3]`,
    /// `opacity [N]`, and `aux [N, 3]` = (depth, radius, `ln(1/(255·opacity))`), which gets no
    /// gradient. `probe [N, 2]` only collects densification statistics in the backward, as in
    /// `op.rs`. Returns `[H, W, 3]`.
    fn rasterize_screen(
        mean2d: FloatTensor<Self>,
        conic: FloatTensor<Self>,
        color: FloatTensor<Self>,
        opacity: FloatTensor<Self>,
        probe: FloatTensor<Self>,
        aux: FloatTensor<Self>,
        settings: ScreenSettings,
    ) -> FloatTensor<Self>;
}

impl ScreenRasterOps for Cube {
    fn rasterize_screen(
        mean2d: FloatTensor<Self>,
        conic: FloatTensor<Self>,
        color: FloatTensor<Self>,
        opacity: FloatTensor<Self>,
        _probe: FloatTensor<Self>,
        aux: FloatTensor<Self>,
        settings: ScreenSettings,
    ) -> FloatTensor<Self> {
        let splats = ScreenSplats::new(mean2d, conic, color, opacity, aux);
        raster_gpu::forward(&splats, settings.frame, settings.background).0
    }
}

#[derive(Debug)]
struct ScreenState {
    splats: ScreenSplats,
    forward: ForwardState,
}

#[derive(Debug)]
struct ScreenBackward;

impl Backward<Cube, 5> for ScreenBackward {
    type State = Arc<ScreenState>;

    fn backward(
        self,
        ops: Ops<Self::State, 5>,
        grads: &mut AutodiffGradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let d_image = grads.consume::<Cube>(&ops.node);
        let state = ops.state;
        let g = raster_gpu::backward(&state.splats, &state.forward, d_image);
        let [mean2d, conic, color, opacity, probe] = ops.parents;
        for (parent, values) in [mean2d, conic, color, opacity, probe]
            .into_iter()
            .zip([g.mean2d, g.conic, g.color, g.opacity, g.probe])
        {
            if let Some(node) = parent {
                grads.register::<Cube>(node.id, values);
            }
        }
    }
}

impl<C: CheckpointStrategy> ScreenRasterOps for Autodiff<Cube, C> {
    fn rasterize_screen(
        mean2d: FloatTensor<Self>,
        conic: FloatTensor<Self>,
        color: FloatTensor<Self>,
        opacity: FloatTensor<Self>,
        probe: FloatTensor<Self>,
        aux: FloatTensor<Self>,
        settings: ScreenSettings,
    ) -> FloatTensor<Self> {
        let guards = [
            mean2d.node(),
            conic.node(),
            color.node(),
            opacity.node(),
            probe.node(),
        ];
        let splats = ScreenSplats::new(
            mean2d.into_primitive(),
            conic.into_primitive(),
            color.into_primitive(),
            opacity.into_primitive(),
            aux.into_primitive(),
        );
        let (image, forward) = raster_gpu::forward(&splats, settings.frame, settings.background);
        match ScreenBackward
            .prepare::<C>(guards)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(Arc::new(ScreenState { splats, forward }), image),
            OpsKind::UnTracked(prep) => prep.finish(image),
        }
    }
}

/// Projected splats as tensors; `aux` is detached.
pub struct Screen {
    pub mean2d: Tensor<2>,
    pub conic: Tensor<2>,
    pub color: Tensor<2>,
    pub opacity: Tensor<1>,
    pub aux: Tensor<2>,
}

fn column(t: &Tensor<2>, k: usize) -> Tensor<1> {
    t.clone().narrow(1, k, 1).squeeze_dim::<1>(1)
}

fn dot3(a: &[Tensor<1>; 3], b: &[Tensor<1>; 3]) -> Tensor<1> {
    a[0].clone() * b[0].clone() + a[1].clone() * b[1].clone() + a[2].clone() * b[2].clone()
}

/// The SH basis of `sh::basis` on unit directions (x, y, z), up to `degree`.
fn sh_basis(degree: u32, d: &[Tensor<1>; 3]) -> Vec<Tensor<1>> {
    let (x, y, z) = (d[0].clone(), d[1].clone(), d[2].clone());
    let mut basis = vec![x.clone().zeros_like() + sh::C0];
    if degree >= 1 {
        basis.push(y.clone() * -sh::C1);
        basis.push(z.clone() * sh::C1);
        basis.push(x.clone() * -sh::C1);
    }
    if degree >= 2 {
        let (xx, yy, zz) = (
            x.clone() * x.clone(),
            y.clone() * y.clone(),
            z.clone() * z.clone(),
        );
        basis.push(x.clone() * y.clone() * sh::C2[0]);
        basis.push(y.clone() * z.clone() * sh::C2[1]);
        basis.push((zz.clone() * 2.0 - xx.clone() - yy.clone()) * sh::C2[2]);
        basis.push(x.clone() * z.clone() * sh::C2[3]);
        basis.push((xx.clone() - yy.clone()) * sh::C2[4]);
        if degree >= 3 {
            basis.push(y.clone() * (xx.clone() * 3.0 - yy.clone()) * sh::C3[0]);
            basis.push(x.clone() * y.clone() * z.clone() * sh::C3[1]);
            basis.push(y.clone() * (zz.clone() * 4.0 - xx.clone() - yy.clone()) * sh::C3[2]);
            basis.push(
                z.clone() * (zz.clone() * 2.0 - xx.clone() * 3.0 - yy.clone() * 3.0) * sh::C3[3],
            );
            basis.push(x.clone() * (zz.clone() * 4.0 - xx.clone() - yy.clone()) * sh::C3[4]);
            basis.push(z.clone() * (xx.clone() - yy.clone()) * sh::C3[5]);
            basis.push(x * (xx - yy * 3.0) * sh::C3[6]);
        }
    }
    basis
}

/// Projects every splat of `t` for `settings.camera`, as `raster::project` does.
pub fn project(t: &SplatTensors, settings: &RasterSettings) -> Screen {
    let cam = &settings.camera;
    let w = &cam.rot;
    let m: [Tensor<1>; 3] = std::array::from_fn(|k| column(&t.means, k));
    let p_cam: [Tensor<1>; 3] = std::array::from_fn(|r| {
        m[0].clone() * w[r][0] + m[1].clone() * w[r][1] + m[2].clone() * w[r][2] + cam.trans[r]
    });
    let in_front: Tensor<1, Bool> = p_cam[2].clone().greater_elem(NEAR);
    let z = p_cam[2].clone().mask_fill(in_front.clone().bool_not(), 1.0);

    // Σ = R S Sᵀ Rᵀ from the normalised quaternion and the scales.
    let q: [Tensor<1>; 4] = std::array::from_fn(|k| column(&t.quats, k));
    let norm = (q[0].clone().square()
        + q[1].clone().square()
        + q[2].clone().square()
        + q[3].clone().square())
    .sqrt()
    .clamp_min(1e-12);
    let [qw, qx, qy, qz] = q.map(|v| v / norm.clone());
    let two = |a: &Tensor<1>, b: &Tensor<1>| a.clone() * b.clone() * 2.0;
    let one_minus =
        |a: &Tensor<1>, b: &Tensor<1>| (a.clone() * a.clone() + b.clone() * b.clone()) * -2.0 + 1.0;
    let rot: [[Tensor<1>; 3]; 3] = [
        [
            one_minus(&qy, &qz),
            two(&qx, &qy) - two(&qw, &qz),
            two(&qx, &qz) + two(&qw, &qy),
        ],
        [
            two(&qx, &qy) + two(&qw, &qz),
            one_minus(&qx, &qz),
            two(&qy, &qz) - two(&qw, &qx),
        ],
        [
            two(&qx, &qz) - two(&qw, &qy),
            two(&qy, &qz) + two(&qw, &qx),
            one_minus(&qx, &qy),
        ],
    ];
    let scale: [Tensor<1>; 3] = std::array::from_fn(|k| column(&t.log_scales, k).exp());
    let rs: [[Tensor<1>; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| rot[i][j].clone() * scale[j].clone()));
    let cov3: [[Tensor<1>; 3]; 3] =
        std::array::from_fn(|a| std::array::from_fn(|b| dot3(&rs[a], &rs[b])));

    // The Jacobian at the position clamped to the field of view widened by 30 %.
    let (wf, hf) = (cam.width as f32, cam.height as f32);
    let margin_x = FRUSTUM_MARGIN * 0.5 * wf / cam.fx;
    let margin_y = FRUSTUM_MARGIN * 0.5 * hf / cam.fy;
    let x = p_cam[0].clone() / z.clone();
    let y = p_cam[1].clone() / z.clone();
    let tx = x.clamp(
        -cam.cx / cam.fx - margin_x,
        (wf - cam.cx) / cam.fx + margin_x,
    );
    let ty = y.clamp(
        -cam.cy / cam.fy - margin_y,
        (hf - cam.cy) / cam.fy + margin_y,
    );
    let j00 = z.clone().ones_like() * cam.fx / z.clone();
    let j02 = tx * -cam.fx / z.clone();
    let j11 = z.clone().ones_like() * cam.fy / z.clone();
    let j12 = ty * -cam.fy / z.clone();
    let m0: [Tensor<1>; 3] = std::array::from_fn(|c| j00.clone() * w[0][c] + j02.clone() * w[2][c]);
    let m1: [Tensor<1>; 3] = std::array::from_fn(|c| j11.clone() * w[1][c] + j12.clone() * w[2][c]);
    let ms = |mm: &[Tensor<1>; 3]| -> [Tensor<1>; 3] {
        std::array::from_fn(|c| {
            mm[0].clone() * cov3[0][c].clone()
                + mm[1].clone() * cov3[1][c].clone()
                + mm[2].clone() * cov3[2][c].clone()
        })
    };
    let (ms0, ms1) = (ms(&m0), ms(&m1));
    let a = dot3(&ms0, &m0) + LOW_PASS;
    let b = dot3(&ms0, &m1);
    let c = dot3(&ms1, &m1) + LOW_PASS;
    let det = a.clone() * c.clone() - b.clone() * b.clone();
    let regular = det.clone().greater_elem(0.0);
    let det_safe = det.clone().mask_fill(regular.clone().bool_not(), 1.0);

    let opacity = sigmoid(t.opacity_logits.clone());
    let opaque = opacity.clone().greater_equal_elem(ALPHA_MIN);

    let mean_x = p_cam[0].clone() * cam.fx / z.clone() + cam.cx;
    let mean_y = p_cam[1].clone() * cam.fy / z.clone() + cam.cy;

    // The footprint, as `raster::project`: no gradient.
    let (a_d, c_d, det_d, o_d) = (
        a.clone().detach(),
        c.clone().detach(),
        det.detach(),
        opacity.clone().detach(),
    );
    let mid = (a_d + c_d) * 0.5;
    let lambda_max = mid.clone() + (mid.clone() * mid - det_d).clamp_min(0.0).sqrt();
    let extent = ((o_d.clone() * 255.0).log() * 2.0).clamp_min(0.0).sqrt();
    let radius = (extent * lambda_max.sqrt()).ceil();
    let (mx, my) = (mean_x.clone().detach(), mean_y.clone().detach());
    let on_image = radius
        .clone()
        .greater_elem(0.0)
        .bool_and((mx.clone() + radius.clone()).greater_equal_elem(0.0))
        .bool_and((mx - radius.clone()).lower_equal_elem(wf))
        .bool_and((my.clone() + radius.clone()).greater_equal_elem(0.0))
        .bool_and((my - radius.clone()).lower_equal_elem(hf));
    let visible = in_front
        .bool_and(regular)
        .bool_and(opaque)
        .bool_and(on_image);
    let radius = radius.mask_fill(visible.bool_not(), 0.0);
    let min_power = (o_d.ones_like() * ALPHA_MIN / o_d).log();

    // Colour from the SH coefficients seen along the camera-to-splat direction.
    let v: [Tensor<1>; 3] = std::array::from_fn(|k| m[k].clone() - cam.center[k]);
    let dist = (v[0].clone().square() + v[1].clone().square() + v[2].clone().square())
        .sqrt()
        .clamp_min(1e-12);
    let dir = v.map(|vk| vk / dist.clone());
    let basis = sh_basis(settings.sh_degree, &dir);
    let color: Vec<Tensor<1>> = (0..3)
        .map(|ch| {
            let mut acc = column(&t.sh_dc, ch) * sh::C0 + 0.5;
            for (k, yk) in basis.iter().enumerate().skip(1) {
                acc = acc + yk.clone() * column(&t.sh_rest, (k - 1) * 3 + ch);
            }
            acc.clamp_min(0.0)
        })
        .collect();

    Screen {
        mean2d: Tensor::stack(vec![mean_x, mean_y], 1),
        conic: Tensor::stack(
            vec![
                c / det_safe.clone(),
                b.neg() / det_safe.clone(),
                a / det_safe,
            ],
            1,
        ),
        color: Tensor::stack(color, 1),
        opacity,
        aux: Tensor::stack(vec![z.detach(), radius, min_power], 1),
    }
}

/// Renders `t` on its Cube device: `[H, W, 3]`, differentiable when the inputs track gradients.
pub fn render(t: &SplatTensors, settings: &RasterSettings) -> Tensor<3> {
    let screen = project(t, settings);
    let out = <burn::backend::Dispatch as ScreenRasterOps>::rasterize_screen(
        screen.mean2d.into_dispatch(),
        screen.conic.into_dispatch(),
        screen.color.into_dispatch(),
        screen.opacity.into_dispatch(),
        t.probe.clone().into_dispatch(),
        screen.aux.into_dispatch(),
        ScreenSettings {
            frame: Frame {
                width: settings.camera.width,
                height: settings.camera.height,
            },
            background: settings.background,
        },
    );
    Tensor::<3>::from_dispatch(out)
}

#[cfg(test)]
mod tests;
