//! Image-quality metrics on `RgbImage`: PSNR and SSIM over the full image, inside a bounding box
//! (the "bbox" protocol), PSNR over a mask's pixels, and mask IoU.
//!
//! SSIM reproduces scikit-image's `structural_similarity(a, b, channel_axis=2, data_range=1,
//! gaussian_weights=True, sigma=1.5, use_sample_covariance=False)` exactly, because published
//! removal numbers are computed with it: an 11-tap Gaussian (σ 1.5, truncated at 3.5σ, normalised
//! as scipy.ndimage builds it), separable filtering with scipy's `reflect` border
//! (`d c b a | a b c d`), population covariances, K1 = 0.01, K2 = 0.03, the map's mean after
//! cropping a 5-pixel border, then the mean over channels. Arithmetic is in f64, as skimage does
//! for images it reads as floats. Reference values come from scripts/make_metric_vectors.py.

use rayon::prelude::*;

use crate::image::{BoundingBox, Mask, RgbImage};

/// Why a metric could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MetricError {
    #[error("images differ in size: {a_w}×{a_h} vs {b_w}×{b_h}")]
    SizeMismatch {
        a_w: u32,
        a_h: u32,
        b_w: u32,
        b_h: u32,
    },
    #[error("image region {width}×{height} is smaller than the {window}×{window} SSIM window")]
    TooSmall {
        width: u32,
        height: u32,
        window: u32,
    },
    #[error("box {x0},{y0}–{x1},{y1} does not lie inside the {width}×{height} image")]
    BoxOutside {
        x0: u32,
        y0: u32,
        x1: u32,
        y1: u32,
        width: u32,
        height: u32,
    },
    #[error("mask is {mask_w}×{mask_h}, image is {width}×{height}")]
    MaskSize {
        mask_w: u32,
        mask_h: u32,
        width: u32,
        height: u32,
    },
    #[error("mask selects no pixel")]
    EmptyMask,
}

const SSIM_SIGMA: f64 = 1.5;
/// skimage's truncation for Gaussian weights: radius int(3.5·1.5 + 0.5) = 5, an 11-tap window.
const SSIM_TRUNCATE: f64 = 3.5;
const SSIM_K1: f64 = 0.01;
const SSIM_K2: f64 = 0.03;

fn check_same_size(a: &RgbImage, b: &RgbImage) -> Result<(), MetricError> {
    if a.dimensions() != b.dimensions() {
        return Err(MetricError::SizeMismatch {
            a_w: a.width(),
            a_h: a.height(),
            b_w: b.width(),
            b_h: b.height(),
        });
    }
    Ok(())
}

/// PSNR in dB of a mean squared error of signals in [0, 1].
pub fn psnr_from_mse(mse: f64) -> f64 {
    // data_range = 1; identical images give +∞, as skimage does.
    10.0 * (1.0 / mse).log10()
}

/// Peak signal-to-noise ratio in dB with data range 1 (all pixels and channels).
pub fn psnr(a: &RgbImage, b: &RgbImage) -> Result<f64, MetricError> {
    check_same_size(a, b)?;
    let n = a.as_raw().len().max(1) as f64;
    let sse: f64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum();
    Ok(psnr_from_mse(sse / n))
}

/// PSNR over the pixels the mask selects (every channel of each), data range 1.
pub fn psnr_masked(a: &RgbImage, b: &RgbImage, mask: &Mask) -> Result<f64, MetricError> {
    check_same_size(a, b)?;
    if mask.dimensions() != a.dimensions() {
        return Err(MetricError::MaskSize {
            mask_w: mask.width(),
            mask_h: mask.height(),
            width: a.width(),
            height: a.height(),
        });
    }
    let (mut sse, mut n) = (0.0f64, 0usize);
    for ((pa, pb), &m) in a.pixels().zip(b.pixels()).zip(mask.as_slice()) {
        if m {
            for c in 0..3 {
                sse += (pa.0[c] as f64 - pb.0[c] as f64).powi(2);
            }
            n += 3;
        }
    }
    if n == 0 {
        return Err(MetricError::EmptyMask);
    }
    Ok(psnr_from_mse(sse / n as f64))
}

