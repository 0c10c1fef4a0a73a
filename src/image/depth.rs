//! Depth maps as rendered (per pixel camera-space z, or none) and the two files homer writes of
//! them: a 16-bit PNG that other tools read as numbers, and a colour-mapped preview for people.
//!
//! **The 16-bit file.** One grey channel, `value = round(z × scale)`, z the depth along the
//! camera's optical axis (camera-space z, not the distance along the ray) in the units of the
//! scene's poses. The default scale, [`DEFAULT_SCALE`] = 1000, is the convention of NYU, ScanNet
//! and Redwood (millimetres when the scene is in metres): resolution a thousandth of a unit, range
//! up to 65.535 units. A fixed scale rather than one fitted per frame, so every file of a run (and
//! of every run) means the same without its sidecar; a capture whose depths exceed the range
//! takes a smaller `--depth-scale` (values beyond it saturate at 65535 and are counted). **0 means
//! no surface**: the pixel's accumulated opacity was below [`MIN_ALPHA`], so a depth there would
//! be that of a faint haze or of nothing. A surface nearer than half a file unit is written as 1,
//! never as 0.
//!
//! **The preview** maps each frame's own near and far, the 2nd and 98th percentiles of its
//! depths (so one stray splat or the sky does not flatten the rest), onto viridis (plotters'
//! table) with near bright yellow and far dark purple; pixels without a surface are black.
//!
//! Why the depth is normalised by the accumulated opacity (Σ wᵢ zᵢ / Σ wᵢ) rather than composited
//! over a far plane: a half-transparent edge then gets the depth of the surface it belongs to,
//! not a depth halfway to the far plane, as gsplat's "ED" mode and nerfstudio's expected depth.

use std::path::Path;

use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use serde::Serialize;

use super::RgbImage;
use super::io::{ImageIoError, save_dynamic};

/// File value per scene unit of depth when nothing else is asked for.
pub const DEFAULT_SCALE: f32 = 1000.0;

/// Pixels whose accumulated opacity is below this have no surface (0 in the file).
pub const MIN_ALPHA: f32 = 0.5;

/// Percentiles of a frame's depths that the preview maps to its two ends.
const PREVIEW_PERCENTILES: (f64, f64) = (0.02, 0.98);

/// A depth map: camera-space z per pixel, row-major; `None` where there is no surface.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub depth: Vec<Option<f32>>,
}

impl DepthMap {
    /// From per-pixel Σ wᵢ zᵢ and Σ wᵢ (the accumulated opacity): their ratio where the opacity
    /// reaches [`MIN_ALPHA`] and the ratio is a positive finite number, else no surface.
    pub fn from_weighted(width: u32, height: u32, weighted_z: &[f32], weight: &[f32]) -> Self {
        let depth = weighted_z
            .iter()
            .zip(weight)
            .map(|(&wz, &w)| {
                let z = wz / w;
                (w >= MIN_ALPHA && z.is_finite() && z > 0.0).then_some(z)
            })
            .collect();
        Self {
            width,
            height,
            depth,
        }
    }

    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        self.depth
            .get((y * self.width + x) as usize)
            .copied()
            .flatten()
    }

    /// The preview's near and far: the 2nd and 98th percentiles of the depths; `None` when the
    /// map has no surface at all.
    pub fn preview_range(&self) -> Option<(f32, f32)> {
        let mut d: Vec<f32> = self.depth.iter().flatten().copied().collect();
        if d.is_empty() {
            return None;
        }
        d.sort_unstable_by(f32::total_cmp);
        let at = |q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
        Some((at(PREVIEW_PERCENTILES.0), at(PREVIEW_PERCENTILES.1)))
    }

    /// The colour-mapped preview (see the module header) and the range it maps.
    pub fn preview(&self) -> (RgbImage, Option<(f32, f32)>) {
        let range = self.preview_range();
        let img = RgbImage::from_fn(self.width, self.height, |x, y| {
            let (Some(z), Some((near, far))) = (self.get(x, y), range) else {
                return ::image::Rgb([0.0; 3]);
            };
            // Near is bright: 1 at `near`, 0 at `far`; a flat frame is all bright.
            let h = if far > near {
                ((far - z) / (far - near)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let c = ViridisRGB.get_color(h);
            ::image::Rgb([c.0, c.1, c.2].map(|v| v as f32 / 255.0))
        });
        (img, range)
    }
}

/// What writing one 16-bit depth file did: how many pixels had a surface and how many were
/// beyond the scale's range (written as 65535).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Depth16Stats {
    pub surface_pixels: usize,
    pub saturated_pixels: usize,
}

/// The file value of depth `z` at `scale` (see the module header) and whether it saturated.
pub fn encode(z: Option<f32>, scale: f32) -> (u16, bool) {
    match z {
        None => (0, false),
        Some(z) => {
            let v = (z * scale).round();
            if v > u16::MAX as f32 {
                (u16::MAX, true)
            } else {
                ((v as u16).max(1), false)
            }
        }
    }
}

