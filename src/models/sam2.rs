//! SAM2 through ONNX Runtime: a user-supplied export of the image encoder and prompt decoder.
//!
//! Expected export (the common SAM2 ONNX convention):
//!
//! * encoder: input `image` f32 [1,3,1024,1024] — the RGB image resized so its longest side is
//!   1024 (aspect kept), normalised with ImageNet mean (0.485, 0.456, 0.406) and std (0.229,
//!   0.224, 0.225), zero-padded on the right/bottom; outputs `image_embed` [1,256,64,64],
//!   `high_res_feats_0` [1,32,256,256], `high_res_feats_1` [1,64,128,128].
//! * decoder: inputs the three encoder outputs, `point_coords` f32 [1,N,2] (x, y in the 1024
//!   frame), `point_labels` f32 [1,N] (1 foreground, 0 background, 2/3 box top-left /
//!   bottom-right, −1 padding), `mask_input` f32 [1,1,256,256], `has_mask_input` f32 [1]; outputs
//!   `masks` f32 [1,M,256,256] (logits, in the padded 1024 frame at 1/4 resolution) and
//!   `iou_predictions` f32 [1,M].
//!
//! The mask with the highest predicted IoU is sampled bilinearly back to the original pixels
//! (one resampling from the 256 grid straight to the image, which un-pads and un-resizes at once)
//! and thresholded at 0. The coarse mask is passed as `mask_input` only when asked
//! (`use_coarse_mask`): SAM expects its own logits there, and a binary mask can mislead it.

use std::path::PathBuf;

use ort::value::Tensor;
use serde::{Deserialize, Serialize};

use crate::image::{Mask, RgbImage};
use crate::models::onnx::{OnnxError, OnnxModel, SessionOptions};
use crate::models::segmenter::{
    PreparedImage, SegmentError, SegmentPrompt, Segmenter, check_prompt,
};

const SIDE: usize = 1024;
const LOW: usize = 256;
const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];
const ENCODER_OUTPUTS: [(&str, [usize; 4]); 3] = [
    ("image_embed", [1, 256, 64, 64]),
    ("high_res_feats_0", [1, 32, 256, 256]),
    ("high_res_feats_1", [1, 64, 128, 128]),
];

/// Where the SAM2 export lives and how to run it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sam2Config {
    pub encoder: PathBuf,
    pub decoder: PathBuf,
    /// Pass the coarse mask as `mask_input` (±10 logits).
    pub use_coarse_mask: bool,
}

pub struct Sam2Segmenter {
    encoder: OnnxModel,
    decoder: OnnxModel,
    use_coarse_mask: bool,
}

impl Sam2Segmenter {
    pub fn open(config: &Sam2Config, options: &SessionOptions) -> Result<Self, OnnxError> {
        let encoder = OnnxModel::open(&config.encoder, options)?;
        encoder.expect_signature(&["image"], &ENCODER_OUTPUTS.map(|o| o.0))?;
        let decoder = OnnxModel::open(&config.decoder, options)?;
        decoder.expect_signature(
            &[
                "image_embed",
                "high_res_feats_0",
                "high_res_feats_1",
                "point_coords",
                "point_labels",
                "mask_input",
                "has_mask_input",
            ],
            &["masks", "iou_predictions"],
        )?;
        Ok(Self {
            encoder,
            decoder,
            use_coarse_mask: config.use_coarse_mask,
        })
    }
}

/// Scale from original pixels to the 1024 frame.
fn frame_scale(w: u32, h: u32) -> f32 {
    SIDE as f32 / w.max(h) as f32
}

/// The encoder input: longest side to 1024 (bilinear), ImageNet-normalised, zero-padded.
fn encoder_input(image: &RgbImage) -> Vec<f32> {
    let (w, h) = image.dimensions();
    let s = frame_scale(w, h);
    let (nw, nh) = (
        ((w as f32 * s).round() as usize).min(SIDE),
        ((h as f32 * s).round() as usize).min(SIDE),
    );
    let mut out = vec![0f32; 3 * SIDE * SIDE];
    for y in 0..nh {
        let sy = ((y as f32 + 0.5) / s - 0.5).clamp(0.0, h as f32 - 1.0);
        let (y0, fy) = (sy.floor() as u32, sy.fract());
        let y1 = (y0 + 1).min(h - 1);
        for x in 0..nw {
            let sx = ((x as f32 + 0.5) / s - 0.5).clamp(0.0, w as f32 - 1.0);
            let (x0, fx) = (sx.floor() as u32, sx.fract());
            let x1 = (x0 + 1).min(w - 1);
            let p = |xx, yy| image.get_pixel(xx, yy).0;
            let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
            for ch in 0..3 {
                let v = (a[ch] * (1.0 - fx) + b[ch] * fx) * (1.0 - fy)
                    + (c[ch] * (1.0 - fx) + d[ch] * fx) * fy;
                out[ch * SIDE * SIDE + y * SIDE + x] = (v - MEAN[ch]) / STD[ch];
            }
        }
    }
    out
}

