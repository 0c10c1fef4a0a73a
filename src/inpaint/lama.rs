//! LaMa (Suvorov et al. 2022) through ONNX Runtime, from an export the user supplies.
//!
//! The common export (e.g. the "LaMa-ONNX" conversion of big-lama) has a fixed signature:
//! inputs `image` f32 [1, 3, 512, 512], RGB in [0, 1], and `mask` f32 [1, 1, 512, 512], 1 = fill;
//! output `output` f32 [1, 3, 512, 512]. Some exports return 0..255 instead of 0..1, so the
//! range is detected per call (a maximum above 2 means 0..255). Inputs are found by name
//! (`image`, `mask`) and otherwise by position; the size is read from the model when it is
//! static and from `lama_size` otherwise.
//!
//! Pre-processing: a square crop around the mask's bounding box with as much context again on
//! each side (LaMa works best when the hole is a fraction of its input), clamped to the image and
//! padded to a square by repeating the edge; resized to the model size (bilinear for the image,
//! "any covered pixel" for the mask so no hole pixel is lost); masked pixels zeroed so no export
//! can see the object. Post-processing: resized back and pasted only inside the mask through
//! [`seamless_paste`](super::blend::seamless_paste), which absorbs the small colour drift
//! LaMa's output has relative to its input.

use std::path::Path;

use ::image::imageops::{FilterType, resize};

use super::blend::seamless_paste;
use super::{InpaintError, Inpainter, check_sizes};
use crate::image::{Mask, RgbImage};
use crate::models::onnx::{OnnxModel, SessionOptions};

/// The crop of the image the network sees, in image pixels, and the square it is padded to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LamaCrop {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    /// Side of the padded square (≥ width, height).
    pub side: u32,
}

impl LamaCrop {
    /// The crop for a mask with bounding box `bbox` in a `iw × ih` image.
    pub fn around(bbox: crate::image::BoundingBox, iw: u32, ih: u32) -> LamaCrop {
        let extent = bbox.width().max(bbox.height());
        let side = (2 * extent).max(64).min(iw.max(ih));
        let (width, height) = (side.min(iw), side.min(ih));
        let centre = |lo: u32, hi: u32| (lo + hi).div_ceil(2);
        let start = |c: u32, len: u32, total: u32| c.saturating_sub(len / 2).min(total - len);
        LamaCrop {
            x0: start(centre(bbox.x0, bbox.x1), width, iw),
            y0: start(centre(bbox.y0, bbox.y1), height, ih),
            width,
            height,
            side,
        }
    }
}

/// Packs the crop as the network's two inputs, CHW planes of `size × size`: the image (masked
/// pixels zeroed) and the mask (1 = fill).
pub fn pack_inputs(
    image: &RgbImage,
    mask: &Mask,
    crop: LamaCrop,
    size: u32,
) -> (Vec<f32>, Vec<f32>) {
    let square = RgbImage::from_fn(crop.side, crop.side, |x, y| {
        let gx = crop.x0 + x.min(crop.width - 1);
        let gy = crop.y0 + y.min(crop.height - 1);
        *image.get_pixel(gx, gy)
    });
    let resized = resize(&square, size, size, FilterType::Triangle);
    let n = (size * size) as usize;
    let mut mask_plane = vec![0.0f32; n];
    let scale = crop.side as f64 / size as f64;
    for y in 0..size {
        let (ya, yb) = span(y, scale, crop.height);
        for x in 0..size {
            let (xa, xb) = span(x, scale, crop.width);
            let covered = (ya..yb).any(|sy| {
                (xa..xb).any(|sx| mask.get((crop.x0 + sx) as i64, (crop.y0 + sy) as i64))
            });
            if covered {
                mask_plane[(y * size + x) as usize] = 1.0;
            }
        }
    }
    let mut image_plane = vec![0.0f32; 3 * n];
    for (i, p) in resized.pixels().enumerate() {
        let keep = 1.0 - mask_plane[i];
        for c in 0..3 {
            image_plane[c * n + i] = p[c].clamp(0.0, 1.0) * keep;
        }
    }
    (image_plane, mask_plane)
}