/// Mean SSIM over channels, as scikit-image computes it (see the module header).
pub fn ssim(a: &RgbImage, b: &RgbImage) -> Result<f64, MetricError> {
    check_same_size(a, b)?;
    let kernel = gaussian_kernel(SSIM_SIGMA, SSIM_TRUNCATE);
    let window = kernel.len() as u32;
    let (w, h) = a.dimensions();
    if w < window || h < window {
        return Err(MetricError::TooSmall {
            width: w,
            height: h,
            window,
        });
    }
    let per_channel: Vec<f64> = (0..3)
        .into_par_iter()
        .map(|c| ssim_plane(&plane(a, c), &plane(b, c), w as usize, h as usize, &kernel))
        .collect();
    let total: f64 = per_channel.iter().sum();
    Ok(total / 3.0)
}

/// PSNR of the crop `bbox` (inclusive) of both images.
pub fn psnr_in_box(a: &RgbImage, b: &RgbImage, bbox: &BoundingBox) -> Result<f64, MetricError> {
    check_same_size(a, b)?;
    psnr(&crop(a, bbox)?, &crop(b, bbox)?)
}

/// SSIM of the crop `bbox` (inclusive) of both images; the crop must be at least 11×11.
pub fn ssim_in_box(a: &RgbImage, b: &RgbImage, bbox: &BoundingBox) -> Result<f64, MetricError> {
    check_same_size(a, b)?;
    ssim(&crop(a, bbox)?, &crop(b, bbox)?)
}

/// Intersection over union of two masks of the same size (both empty: 1). `Mask::iou` does the
/// counting; this only turns a size mismatch into an error instead of a panic.
pub fn mask_iou(a: &Mask, b: &Mask) -> Result<f64, MetricError> {
    if a.dimensions() != b.dimensions() {
        return Err(MetricError::MaskSize {
            mask_w: a.width(),
            mask_h: a.height(),
            width: b.width(),
            height: b.height(),
        });
    }
    Ok(a.iou(b))
}

/// The crop `bbox` (inclusive) of `img`; a box outside the image is an error.
pub fn crop(img: &RgbImage, bbox: &BoundingBox) -> Result<RgbImage, MetricError> {
    let (w, h) = img.dimensions();
    if bbox.x0 > bbox.x1 || bbox.y0 > bbox.y1 || bbox.x1 >= w || bbox.y1 >= h {
        return Err(MetricError::BoxOutside {
            x0: bbox.x0,
            y0: bbox.y0,
            x1: bbox.x1,
            y1: bbox.y1,
            width: w,
            height: h,
        });
    }
    Ok(::image::imageops::crop_imm(img, bbox.x0, bbox.y0, bbox.width(), bbox.height()).to_image())
}

fn plane(img: &RgbImage, channel: usize) -> Vec<f64> {
    img.pixels().map(|p| p.0[channel] as f64).collect()
}

/// scipy.ndimage's 1-D Gaussian: taps exp(−x²/2σ²) for |x| ≤ int(truncate·σ + 0.5), normalised
/// to sum 1.
fn gaussian_kernel(sigma: f64, truncate: f64) -> Vec<f64> {
    let radius = (truncate * sigma + 0.5) as i64;
    let taps: Vec<f64> = (-radius..=radius)
        .map(|x| (-0.5 * (x * x) as f64 / (sigma * sigma)).exp())
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.into_iter().map(|t| t / sum).collect()
}

/// scipy's `reflect` border: the edge sample is repeated (`d c b a | a b c d`), periodic with
/// period 2n so any offset maps inside.
fn reflect_index(i: i64, n: usize) -> usize {
    let n = n as i64;
    let period = 2 * n;
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - 1 - m }) as usize
}