struct Prepared<'a> {
    sam: &'a Sam2Segmenter,
    size: (u32, u32),
    embeddings: Vec<Vec<f32>>,
}

impl Segmenter for Sam2Segmenter {
    fn name(&self) -> &str {
        "sam2-onnx"
    }

    fn prepare<'a>(
        &'a self,
        image: &'a RgbImage,
    ) -> Result<Box<dyn PreparedImage + 'a>, SegmentError> {
        check_prompt(image, &SegmentPrompt::default())?;
        let input = Tensor::from_array(([1usize, 3, SIDE, SIDE], encoder_input(image)))
            .map_err(|e| self.encoder.run_error(e))?;
        let mut session = self
            .encoder
            .session
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let outputs = session
            .run(ort::inputs!["image" => input])
            .map_err(|e| self.encoder.run_error(e))?;
        let mut embeddings = Vec::new();
        for (name, shape) in ENCODER_OUTPUTS {
            let (got, data) = outputs[name]
                .try_extract_tensor::<f32>()
                .map_err(|e| self.encoder.bad_output(name, e.to_string()))?;
            let expected: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
            if **got != *expected {
                return Err(self
                    .encoder
                    .bad_output(
                        name,
                        format!("has shape {:?}, expected {expected:?}", &**got),
                    )
                    .into());
            }
            embeddings.push(data.to_vec());
        }
        Ok(Box::new(Prepared {
            sam: self,
            size: image.dimensions(),
            embeddings,
        }))
    }
}

impl PreparedImage for Prepared<'_> {
    fn segment(&self, prompt: &SegmentPrompt) -> Result<Mask, SegmentError> {
        let (w, h) = self.size;
        if let Some(c) = &prompt.coarse
            && c.dimensions() != self.size
        {
            return Err(SegmentError::CoarseSize {
                got: c.dimensions(),
                expected: self.size,
            });
        }
        if prompt.is_empty() {
            return Ok(Mask::new(w, h));
        }
        let s = frame_scale(w, h);
        let mut coords = Vec::new();
        let mut labels = Vec::new();
        for p in &prompt.positive {
            coords.extend([p[0] * s, p[1] * s]);
            labels.push(1.0f32);
        }
        for p in &prompt.negative {
            coords.extend([p[0] * s, p[1] * s]);
            labels.push(0.0);
        }
        if let Some(b) = prompt.bbox {
            coords.extend([b[0] * s, b[1] * s, b[2] * s, b[3] * s]);
            labels.extend([2.0, 3.0]);
        } else {
            // Without a box the export expects a padding point (SAM's convention).
            coords.extend([0.0, 0.0]);
            labels.push(-1.0);
        }
        let n = labels.len();
        let (mask_input, has_mask) = match (&prompt.coarse, self.sam.use_coarse_mask) {
            (Some(c), true) => (low_res_logits(c, s), 1.0f32),
            _ => (vec![0f32; LOW * LOW], 0.0),
        };
        let dec = &self.sam.decoder;
        let tensor = |shape: &[usize], v: Vec<f32>| {
            Tensor::from_array((shape.to_vec(), v)).map_err(|e| dec.run_error(e))
        };
        let inputs = ort::inputs![
            "image_embed" => tensor(&ENCODER_OUTPUTS[0].1, self.embeddings[0].clone())?,
            "high_res_feats_0" => tensor(&ENCODER_OUTPUTS[1].1, self.embeddings[1].clone())?,
            "high_res_feats_1" => tensor(&ENCODER_OUTPUTS[2].1, self.embeddings[2].clone())?,
            "point_coords" => tensor(&[1, n, 2], coords)?,
            "point_labels" => tensor(&[1, n], labels)?,
            "mask_input" => tensor(&[1, 1, LOW, LOW], mask_input)?,
            "has_mask_input" => tensor(&[1], vec![has_mask])?,
        ];
        let mut session = dec.session.lock().unwrap_or_else(|e| e.into_inner());
        let outputs = session.run(inputs).map_err(|e| dec.run_error(e))?;
        let (mshape, masks) = outputs["masks"]
            .try_extract_tensor::<f32>()
            .map_err(|e| dec.bad_output("masks", e.to_string()))?;
        let (_, ious) = outputs["iou_predictions"]
            .try_extract_tensor::<f32>()
            .map_err(|e| dec.bad_output("iou_predictions", e.to_string()))?;
        if mshape.len() != 4
            || mshape[2] as usize != LOW
            || mshape[3] as usize != LOW
            || mshape[1] < 1
        {
            return Err(dec
                .bad_output(
                    "masks",
                    format!("has shape {:?}, expected [1,M,256,256]", &**mshape),
                )
                .into());
        }
        let m = mshape[1] as usize;
        if ious.len() != m {
            return Err(dec
                .bad_output(
                    "iou_predictions",
                    format!("has {} values for {m} masks", ious.len()),
                )
                .into());
        }
        let best = (0..m)
            .max_by(|&a, &b| ious[a].total_cmp(&ious[b]))
            .unwrap_or(0);
        let logits = &masks[best * LOW * LOW..(best + 1) * LOW * LOW];
        Ok(logits_to_mask(logits, w, h, s))
    }
}

