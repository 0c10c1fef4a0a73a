//! Rays through the proposal samplers and the field to colours: [`march`] is the one path both
//! training and rendering take; [`render_image`] renders a trained model for a scene camera, and
//! [`render_frame`] its depth map with it from the same samples: the expected ray distance
//! (`volume::expected_distance`) in scene units, turned into camera-space z (times the cosine
//! between the ray and the optical axis) so that it means what the splats' depth means.
//!
//! Per batch of rays: uniform lin-disp bins → proposal 0's weights → PDF resampling →
//! proposal 1's weights → PDF resampling → the field's density and colour → weights and the
//! composited colour. Each proposal level's bins and weights are returned for the interlevel
//! loss; the resampling itself reads the weights detached, as nerfstudio's sampler does.

use burn::tensor::{Device, Int, Tensor, TensorData};

use super::field::{Architecture, FieldTensors, SH_DIM, sh_encoding};
use super::model::NerfModel;
use super::sampler::{self, Bins};
use super::{NerfConfig, NerfError, volume};
use crate::compute::tensor_values;
use crate::image::RgbImage;
use crate::image::depth::DepthMap;
use crate::scene::{Camera, Pose};

/// Rays in normalised space, with the training image each comes from (`None`: render with
/// the mean appearance code).
#[derive(Clone, Debug, Default)]
pub struct Rays {
    pub origins: Vec<[f32; 3]>,
    pub dirs: Vec<[f32; 3]>,
    pub images: Option<Vec<u32>>,
}

/// One batch's results.
pub struct Marched {
    /// `[R, 3]`.
    pub rgb: Tensor<2>,
    /// Each proposal level's bins and weights `[R, n_k]`.
    pub proposals: Vec<(Bins, Tensor<2>)>,
    pub fine: Bins,
    /// `[R, field_samples]`.
    pub fine_weights: Tensor<2>,
}

/// Marches `rays` through the samplers and the field. `rng` jitters the samples (training);
/// `anneal` is the proposal weights' exponent for resampling.
pub fn march<G: rand::RngCore + ?Sized>(
    arch: &Architecture,
    cfg: &NerfConfig,
    tensors: &FieldTensors,
    rays: &Rays,
    anneal: f32,
    mut rng: Option<&mut G>,
    device: &Device,
) -> Marched {
    let r = rays.origins.len();
    let positions = |bins: &Bins| {
        let n = bins.n;
        Tensor::<2>::from_data(
            TensorData::new(bins.grid_positions(&rays.origins, &rays.dirs), [r * n, 3]),
            device,
        )
    };
    let mut bins = Bins::uniform(
        r,
        cfg.proposal_samples[0],
        cfg.near,
        cfg.far,
        rng.as_deref_mut(),
    );
    let mut proposals = Vec::with_capacity(arch.num_proposals());
    for k in 0..arch.num_proposals() {
        let n = bins.n;
        let density = tensors
            .proposal_density(arch, k, positions(&bins))
            .reshape([r, n]);
        let w = volume::weights(density, &bins.deltas());
        let w_host = tensor_values(w.clone().detach());
        let next = cfg
            .proposal_samples
            .get(k + 1)
            .copied()
            .unwrap_or(cfg.field_samples);
        let resampled = sampler::pdf_resample(
            &bins,
            &w_host,
            next,
            anneal,
            cfg.histogram_padding,
            cfg.near,
            cfg.far,
            rng.as_deref_mut(),
        );
        proposals.push((std::mem::replace(&mut bins, resampled), w));
    }
    let n = bins.n;
    let mut sh = Vec::with_capacity(r * n * SH_DIM);
    for d in &rays.dirs {
        let e = sh_encoding(*d);
        for _ in 0..n {
            sh.extend_from_slice(&e);
        }
    }
    let sh = Tensor::<2>::from_data(TensorData::new(sh, [r * n, SH_DIM]), device);
    let appearance = match &rays.images {
        Some(images) => {
            let idx: Vec<i64> = images
                .iter()
                .flat_map(|&i| std::iter::repeat_n(i as i64, n))
                .collect();
            tensors.appearance_of(Tensor::<1, Int>::from_data(
                TensorData::new(idx, [r * n]),
                device,
            ))
        }
        None => tensors.mean_appearance(r * n),
    };
    let (density, rgb) = tensors.field(arch, positions(&bins), sh, appearance);
    let fine_weights = volume::weights(density.reshape([r, n]), &bins.deltas());
    let color = volume::composite(fine_weights.clone(), rgb);
    Marched {
        rgb: color,
        proposals,
        fine: bins,
        fine_weights,
    }
}

/// Checks that `camera` is one the NeRF's rays can use.
pub fn check_camera(camera: &Camera, view: &str) -> Result<(), NerfError> {
    if camera.is_pinhole() {
        Ok(())
    } else {
        Err(NerfError::CameraModel {
            view: view.to_string(),
            model: camera.model.colmap_name().to_string(),
        })
    }
}

