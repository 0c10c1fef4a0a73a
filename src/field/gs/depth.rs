//! The splats' depth map: the alpha-weighted camera-space z of the splat centres,
//! `Σ wᵢ zᵢ / Σ wᵢ` with wᵢ each splat's blending weight (gsplat's "ED" render mode).
//!
//! Rendered by the colour rasteriser itself rather than by a depth channel of its own: each splat
//! is given the colour (zᵢ, 1, 0) for this camera (an SH degree-0 coefficient, computed on the
//! splats' device) and composited over black, so the red channel is Σ wᵢ zᵢ and the green one
//! Σ wᵢ, the accumulated opacity. Blending weights, tile lists, sorting and the early stop are
//! then exactly those of the RGB render, the CPU and GPU kernels both serve unchanged, and no
//! kernel grows a channel that training never reads. The cost is one more rasterisation per
//! depth frame. Colours are clamped at zero, which never bites: a visible splat has z > the near
//! plane.

use burn::tensor::{Tensor, TensorData};

use super::raster::RenderCamera;
use super::sh;
use super::tensors::{RasterSettings, SplatTensors};
use crate::compute::tensor_values;
use crate::image::depth::DepthMap;

/// `t` with every splat's colour set to (z, 1, 0), z its centre's depth in `camera`.
fn depth_coloured(t: &SplatTensors, camera: &RenderCamera) -> SplatTensors {
    let device = t.means.device();
    let n = t.means.dims()[0];
    let row = Tensor::<2>::from_data(TensorData::new(camera.rot[2].to_vec(), [3, 1]), &device);
    let z = t.means.clone().matmul(row) + camera.trans[2];
    let ones = z.ones_like();
    let dc = Tensor::cat(
        vec![
            (z - 0.5) / sh::C0,
            ones.clone() * sh::rgb_to_dc(1.0),
            ones * sh::rgb_to_dc(0.0),
        ],
        1,
    );
    debug_assert_eq!(dc.dims(), [n, 3]);
    SplatTensors {
        sh_dc: dc,
        ..t.clone()
    }
}

/// The depth map of `t` seen by `camera`, on the tensors' device (CPU or GPU).
pub fn render_depth(t: &SplatTensors, camera: &RenderCamera) -> DepthMap {
    let (w, h) = (camera.width, camera.height);
    if t.means.dims()[0] == 0 {
        return DepthMap::from_weighted(w as u32, h as u32, &vec![0.0; w * h], &vec![0.0; w * h]);
    }
    let settings = RasterSettings {
        camera: camera.clone(),
        sh_degree: 0,
        background: [0.0; 3],
    };
    let rgb = tensor_values(depth_coloured(t, camera).render(&settings));
    let weighted_z: Vec<f32> = rgb.iter().step_by(3).copied().collect();
    let weight: Vec<f32> = rgb.iter().skip(1).step_by(3).copied().collect();
    DepthMap::from_weighted(w as u32, h as u32, &weighted_z, &weight)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::gs::splats::{SplatInit, Splats, logit};
    use crate::scene::{Camera, Pose};
    use burn::tensor::Device;

    /// A flat, opaque splat facing the camera at the identity pose, centred on the ray through
    /// normalised image position (x/z, y/z) at depth z, `radius` wide in the image plane.
    fn wall(x_over_z: f32, y_over_z: f32, z: f32, radius: f32) -> SplatInit {
        let mut sh = [[0.0; 3]; sh::MAX_COEFFS];
        sh[0] = [sh::rgb_to_dc(0.8); 3];
        SplatInit {
            mean: [x_over_z * z, y_over_z * z, z],
            log_scale: [radius.ln(), radius.ln(), (0.01f32).ln()],
            quat: [1.0, 0.0, 0.0, 0.0],
            opacity_logit: logit(0.99),
            sh,
        }
    }

    fn depth_of(splats: &Splats, camera: &RenderCamera) -> DepthMap {
        let t = SplatTensors::from_splats(splats, &Device::flex(), false).unwrap();
        render_depth(&t, camera)
    }

    #[test]
    fn depth_at_a_splats_centre_is_its_z_and_the_nearer_splat_wins() {
        let cam = Camera::pinhole(1, 64, 48, 50.0, 50.0, 32.0, 24.0);
        let rc = RenderCamera::new(&cam, &Pose::identity()).unwrap();
        // Left: a small splat at z = 2 (σ 7.5 px, centred on pixel 12); right: a wide one at
        // z = 5 (σ 20 px, centred on pixel 47), whose tail reaches behind the near one.
        let mut s = Splats::default();
        s.push(&wall(-0.4, 0.0, 2.0, 0.3));
        s.push(&wall(0.3, 0.0, 5.0, 2.0));
        let d = depth_of(&s, &rc);
        let (near, far) = (d.get(12, 24).unwrap(), d.get(47, 24).unwrap());
        // The near splat's α of 0.99 leaves the far one well under 1 % of the weight there.
        assert!((near - 2.0).abs() < 0.02, "near {near}");
        assert!((far - 5.0).abs() < 0.02, "far {far}");
        // Two σ from the wide splat, nothing else: accumulated opacity 0.13, no surface.
        assert_eq!(d.get(0, 0), None);
        // Seen from 1 unit further back, the near splat (now at pixel 18) is 1 unit deeper.
        let back = Pose {
            translation: nalgebra::Vector3::new(0.0, 0.0, -1.0),
            ..Pose::identity()
        };
        let rc_back = RenderCamera::new(&cam, &back).unwrap();
        let near_back = depth_of(&s, &rc_back).get(18, 24).unwrap();
        assert!(
            (near_back - 3.0).abs() < 0.02,
            "from further back {near_back}"
        );
    }

    #[test]
    fn no_splats_no_surface() {
        let cam = Camera::pinhole(1, 8, 6, 5.0, 5.0, 4.0, 3.0);
        let rc = RenderCamera::new(&cam, &Pose::identity()).unwrap();
        let d = depth_of(&Splats::default(), &rc);
        assert!(d.depth.iter().all(Option::is_none));
        assert_eq!(d.depth.len(), 48);
    }
}