/// Samples the 256×256 logits (padded 1024 frame) at each original pixel centre, bilinearly.
fn logits_to_mask(logits: &[f32], w: u32, h: u32, s: f32) -> Mask {
    let per_cell = (SIDE / LOW) as f32;
    let at = |x: usize, y: usize| logits[y.min(LOW - 1) * LOW + x.min(LOW - 1)];
    Mask::from_fn(w, h, |x, y| {
        let u = ((x as f32 + 0.5) * s / per_cell - 0.5).max(0.0);
        let v = ((y as f32 + 0.5) * s / per_cell - 0.5).max(0.0);
        let (x0, y0) = (u.floor() as usize, v.floor() as usize);
        let (fx, fy) = (u.fract(), v.fract());
        let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
        let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
        top * (1.0 - fy) + bottom * fy > 0.0
    })
}

/// The coarse mask as SAM-style low-resolution logits (nearest sampling, ±10).
fn low_res_logits(mask: &Mask, s: f32) -> Vec<f32> {
    let per_cell = (SIDE / LOW) as f32;
    let mut out = vec![-10f32; LOW * LOW];
    for (i, v) in out.iter_mut().enumerate() {
        let (u, t) = ((i % LOW) as f32 + 0.5, (i / LOW) as f32 + 0.5);
        let (x, y) = ((u * per_cell / s) as i64, (t * per_cell / s) as i64);
        if mask.get(x, y) {
            *v = 10.0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::onnx_testing;

    fn open_test_model(dir: &std::path::Path) -> Option<Sam2Segmenter> {
        if !crate::models::onnx::runtime_available() {
            eprintln!("skipped: no ONNX Runtime library (scripts/fetch_onnxruntime.sh)");
            return None;
        }
        let config = Sam2Config {
            encoder: onnx_testing::write_model(dir, "enc.onnx", &onnx_testing::sam2_encoder())
                .unwrap(),
            decoder: onnx_testing::write_model(dir, "dec.onnx", &onnx_testing::sam2_decoder())
                .unwrap(),
            use_coarse_mask: false,
        };
        Some(Sam2Segmenter::open(&config, &SessionOptions::default()).unwrap())
    }

    #[test]
    fn pre_and_post_processing_round_trip_through_the_test_export() {
        let dir = tempfile::tempdir().unwrap();
        let Some(sam) = open_test_model(dir.path()) else {
            return;
        };
        // Non-square, so a wrong padding side or a wrong scale moves the disk.
        let (w, h) = (320u32, 180u32);
        let img = RgbImage::from_pixel(w, h, image::Rgb([0.5, 0.5, 0.5]));
        let prepared = sam.prepare(&img).unwrap();
        for point in [[60.0f32, 120.0], [250.0, 40.0]] {
            let m = prepared
                .segment(&SegmentPrompt {
                    positive: vec![point],
                    ..Default::default()
                })
                .unwrap();
            // The best-scored mask is the middle radius, which is 96 px in the 1024 frame.
            let r = onnx_testing::SAM2_TEST_RADII[1] / frame_scale(w, h);
            let expected = Mask::from_fn(w, h, |x, y| {
                (x as f32 + 0.5 - point[0]).hypot(y as f32 + 0.5 - point[1]) <= r
            });
            assert!(
                m.iou(&expected) > 0.95,
                "point {point:?}: iou {}",
                m.iou(&expected)
            );
        }
        assert!(
            prepared
                .segment(&SegmentPrompt::default())
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn wrong_export_is_reported_with_the_missing_name() {
        let dir = tempfile::tempdir().unwrap();
        if !crate::models::onnx::runtime_available() {
            return;
        }
        let config = Sam2Config {
            // The decoder in the encoder's place: no `image` input.
            encoder: onnx_testing::write_model(
                dir.path(),
                "dec.onnx",
                &onnx_testing::sam2_decoder(),
            )
            .unwrap(),
            decoder: dir.path().join("dec.onnx"),
            use_coarse_mask: false,
        };
        let err = Sam2Segmenter::open(&config, &SessionOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("`image`"), "{err}");
    }

    #[test]
    fn encoder_input_is_normalised_and_padded() {
        let img = RgbImage::from_pixel(200, 100, image::Rgb([0.485, 0.456, 0.406]));
        let v = encoder_input(&img);
        assert!(v[0].abs() < 1e-5);
        // Rows below 512 are padding.
        assert_eq!(v[600 * SIDE + 10], 0.0);
        let white = RgbImage::from_pixel(200, 100, image::Rgb([1.0, 1.0, 1.0]));
        let v = encoder_input(&white);
        assert!((v[100 * SIDE + 100] - (1.0 - 0.485) / 0.229).abs() < 1e-4);
        assert_eq!(v[100 * SIDE + 100 + 0], v[511 * SIDE + 1023]);
    }
}