/// Separable correlation with `kernel`: along y first, then x, as scipy filters axis 0 then 1.
fn gaussian_filter(data: &[f64], w: usize, h: usize, kernel: &[f64]) -> Vec<f64> {
    let r = kernel.len() / 2;
    // Rows are summed whole (taps in kernel order, as the per-pixel definition does), so the
    // inner loops run along contiguous memory and the values are the same to the last bit.
    let mut tmp = vec![0.0; w * h];
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
        for (k, &wt) in kernel.iter().enumerate() {
            let yy = reflect_index(y as i64 + k as i64 - r as i64, h);
            for (o, &v) in out.iter_mut().zip(&data[yy * w..(yy + 1) * w]) {
                *o += wt * v;
            }
        }
    });
    let mut out = vec![0.0; w * h];
    out.par_chunks_mut(w)
        .zip(tmp.par_chunks(w))
        .for_each(|(out, row)| {
            let padded: Vec<f64> = (0..w + 2 * r)
                .map(|i| row[reflect_index(i as i64 - r as i64, w)])
                .collect();
            for (k, &wt) in kernel.iter().enumerate() {
                for (o, &v) in out.iter_mut().zip(&padded[k..k + w]) {
                    *o += wt * v;
                }
            }
        });
    out
}

fn ssim_plane(a: &[f64], b: &[f64], w: usize, h: usize, kernel: &[f64]) -> f64 {
    let product = |f: &dyn Fn(f64, f64) -> f64| -> Vec<f64> {
        a.iter().zip(b).map(|(&x, &y)| f(x, y)).collect()
    };
    let ux = gaussian_filter(a, w, h, kernel);
    let uy = gaussian_filter(b, w, h, kernel);
    let uxx = gaussian_filter(&product(&|x, _| x * x), w, h, kernel);
    let uyy = gaussian_filter(&product(&|_, y| y * y), w, h, kernel);
    let uxy = gaussian_filter(&product(&|x, y| x * y), w, h, kernel);
    let c1 = SSIM_K1 * SSIM_K1;
    let c2 = SSIM_K2 * SSIM_K2;
    let pad = kernel.len() / 2;
    let (mut sum, mut n) = (0.0, 0usize);
    for y in pad..h - pad {
        for x in pad..w - pad {
            let i = y * w + x;
            let vx = uxx[i] - ux[i] * ux[i];
            let vy = uyy[i] - uy[i] * uy[i];
            let vxy = uxy[i] - ux[i] * uy[i];
            let num = (2.0 * ux[i] * uy[i] + c1) * (2.0 * vxy + c2);
            let den = (ux[i] * ux[i] + uy[i] * uy[i] + c1) * (vx + vy + c2);
            sum += num / den;
            n += 1;
        }
    }
    sum / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{load_mask, load_rgb};
    use std::path::{Path, PathBuf};

    fn testdata() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("src/eval/testdata")
    }

    #[derive(serde::Deserialize)]
    struct Vector {
        name: String,
        a: String,
        b: String,
        psnr: f64,
        ssim: f64,
        #[serde(rename = "box")]
        bbox: Option<BoundingBox>,
        psnr_box: Option<f64>,
        ssim_box: Option<f64>,
        mask: Option<String>,
        psnr_masked: Option<f64>,
    }

    #[test]
    fn agrees_with_scikit_image_vectors() {
        let text = std::fs::read_to_string(testdata().join("metric_vectors.json")).unwrap();
        let vectors: Vec<Vector> = serde_json::from_str(&text).unwrap();
        assert!(vectors.len() >= 3);
        let mut checked_box = 0;
        for v in &vectors {
            let a = load_rgb(&testdata().join(&v.a)).unwrap();
            let b = load_rgb(&testdata().join(&v.b)).unwrap();
            let p = psnr(&a, &b).unwrap();
            let s = ssim(&a, &b).unwrap();
            assert!(
                (p - v.psnr).abs() < 1e-3,
                "{}: psnr {p} vs {}",
                v.name,
                v.psnr
            );
            assert!(
                (s - v.ssim).abs() < 1e-4,
                "{}: ssim {s} vs {}",
                v.name,
                v.ssim
            );
            if let (Some(bbox), Some(pb), Some(sb)) = (v.bbox, v.psnr_box, v.ssim_box) {
                let p = psnr_in_box(&a, &b, &bbox).unwrap();
                let s = ssim_in_box(&a, &b, &bbox).unwrap();
                assert!((p - pb).abs() < 1e-3, "{}: box psnr {p} vs {pb}", v.name);
                assert!((s - sb).abs() < 1e-4, "{}: box ssim {s} vs {sb}", v.name);
                checked_box += 1;
            }
            if let (Some(mask), Some(pm)) = (&v.mask, v.psnr_masked) {
                let m = load_mask(&testdata().join(mask), Some(a.dimensions())).unwrap();
                let p = psnr_masked(&a, &b, &m).unwrap();
                assert!((p - pm).abs() < 1e-3, "{}: masked psnr {p} vs {pm}", v.name);
            }
        }
        assert!(checked_box >= 1);
    }

    #[test]
    fn identical_images_are_perfect() {
        let a = RgbImage::from_fn(16, 12, |x, y| {
            ::image::Rgb([x as f32 / 16.0, y as f32 / 12.0, 0.3])
        });
        assert_eq!(psnr(&a, &a).unwrap(), f64::INFINITY);
        assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn psnr_of_a_constant_offset_is_known() {
        let a = RgbImage::from_pixel(8, 8, ::image::Rgb([0.5, 0.5, 0.5]));
        let b = RgbImage::from_pixel(8, 8, ::image::Rgb([0.6, 0.6, 0.6]));
        // MSE = 0.01 → 20 dB.
        assert!((psnr(&a, &b).unwrap() - 20.0).abs() < 1e-4);
    }

    #[test]
    fn gaussian_kernel_matches_scipy() {
        let k = gaussian_kernel(1.5, 3.5);
        assert_eq!(k.len(), 11);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // scipy.ndimage._gaussian_kernel1d(1.5, 0, 5)[5]
        assert!((k[5] - 0.266_011_724_861_794_4).abs() < 1e-12, "{}", k[5]);
    }

    #[test]
    fn reflect_border_repeats_the_edge() {
        let n = 4;
        let got: Vec<usize> = (-5..9).map(|i| reflect_index(i, n)).collect();
        assert_eq!(got, vec![3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]);
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let a = RgbImage::new(12, 12);
        let b = RgbImage::new(13, 12);
        assert!(matches!(
            psnr(&a, &b),
            Err(MetricError::SizeMismatch { .. })
        ));
        let small = RgbImage::new(10, 12);
        assert!(matches!(
            ssim(&small, &small),
            Err(MetricError::TooSmall { .. })
        ));
        let outside = BoundingBox {
            x0: 2,
            y0: 2,
            x1: 12,
            y1: 5,
        };
        assert!(matches!(
            psnr_in_box(&a, &a, &outside),
            Err(MetricError::BoxOutside { .. })
        ));
        assert_eq!(
            psnr_masked(&a, &a, &Mask::new(12, 12)),
            Err(MetricError::EmptyMask)
        );
        assert!(mask_iou(&Mask::new(3, 3), &Mask::new(3, 4)).is_err());
    }

    #[test]
    fn masked_psnr_ignores_pixels_outside_the_mask() {
        let a = RgbImage::from_pixel(10, 10, ::image::Rgb([0.5, 0.5, 0.5]));
        let mut b = a.clone();
        let mask = Mask::from_fn(10, 10, |x, _| x < 5);
        for y in 0..10 {
            for x in 0..10 {
                let v = if x < 5 { 0.6 } else { 0.0 };
                b.put_pixel(x, y, ::image::Rgb([v, v, v]));
            }
        }
        assert!((psnr_masked(&a, &b, &mask).unwrap() - 20.0).abs() < 1e-4);
        assert!(mask_iou(&mask, &mask).unwrap() == 1.0);
    }
}