/// The crop pixels (clamped to the unpadded part) that model pixel `i` covers along one axis.
fn span(i: u32, scale: f64, limit: u32) -> (u32, u32) {
    let a = ((i as f64 * scale).floor() as u32).min(limit.saturating_sub(1));
    let b = (((i + 1) as f64 * scale).ceil() as u32).clamp(a + 1, limit.max(a + 1));
    (a, b.min(limit).max(a + 1))
}

/// Turns the network's CHW output back into a full-size fill image (defined inside the crop)
/// and pastes it into `image` inside `mask`.
pub fn unpack_output(
    image: &RgbImage,
    mask: &Mask,
    crop: LamaCrop,
    size: u32,
    output: &[f32],
    ring_px: u32,
) -> Result<RgbImage, InpaintError> {
    let n = (size * size) as usize;
    if output.len() != 3 * n {
        return Err(InpaintError::Model(format!(
            "output has {} values, expected 3×{size}×{size}",
            output.len()
        )));
    }
    let max = output.iter().copied().fold(f32::MIN, f32::max);
    let gain = if max > 2.0 { 1.0 / 255.0 } else { 1.0 };
    let net = RgbImage::from_fn(size, size, |x, y| {
        let i = (y * size + x) as usize;
        ::image::Rgb([0, 1, 2].map(|c| (output[c * n + i] * gain).clamp(0.0, 1.0)))
    });
    let square = resize(&net, crop.side, crop.side, FilterType::Triangle);
    let mut fill = image.clone();
    let mut inside = Mask::new(image.width(), image.height());
    for y in 0..crop.height {
        for x in 0..crop.width {
            fill.put_pixel(crop.x0 + x, crop.y0 + y, *square.get_pixel(x, y));
            inside.set(crop.x0 + x, crop.y0 + y, true);
        }
    }
    let region = mask.intersection(&inside);
    let ring_ok = inside.difference(mask);
    let out = seamless_paste(image, &fill, &region, &ring_ok, ring_px);
    // A mask reaching outside the crop cannot happen (the crop contains the bounding box), but
    // should it, those pixels keep the input rather than stay unfilled silently.
    if region.count() != mask.count() {
        return Err(InpaintError::Input(
            "mask extends beyond the LaMa crop".to_string(),
        ));
    }
    Ok(out)
}

/// LaMa behind the [`Inpainter`] trait.
pub struct LamaInpainter {
    model: OnnxModel,
    image_input: String,
    mask_input: String,
    size: u32,
    ring_px: u32,
}

impl LamaInpainter {
    /// Opens the export at `path`. `fallback_size` is used when the model's spatial size is
    /// dynamic.
    pub fn load(
        path: &Path,
        options: &SessionOptions,
        fallback_size: u32,
        ring_px: u32,
    ) -> Result<Self, InpaintError> {
        let model =
            OnnxModel::open(path, options).map_err(|e| InpaintError::Model(e.to_string()))?;
        let (names, static_size, outputs) = {
            let session = model.session.lock().unwrap_or_else(|e| e.into_inner());
            let inputs = session.inputs();
            let names: Vec<String> = inputs.iter().map(|i| i.name().to_string()).collect();
            let size = |i: usize| {
                inputs
                    .get(i)
                    .and_then(|o| o.dtype().tensor_shape())
                    .and_then(|s| {
                        let dims: &[i64] = s;
                        (dims.len() == 4 && dims[2] > 0 && dims[2] == dims[3])
                            .then_some(dims[2] as u32)
                    })
            };
            let image_index = names.iter().position(|n| n == "image").unwrap_or(0);
            (names, size(image_index), session.outputs().len())
        };
        if names.len() != 2 || outputs == 0 {
            return Err(InpaintError::Model(format!(
                "{}: a LaMa export takes 2 inputs (image, mask) and returns an output; this one takes {names:?} and returns {outputs}",
                path.display()
            )));
        }
        let by_name = |want: &str| names.iter().position(|n| n == want);
        let (image_index, mask_index) = match (by_name("image"), by_name("mask")) {
            (Some(i), Some(m)) => (i, m),
            _ => {
                tracing::warn!(
                    ?names,
                    "LaMa inputs not named image/mask; taking them in that order"
                );
                (0, 1)
            }
        };
        Ok(Self {
            image_input: names[image_index].clone(),
            mask_input: names[mask_index].clone(),
            model,
            size: static_size.unwrap_or(fallback_size),
            ring_px,
        })
    }