/// Saves `map` as a 16-bit grey PNG at `scale`, atomically.
pub fn save_depth16(map: &DepthMap, scale: f32, path: &Path) -> Result<Depth16Stats, ImageIoError> {
    let mut stats = Depth16Stats::default();
    let values: Vec<u16> = map
        .depth
        .iter()
        .map(|&z| {
            let (v, saturated) = encode(z, scale);
            stats.surface_pixels += usize::from(v > 0);
            stats.saturated_pixels += usize::from(saturated);
            v
        })
        .collect();
    let buffer =
        ::image::ImageBuffer::<::image::Luma<u16>, _>::from_raw(map.width, map.height, values)
            .expect("one value per pixel");
    save_dynamic(&::image::DynamicImage::ImageLuma16(buffer), path)?;
    Ok(stats)
}

/// Reads a depth PNG that [`save_depth16`] wrote back at `scale`; anything but a 16-bit grey
/// image is refused by name.
pub fn load_depth16(path: &Path, scale: f32) -> Result<DepthMap, ImageIoError> {
    let img = ::image::ImageReader::open(path)
        .map_err(|e| ImageIoError::Read {
            path: path.to_path_buf(),
            source: e.into(),
        })?
        .decode()
        .map_err(|source| ImageIoError::Read {
            path: path.to_path_buf(),
            source,
        })?;
    let ::image::DynamicImage::ImageLuma16(g) = img else {
        return Err(ImageIoError::NotDepth16 {
            path: path.to_path_buf(),
            found: format!("{:?}", img.color()),
        });
    };
    Ok(DepthMap {
        width: g.width(),
        height: g.height(),
        depth: g
            .as_raw()
            .iter()
            .map(|&v| (v > 0).then(|| v as f32 / scale))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_depth_needs_enough_opacity() {
        let m = DepthMap::from_weighted(3, 1, &[1.8, 0.2, 0.0], &[0.9, 0.4, 0.0]);
        assert!((m.get(0, 0).unwrap() - 2.0).abs() < 1e-6);
        assert_eq!(m.get(1, 0), None, "opacity 0.4 is below the threshold");
        assert_eq!(m.get(2, 0), None, "0/0 is no surface");
    }

    #[test]
    fn sixteen_bit_files_round_trip_at_their_scale() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let m = DepthMap {
            width: 4,
            height: 1,
            depth: vec![Some(1.2346), None, Some(70.0), Some(0.0001)],
        };
        let stats = save_depth16(&m, DEFAULT_SCALE, &p).unwrap();
        assert_eq!(
            stats,
            Depth16Stats {
                surface_pixels: 3,
                saturated_pixels: 1
            }
        );
        let raw = ::image::open(&p).unwrap();
        assert!(matches!(raw, ::image::DynamicImage::ImageLuma16(_)));
        let back = load_depth16(&p, DEFAULT_SCALE).unwrap();
        assert!((back.get(0, 0).unwrap() - 1.235).abs() < 1e-6);
        assert_eq!(back.get(1, 0), None);
        assert!((back.get(2, 0).unwrap() - 65.535).abs() < 1e-4, "saturated");
        assert_eq!(
            back.get(3, 0),
            Some(0.001),
            "a surface is never written as 0"
        );
        // The same map at a scale of 100 keeps 70 units.
        save_depth16(&m, 100.0, &p).unwrap();
        assert!((load_depth16(&p, 100.0).unwrap().get(2, 0).unwrap() - 70.0).abs() < 1e-4);
        // An 8-bit image is not a depth file.
        let rgb = dir.path().join("rgb.png");
        crate::image::save_rgb(&RgbImage::new(2, 2), &rgb).unwrap();
        let err = load_depth16(&rgb, DEFAULT_SCALE).unwrap_err().to_string();
        assert!(err.contains("rgb.png") && err.contains("16-bit"), "{err}");
    }

    #[test]
    fn preview_is_bright_near_dark_far_and_black_without_surface() {
        let depth: Vec<Option<f32>> = (0..100)
            .map(|i| (i < 99).then_some(1.0 + i as f32 / 10.0))
            .collect();
        let m = DepthMap {
            width: 100,
            height: 1,
            depth,
        };
        let (near, far) = m.preview_range().unwrap();
        assert!(
            (near - 1.2).abs() < 1e-5 && (far - 10.6).abs() < 1e-5,
            "{near} {far}"
        );
        let (img, _) = m.preview();
        let lum = |x: u32| img.get_pixel(x, 0).0.iter().sum::<f32>();
        assert!(lum(0) > lum(50) && lum(50) > lum(98), "near is brighter");
        assert_eq!(img.get_pixel(99, 0).0, [0.0; 3], "no surface is black");
        let empty = DepthMap {
            width: 2,
            height: 1,
            depth: vec![None, None],
        };
        assert_eq!(empty.preview_range(), None);
        assert_eq!(empty.preview().0.get_pixel(0, 0).0, [0.0; 3]);
    }
}