/// Renders `model` for `camera` at `pose` (world coordinates), `render_chunk` rays at a time,
/// without jitter, with the mean appearance code.
pub fn render_image(
    model: &NerfModel,
    camera: &Camera,
    pose: &Pose,
    device: &Device,
) -> Result<RgbImage, NerfError> {
    Ok(render_frame(model, camera, pose, device, false)?.0)
}

/// [`render_image`], and with `depth` the depth map from the same samples (see the module
/// header).
pub fn render_frame(
    model: &NerfModel,
    camera: &Camera,
    pose: &Pose,
    device: &Device,
    depth: bool,
) -> Result<(RgbImage, Option<DepthMap>), NerfError> {
    check_camera(camera, "render")?;
    crate::compute::check_device(device)?;
    let cfg = &model.config;
    let tensors = FieldTensors::new(&model.arch, &model.params, device, |_| false);
    let anneal = sampler::anneal(model.steps, cfg.anneal_slope, cfg.anneal_steps);
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = Vec::with_capacity(w * h * 3);
    let (mut weighted_z, mut weight) = (Vec::new(), Vec::new());
    let pixels: Vec<(usize, usize)> = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).collect();
    for chunk in pixels.chunks(cfg.render_chunk) {
        let mut rays = Rays::default();
        for &(x, y) in chunk {
            let (o, d) = model.norm.ray(camera, pose, x as f64 + 0.5, y as f64 + 0.5);
            rays.origins.push(o);
            rays.dirs.push(d);
        }
        let m = march::<rand_pcg::Pcg64>(&model.arch, cfg, &tensors, &rays, anneal, None, device);
        out.extend(tensor_values(m.rgb).into_iter().map(|v| v.clamp(0.0, 1.0)));
        if depth {
            let fine_weights = tensor_values(m.fine_weights);
            let expected = volume::expected_distance(&fine_weights, &m.fine);
            for (&(x, y), (t, acc)) in chunk.iter().zip(expected) {
                // Normalised distance → scene units → along the optical axis (the pixel's
                // direction in camera space has z = 1).
                let along = camera
                    .unproject_pinhole(x as f64 + 0.5, y as f64 + 0.5)
                    .norm();
                let z = t as f64 / model.norm.scale / along;
                weighted_z.push(z as f32 * acc);
                weight.push(acc);
            }
        }
    }
    let rgb = RgbImage::from_raw(w as u32, h as u32, out)
        .unwrap_or_else(|| RgbImage::new(w as u32, h as u32));
    let depth = depth.then(|| DepthMap::from_weighted(w as u32, h as u32, &weighted_z, &weight));
    Ok((rgb, depth))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::nerf::model::tests::tiny_model;

    /// A field of one density everywhere: with every hash table zero, the MLPs (no biases) see
    /// zeros, so the field's density is trunc_exp(−1) and the proposals' trunc_exp(0) at every
    /// point, whatever the ray.
    fn uniform_fog(scale: f64) -> NerfModel {
        let mut model = tiny_model();
        for (spec, p) in model.arch.specs.iter().zip(model.params.iter_mut()) {
            if spec.name.ends_with("grid") {
                p.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        model.norm.scale = scale;
        model
    }

    #[test]
    fn depth_is_the_expected_ray_distance_in_scene_units_along_the_optical_axis() {
        let camera = Camera::pinhole(1, 12, 8, 6.0, 6.0, 6.0, 4.0);
        let pose = Pose::identity();
        let device = Device::flex();
        let render = |scale| {
            let (rgb, depth) =
                render_frame(&uniform_fog(scale), &camera, &pose, &device, true).unwrap();
            assert_eq!(rgb.dimensions(), (12, 8));
            depth.unwrap()
        };
        let d = render(0.25);
        assert!(d.depth.iter().all(Option::is_some), "fog everywhere");
        // Every ray meets the same fog at the same distance t, so z · |(x, y, 1)| = t / scale
        // is one number for every pixel: the corner is nearer in z than the centre.
        let ray_distance = |x: u32, y: u32| {
            let along = camera
                .unproject_pinhole(x as f64 + 0.5, y as f64 + 0.5)
                .norm();
            d.get(x, y).unwrap() as f64 * along
        };
        let centre = ray_distance(6, 4);
        for (x, y) in [(0, 0), (11, 7), (3, 5)] {
            let r = ray_distance(x, y);
            assert!((r - centre).abs() < 1e-4 * centre, "{r} vs {centre}");
        }
        assert!(d.get(0, 0).unwrap() < d.get(6, 4).unwrap());
        // In normalised units the fog's expected distance lies between near and far.
        let t = centre * 0.25;
        let cfg = &tiny_model().config;
        assert!(t > cfg.near as f64 && t < cfg.far as f64, "t = {t}");
        // Twice the normalisation scale, half the depth in scene units.
        let half = render(0.5);
        for (a, b) in d.depth.iter().zip(&half.depth) {
            let (a, b) = (a.unwrap(), b.unwrap());
            assert!((a - 2.0 * b).abs() < 1e-4 * a, "{a} vs 2 × {b}");
        }
    }
}