    /// The square side the network runs at.
    pub fn model_size(&self) -> u32 {
        self.size
    }
}

impl Inpainter for LamaInpainter {
    fn name(&self) -> &str {
        "lama"
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        check_sizes(image, mask)?;
        let Some(bbox) = mask.bounding_box() else {
            return Ok(image.clone());
        };
        let crop = LamaCrop::around(bbox, image.width(), image.height());
        let s = self.size as usize;
        let (image_plane, mask_plane) = pack_inputs(image, mask, crop, self.size);
        let model_error = |e: ort::Error| InpaintError::Model(self.model.run_error(e).to_string());
        let image_tensor = ort::value::Tensor::from_array(([1usize, 3, s, s], image_plane))
            .map_err(model_error)?;
        let mask_tensor =
            ort::value::Tensor::from_array(([1usize, 1, s, s], mask_plane)).map_err(model_error)?;
        let mut session = self.model.session.lock().unwrap_or_else(|e| e.into_inner());
        let outputs = session
            .run(ort::inputs![
                self.image_input.as_str() => image_tensor,
                self.mask_input.as_str() => mask_tensor,
            ])
            .map_err(model_error)?;
        let (_, data) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(model_error)?;
        unpack_output(image, mask, crop, self.size, data, self.ring_px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::BoundingBox;

    #[test]
    fn crop_contains_the_mask_and_stays_inside_the_image() {
        for (bbox, iw, ih) in [
            (
                BoundingBox {
                    x0: 0,
                    y0: 0,
                    x1: 10,
                    y1: 10,
                },
                100,
                80,
            ),
            (
                BoundingBox {
                    x0: 90,
                    y0: 70,
                    x1: 99,
                    y1: 79,
                },
                100,
                80,
            ),
            (
                BoundingBox {
                    x0: 100,
                    y0: 50,
                    x1: 900,
                    y1: 500,
                },
                1008,
                567,
            ),
        ] {
            let c = LamaCrop::around(bbox, iw, ih);
            assert!(
                c.x0 <= bbox.x0 && c.x0 + c.width > bbox.x1,
                "{c:?} vs {bbox:?}"
            );
            assert!(
                c.y0 <= bbox.y0 && c.y0 + c.height > bbox.y1,
                "{c:?} vs {bbox:?}"
            );
            assert!(c.x0 + c.width <= iw && c.y0 + c.height <= ih);
            assert!(c.side >= c.width && c.side >= c.height);
        }
    }

    /// A "network" that returns its input image unmasked (so its output is the true picture,
    /// resampled twice) must give the picture back inside the hole: this checks crop placement,
    /// resizing, CHW channel order, 0..255 detection and paste-back together.
    #[test]
    fn pack_then_unpack_round_trips() {
        let (w, h) = (120, 90);
        let image = RgbImage::from_fn(w, h, |x, y| {
            ::image::Rgb([x as f32 / w as f32, y as f32 / h as f32, 0.25])
        });
        let mask = Mask::from_fn(w, h, |x, y| (40..70).contains(&x) && (30..50).contains(&y));
        let crop = LamaCrop::around(mask.bounding_box().unwrap(), w, h);
        let (img_plane, mask_plane) = pack_inputs(&image, &mask, crop, 64);
        assert_eq!(img_plane.len(), 3 * 64 * 64);
        let holes = mask_plane.iter().filter(|&&v| v == 1.0).count();
        assert!(holes > 0 && holes < 64 * 64);
        for (i, &m) in mask_plane.iter().enumerate() {
            if m == 1.0 {
                assert_eq!(img_plane[i], 0.0, "masked pixels reach the network zeroed");
            }
        }
        let (truth_plane, _) = pack_inputs(&image, &Mask::new(w, h), crop, 64);
        let output: Vec<f32> = truth_plane.iter().map(|v| v * 255.0).collect();
        let out = unpack_output(&image, &mask, crop, 64, &output, 3).unwrap();
        for (x, y, p) in out.enumerate_pixels() {
            let q = image.get_pixel(x, y);
            if !mask.get(x as i64, y as i64) {
                assert_eq!(p, q);
            } else {
                for c in 0..3 {
                    assert!((p[c] - q[c]).abs() < 0.02, "({x},{y}) {p:?} vs {q:?}");
                }
            }
        }
    }

    /// A tiny ONNX model with the export's signature (static 64×64) whose output is
    /// `255 · (image + 0.5 · mask)`: 0..255 range, the masked input zeroed, so inside the hole
    /// the fill must come out mid-grey and outside it nothing may change. Runs the real loading,
    /// input naming, size detection, pre- and post-processing.
    #[test]
    fn runs_a_tiny_export_end_to_end() {
        use crate::models::onnx_testing::{ElemType, GraphBuilder, write_model};
        if !crate::models::onnx::runtime_available() {
            eprintln!("skipped: no ONNX Runtime library (scripts/fetch_onnxruntime.sh)");
            return;
        }
        let mut g = GraphBuilder::new();
        g.input("image", ElemType::Float, &[1, 3, 64, 64]);
        g.input("mask", ElemType::Float, &[1, 1, 64, 64]);
        let half = g.constant_f32(&[1], &[0.5]);
        let full = g.constant_f32(&[1], &[255.0]);
        let grey = g.node("Mul", &["mask", &half], None, &[]);
        let sum = g.node("Add", &["image", &grey], None, &[]);
        g.node("Mul", &[&sum, &full], Some("output"), &[]);
        g.output("output", ElemType::Float, &[1, 3, 64, 64]);
        let dir = tempfile::tempdir().unwrap();
        let path = write_model(dir.path(), "lama_tiny.onnx", &g.build()).unwrap();
        let lama = LamaInpainter::load(&path, &SessionOptions::default(), 512, 3).unwrap();
        assert_eq!(lama.model_size(), 64, "static size read from the model");

        let (w, h) = (100, 70);
        let image = RgbImage::from_fn(w, h, |x, y| {
            ::image::Rgb([
                0.5 + 0.1 * ((x as f32) * 0.3).sin(),
                0.5,
                0.5 + 0.002 * y as f32,
            ])
        });
        let mask = Mask::from_fn(w, h, |x, y| (30..60).contains(&x) && (20..45).contains(&y));
        let out = lama.inpaint(&image, &mask).unwrap();
        for (x, y, p) in out.enumerate_pixels() {
            let q = image.get_pixel(x, y);
            if !mask.get(x as i64, y as i64) {
                assert_eq!(p, q);
            } else {
                assert!((p[1] - 0.5).abs() < 0.05, "({x},{y}) {p:?}");
            }
        }
    }

    #[test]
    fn wrong_output_length_is_an_error() {
        let image = RgbImage::new(20, 20);
        let mask = Mask::from_fn(20, 20, |x, _| x < 5);
        let crop = LamaCrop::around(mask.bounding_box().unwrap(), 20, 20);
        assert!(unpack_output(&image, &mask, crop, 16, &[0.0; 10], 2).is_err());
    }
}
