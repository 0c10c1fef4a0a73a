//! LoFTR through ONNX Runtime: an optional dense matcher from a user-supplied export.
//!
//! Expected export: inputs `image0`, `image1` f32 [1,1,480,640] — grayscale in [0, 1] (ITU-R 601
//! luma), each image resized to 640×480 (aspect not kept, as the usual LoFTR export scripts do);
//! outputs `keypoints0` [N,2], `keypoints1` [N,2] (x, y in the 640×480 frame) and `confidence` [N].
//! Matches below `threshold` (LoFTR's coarse threshold, 0.2 by default) are dropped and the
//! keypoints are scaled back to each image's own pixels.

use std::path::PathBuf;

use ort::value::Tensor;
use serde::{Deserialize, Serialize};

use crate::image::RgbImage;
use crate::models::matcher::{Match, Matcher, MatcherError};
use crate::models::onnx::{OnnxError, OnnxModel, SessionOptions};

const W: usize = 640;
const H: usize = 480;

/// Config `homm.loftr`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoftrConfig {
    pub model: PathBuf,
    /// Minimum confidence of a kept match.
    pub threshold: f32,
}

impl Default for LoftrConfig {
    fn default() -> Self {
        Self {
            model: PathBuf::new(),
            threshold: 0.2,
        }
    }
}

pub struct LoftrMatcher {
    model: OnnxModel,
    threshold: f32,
}

impl LoftrMatcher {
    pub fn open(config: &LoftrConfig, options: &SessionOptions) -> Result<Self, OnnxError> {
        let model = OnnxModel::open(&config.model, options)?;
        model.expect_signature(
            &["image0", "image1"],
            &["keypoints0", "keypoints1", "confidence"],
        )?;
        Ok(Self {
            model,
            threshold: config.threshold,
        })
    }
}

/// Grayscale at 640×480, bilinear.
fn gray_input(img: &RgbImage) -> Vec<f32> {
    let (w, h) = img.dimensions();
    let (sx, sy) = (w as f32 / W as f32, h as f32 / H as f32);
    let mut out = Vec::with_capacity(W * H);
    for y in 0..H {
        let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, h as f32 - 1.0);
        let (y0, ty) = (fy.floor() as u32, fy.fract());
        let y1 = (y0 + 1).min(h - 1);
        for x in 0..W {
            let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, w as f32 - 1.0);
            let (x0, tx) = (fx.floor() as u32, fx.fract());
            let x1 = (x0 + 1).min(w - 1);
            let luma = |xx, yy| {
                let p = img.get_pixel(xx, yy).0;
                0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]
            };
            let top = luma(x0, y0) * (1.0 - tx) + luma(x1, y0) * tx;
            let bottom = luma(x0, y1) * (1.0 - tx) + luma(x1, y1) * tx;
            out.push(top * (1.0 - ty) + bottom * ty);
        }
    }
    out
}

impl Matcher for LoftrMatcher {
    fn name(&self) -> &str {
        "loftr-onnx"
    }

    fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError> {
        for img in [a, b] {
            if img.width() < 8 || img.height() < 8 {
                return Err(MatcherError::ImageTooSmall {
                    width: img.width(),
                    height: img.height(),
                    min: 8,
                });
            }
        }
        let fail = |e: &dyn std::fmt::Display| {
            MatcherError::Inference(format!("{}: {e}", self.model.path.display()))
        };
        let t0 = Tensor::from_array(([1usize, 1, H, W], gray_input(a))).map_err(|e| fail(&e))?;
        let t1 = Tensor::from_array(([1usize, 1, H, W], gray_input(b))).map_err(|e| fail(&e))?;
        let mut session = self.model.session.lock().unwrap_or_else(|e| e.into_inner());
        let out = session
            .run(ort::inputs!["image0" => t0, "image1" => t1])
            .map_err(|e| fail(&e))?;
        let get = |name: &str| {
            out[name]
                .try_extract_tensor::<f32>()
                .map(|(s, d)| (s.to_vec(), d.to_vec()))
                .map_err(|e| fail(&format!("output `{name}`: {e}")))
        };
        let (s0, k0) = get("keypoints0")?;
        let (s1, k1) = get("keypoints1")?;
        let (_, conf) = get("confidence")?;
        let n = conf.len();
        if k0.len() != 2 * n || k1.len() != 2 * n {
            return Err(fail(&format!(
                "keypoints0 {s0:?} / keypoints1 {s1:?} do not hold {n} points (confidence has {n})"
            )));
        }
        let scale = |img: &RgbImage| {
            (
                img.width() as f32 / W as f32,
                img.height() as f32 / H as f32,
            )
        };
        let ((ax, ay), (bx, by)) = (scale(a), scale(b));
        Ok((0..n)
            .filter(|&i| conf[i] >= self.threshold)
            .map(|i| Match {
                a: [k0[2 * i] * ax, k0[2 * i + 1] * ay],
                b: [k1[2 * i] * bx, k1[2 * i + 1] * by],
                score: conf[i],
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::onnx_testing;

    #[test]
    fn test_export_matches_are_thresholded_and_rescaled() {
        if !crate::models::onnx::runtime_available() {
            eprintln!("skipped: no ONNX Runtime library (scripts/fetch_onnxruntime.sh)");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let model =
            onnx_testing::write_model(dir.path(), "loftr.onnx", &onnx_testing::loftr()).unwrap();
        let m = LoftrMatcher::open(
            &LoftrConfig {
                model,
                threshold: 0.2,
            },
            &SessionOptions::default(),
        )
        .unwrap();
        // Two different sizes: each image's keypoints are scaled by its own factor.
        let a = RgbImage::from_pixel(320, 240, image::Rgb([0.2, 0.4, 0.6]));
        let b = RgbImage::from_pixel(1280, 960, image::Rgb([0.2, 0.4, 0.6]));
        let matches = m.match_pair(&a, &b).unwrap();
        let kept: Vec<_> = onnx_testing::LOFTR_TEST_POINTS
            .iter()
            .filter(|p| p.1 >= 0.2)
            .collect();
        assert_eq!(matches.len(), kept.len());
        for (got, (p, c)) in matches.iter().zip(kept) {
            assert!((got.a[0] - p[0] * 0.5).abs() < 1e-3 && (got.a[1] - p[1] * 0.5).abs() < 1e-3);
            let s = onnx_testing::LOFTR_TEST_SHIFT;
            assert!(
                (got.b[0] - (p[0] + s[0]) * 2.0).abs() < 1e-3
                    && (got.b[1] - (p[1] + s[1]) * 2.0).abs() < 1e-3
            );
            assert_eq!(got.score, *c);
        }
    }

    #[test]
    fn gray_input_is_luma_at_640x480() {
        let img = RgbImage::from_pixel(100, 50, image::Rgb([1.0, 0.0, 0.0]));
        let g = gray_input(&img);
        assert_eq!(g.len(), W * H);
        assert!(g.iter().all(|v| (v - 0.299).abs() < 1e-6));
    }
}
