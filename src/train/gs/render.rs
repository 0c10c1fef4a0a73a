//! Rendering a trained splat model for a scene camera, on the CPU rasteriser or, built with
//! `--features gpu`, on the GPU kernels the trainer uses (`homer render`, the test views after
//! `homer train`, the demo's camera path). [`SplatRenderer`] uploads the splats once and renders
//! every frame from the device copy, so a path of many frames pays the upload once. Depth maps
//! (`field::gs::depth`) render through the same op, from the device copy or, on the CPU, from a
//! flex copy made at the first depth frame.

use std::cell::OnceCell;

use crate::field::gs::depth;
use crate::field::gs::raster::{self, RasterError, RenderCamera};
use crate::field::gs::splats::Splats;
use crate::field::gs::tensors::SplatTensors;
use crate::image::RgbImage;
use crate::image::depth::DepthMap;
use crate::scene::{Camera, Pose};

/// Renders `splats` as an image for a scene camera, on the CPU.
pub fn render_image(
    splats: &Splats,
    sh_degree: u32,
    camera: &Camera,
    cam_to_world: &Pose,
    background: [f32; 3],
) -> Result<RgbImage, RasterError> {
    let rc = RenderCamera::new(camera, cam_to_world)?;
    let out = raster::render(splats, &rc, sh_degree, background);
    Ok(to_rgb_image(&out.image, rc.width, rc.height))
}

fn to_rgb_image(data: &[f32], w: usize, h: usize) -> RgbImage {
    let clamped: Vec<f32> = data.iter().map(|v| v.clamp(0.0, 1.0)).collect();
    RgbImage::from_raw(w as u32, h as u32, clamped)
        .unwrap_or_else(|| RgbImage::new(w as u32, h as u32))
}

/// A splat model ready to render many frames on one device.
pub struct SplatRenderer<'a> {
    splats: &'a Splats,
    sh_degree: u32,
    /// The device copy when `device` was a GPU.
    #[cfg(feature = "gpu")]
    on_gpu: Option<SplatTensors>,
    /// The flex copy depth frames render from when there is no device copy.
    on_cpu: OnceCell<SplatTensors>,
}

impl<'a> SplatRenderer<'a> {
    /// Renders on `device`: the GPU kernels when it is burn's Cube (wgpu) device, else the CPU
    /// rasteriser.
    pub fn new(splats: &'a Splats, sh_degree: u32, device: &burn::tensor::Device) -> Self {
        #[cfg(feature = "gpu")]
        let on_gpu = crate::compute::tensors::is_cube(device)
            .then(|| SplatTensors::from_splats(splats, device, false).ok())
            .flatten();
        #[cfg(not(feature = "gpu"))]
        let _ = device;
        Self {
            splats,
            sh_degree,
            #[cfg(feature = "gpu")]
            on_gpu,
            on_cpu: OnceCell::new(),
        }
    }

    /// Whether frames render on the GPU.
    pub fn on_gpu(&self) -> bool {
        #[cfg(feature = "gpu")]
        return self.on_gpu.is_some();
        #[cfg(not(feature = "gpu"))]
        false
    }

    pub fn render(
        &self,
        camera: &Camera,
        cam_to_world: &Pose,
        background: [f32; 3],
    ) -> Result<RgbImage, RasterError> {
        #[cfg(feature = "gpu")]
        if let Some(tensors) = &self.on_gpu {
            let rc = RenderCamera::new(camera, cam_to_world)?;
            let (w, h) = (rc.width, rc.height);
            let image = tensors.render(&crate::field::gs::tensors::RasterSettings {
                camera: rc,
                sh_degree: self.sh_degree,
                background,
            });
            return Ok(to_rgb_image(&crate::compute::tensor_values(image), w, h));
        }
        render_image(
            self.splats,
            self.sh_degree,
            camera,
            cam_to_world,
            background,
        )
    }

    /// The alpha-weighted depth map for a scene camera, on the device the frames render on.
    pub fn render_depth(
        &self,
        camera: &Camera,
        cam_to_world: &Pose,
    ) -> Result<DepthMap, RasterError> {
        let rc = RenderCamera::new(camera, cam_to_world)?;
        #[cfg(feature = "gpu")]
        if let Some(tensors) = &self.on_gpu {
            return Ok(depth::render_depth(tensors, &rc));
        }
        let tensors = self.on_cpu.get_or_init(|| {
            SplatTensors::from_splats(self.splats, &burn::tensor::Device::flex(), false)
                .expect("flex has the splat kernels")
        });
        Ok(depth::render_depth(tensors, &rc))
    }
}

#[cfg(all(test, feature = "gpu"))]
mod tests {
    use super::*;
    use crate::field::gs::splats;
    use nalgebra::{Point3, Vector3};
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_gpu_renders_what_the_cpu_renders() {
        let Ok(gpu) = crate::compute::select(crate::compute::DeviceRequest::Gpu) else {
            eprintln!("no Vulkan adapter (not even lavapipe): skipped");
            return;
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let points: Vec<[f32; 3]> = (0..1500)
            .map(|_| {
                [
                    rng.random_range(-1.2..1.2),
                    rng.random_range(-0.8..0.8),
                    rng.random_range(-0.5..0.5),
                ]
            })
            .collect();
        let colors: Vec<[f32; 3]> = (0..1500)
            .map(|i| [(i % 7) as f32 / 7.0, 0.5, (i % 3) as f32 / 3.0])
            .collect();
        let model = splats::from_points(&points, &colors, 0.6, &mut rng);
        let camera = Camera::pinhole(1, 70, 45, 60.0, 60.0, 35.0, 22.5);
        let pose = Pose::look_at(
            Point3::new(0.3, -0.2, -3.0),
            Point3::origin(),
            Vector3::new(0.0, -1.0, 0.0),
        );
        let cpu = SplatRenderer::new(&model, 0, &crate::compute::ComputeDevice::cpu().device);
        let on_gpu = SplatRenderer::new(&model, 0, &gpu.device);
        assert!(!cpu.on_gpu() && on_gpu.on_gpu());
        let a = cpu.render(&camera, &pose, [0.1, 0.2, 0.3]).unwrap();
        let b = on_gpu.render(&camera, &pose, [0.1, 0.2, 0.3]).unwrap();
        let largest = a
            .as_raw()
            .iter()
            .zip(b.as_raw())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        let covered = a
            .as_raw()
            .chunks(3)
            .filter(|p| p != &[0.1, 0.2, 0.3])
            .count();
        assert!(covered > 2000, "{covered} pixels show splats");
        assert!(largest < 1e-5, "largest difference {largest}");
        // Depth renders through the same kernels on both devices.
        let (da, db) = (
            cpu.render_depth(&camera, &pose).unwrap(),
            on_gpu.render_depth(&camera, &pose).unwrap(),
        );
        let mut both = 0;
        for (a, b) in da.depth.iter().zip(&db.depth) {
            if let (Some(a), Some(b)) = (a, b) {
                both += 1;
                assert!(
                    (a - b).abs() < 1e-4 * a,
                    "depth {a} on the CPU, {b} on the GPU"
                );
            }
        }
        let surfaces = da.depth.iter().flatten().count();
        assert!(surfaces > 1500, "{surfaces} pixels with a surface");
        // Pixels right at the opacity threshold may fall either side of it.
        assert!(both + 5 >= surfaces, "{both} of {surfaces} agree");
    }
}
