//! LPIPS as a training loss inside the removed region, for both trainers: SPIn-NeRF's answer
//! to fills that disagree between views. (Here beside the metric rather than in `train`, so the
//! NeRF's configuration in `field` can name its settings.)
//!
//! Each view's fill is the inpainter's (or a reprojection of the key view's) guess, and the
//! guesses of neighbouring views never agree pixel for pixel; a per-pixel loss then averages
//! them into a blur, which is what the box scores punish most. A perceptual loss (LPIPS,
//! through [`crate::eval::lpips_tensors`]) asks only that the rendered region *look like* its
//! fill: textures and edges in about the right place, not every pixel's value. `mask_loss`
//! chooses between
//!
//! - `l1`: the photometric loss everywhere, fills included (the paper's pipeline);
//! - `lpips`: the photometric loss outside the filled pixels only, and LPIPS on a crop around
//!   them (SPIn-NeRF's split);
//! - `l1+lpips`: the photometric loss everywhere and LPIPS on the crop on top.
//!
//! The crop is the filled pixels' bounding box with a margin of photographed context (LPIPS
//! compares structure, and the context ties the fill to its surroundings), average-pooled
//! down to at most `max_side` pixels a side: the network's cost grows with the area, and a
//! perceptual match at that scale is what the tolerance is for. The crop's reference
//! features are computed once per view.

use burn::tensor::Tensor;
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::AvgPoolOptions;
use serde::{Deserialize, Serialize};

use super::lpips::{Lpips, LpipsNet};
use super::lpips_tensors::LpipsTensors;
use crate::image::Mask;

/// What trains the pixels whose target is a fill (see the module note).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MaskLoss {
    #[default]
    #[serde(rename = "l1")]
    L1,
    #[serde(rename = "lpips")]
    Lpips,
    #[serde(rename = "l1+lpips")]
    L1Lpips,
}

impl MaskLoss {
    pub fn uses_lpips(self) -> bool {
        self != MaskLoss::L1
    }

    /// Whether the filled pixels leave the photometric loss.
    pub fn drops_fills_from_photometric(self) -> bool {
        self == MaskLoss::Lpips
    }

    /// For `skip_serializing_if`.
    pub fn is_l1(&self) -> bool {
        *self == MaskLoss::L1
    }

    pub fn name(self) -> &'static str {
        match self {
            MaskLoss::L1 => "l1",
            MaskLoss::Lpips => "lpips",
            MaskLoss::L1Lpips => "l1+lpips",
        }
    }
}

/// A trainer was asked for an LPIPS `mask_loss` without the network.
#[derive(Debug, thiserror::Error)]
#[error(
    "{section}.mask_loss = {loss} trains through LPIPS, but no LPIPS network was loaded (its \
     weights come from scripts/setup.sh; or set {section}.mask_loss = l1)"
)]
pub struct NoPerceptualNetwork {
    pub section: &'static str,
    pub loss: &'static str,
}

/// The network `loss` trains through, copied to `device` (the trainer's autodiff device);
/// `None` for `l1`. `section` names the configuration section in the error.
pub fn mask_loss_network(
    loss: MaskLoss,
    lpips: Option<&Lpips>,
    section: &'static str,
    device: &burn::tensor::Device,
) -> Result<Option<LpipsTensors>, NoPerceptualNetwork> {
    match (loss.uses_lpips(), lpips) {
        (false, _) => Ok(None),
        (true, Some(lpips)) => Ok(Some(LpipsTensors::new(lpips, device))),
        (true, None) => Err(NoPerceptualNetwork {
            section,
            loss: loss.name(),
        }),
    }
}

/// The LPIPS term's settings (`[gs.mask_lpips]`, `[nerf.mask_lpips]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaskLpipsConfig {
    /// The backbone (weights from `eval.lpips_weights_dir`).
    pub net: LpipsNet,
    /// The term's weight against the photometric loss (which averages over the whole view).
    pub weight: f32,
    /// The crop is pooled down to at most this many pixels a side.
    pub max_side: u32,
    /// Photographed context around the filled pixels, in pixels of the view.
    pub margin_px: u32,
}

impl MaskLpipsConfig {
    /// For `skip_serializing_if`.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Default for MaskLpipsConfig {
    fn default() -> Self {
        Self {
            net: LpipsNet::Alex,
            weight: 0.1,
            max_side: 128,
            margin_px: 16,
        }
    }
}

/// A crop of a view, in its pixels: `x0..x0 + width`, `y0..y0 + height`, pooled by `pool`
/// (both sides multiples of it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crop {
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
    pub pool: usize,
}

/// `lo..lo + len` grown to `want` (centred, shifted to stay inside `0..limit`).
fn grow_span(lo: usize, len: usize, want: usize, limit: usize) -> (usize, usize) {
    if len >= want {
        return (lo, len);
    }
    let want = want.min(limit);
    let start = lo.saturating_sub((want - len) / 2).min(limit - want);
    (start, want)
}

/// The crop the LPIPS term sees for a view with `filled` pixels; `None` when nothing is filled
/// or the view is smaller than the network takes.
pub fn crop_for(filled: &Mask, cfg: &MaskLpipsConfig, min_side: usize) -> Option<Crop> {
    let bbox = filled.bounding_box()?;
    let (w, h) = (filled.width() as usize, filled.height() as usize);
    if w < min_side || h < min_side {
        return None;
    }
    let m = cfg.margin_px as usize;
    let x0 = (bbox.x0 as usize).saturating_sub(m);
    let y0 = (bbox.y0 as usize).saturating_sub(m);
    let x1 = (bbox.x1 as usize + m + 1).min(w);
    let y1 = (bbox.y1 as usize + m + 1).min(h);
    let longest = (x1 - x0).max(y1 - y0);
    let max_side = (cfg.max_side as usize).max(min_side);
    // The pool must leave every side at least the network's minimum, inside the view.
    let pool = longest
        .div_ceil(max_side)
        .clamp(1, (w.min(h) / min_side).max(1));
    let (x0, width) = grow_span(x0, x1 - x0, min_side * pool, w);
    let (y0, height) = grow_span(y0, y1 - y0, min_side * pool, h);
    Some(Crop {
        x0,
        y0,
        width: width / pool * pool,
        height: height / pool * pool,
        pool,
    })
}

/// `[1, 3, h / pool, w / pool]`: the crop of an `[H, W, 3]` image, as the network takes it.
pub fn crop_tensor(image: Tensor<3>, crop: &Crop) -> Tensor<4> {
    let x = image
        .slice([
            crop.y0..crop.y0 + crop.height,
            crop.x0..crop.x0 + crop.width,
            0..3,
        ])
        .permute([2, 0, 1])
        .unsqueeze::<4>();
    if crop.pool > 1 {
        avg_pool2d(
            x,
            AvgPoolOptions::new([crop.pool; 2]).with_stride([crop.pool; 2]),
        )
    } else {
        x
    }
}

/// A view's crop and its fill's LPIPS features, made once per run.
#[derive(Clone, Debug)]
pub struct PerceptualTarget {
    pub crop: Crop,
    features: Vec<Tensor<4>>,
}

impl PerceptualTarget {
    /// `target` is the view's `[H, W, 3]` image (fills in place), `filled` its filled pixels.
    pub fn new(
        net: &LpipsTensors,
        target: &Tensor<3>,
        filled: &Mask,
        cfg: &MaskLpipsConfig,
    ) -> Option<Self> {
        let crop = crop_for(filled, cfg, net.min_side())?;
        let features = net
            .features(crop_tensor(target.clone().detach(), &crop))
            .into_iter()
            .map(|f| f.detach())
            .collect();
        Some(Self { crop, features })
    }

    /// LPIPS of the render's crop against the fill's: a one-element tensor, differentiable
    /// with respect to `render` (`[H, W, 3]`).
    pub fn loss(&self, net: &LpipsTensors, render: Tensor<3>) -> Tensor<1> {
        net.distance_to(crop_tensor(render, &self.crop), &self.features)
    }

    /// The same for a renderer that renders the crop at the pooled resolution directly (one
    /// ray per pooled pixel, at [`Self::pooled_pixel_centres`]): `pooled` is `[h, w, 3]` with
    /// `h × w` the crop's size over its pool.
    pub fn loss_on_pooled(&self, net: &LpipsTensors, pooled: Tensor<3>) -> Tensor<1> {
        net.distance_to(pooled.permute([2, 0, 1]).unsqueeze::<4>(), &self.features)
    }

    /// The crop's pooled pixels' centres in the view's pixel coordinates, row by row.
    pub fn pooled_pixel_centres(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let c = self.crop;
        let (w, h) = (c.width / c.pool, c.height / c.pool);
        (0..h).flat_map(move |j| {
            (0..w).map(move |i| {
                (
                    c.x0 as f64 + (i as f64 + 0.5) * c.pool as f64,
                    c.y0 as f64 + (j as f64 + 0.5) * c.pool as f64,
                )
            })
        })
    }

    /// `(h, w)`: the crop's size over its pool.
    pub fn pooled_size(&self) -> (usize, usize) {
        (
            self.crop.height / self.crop.pool,
            self.crop.width / self.crop.pool,
        )
    }
}

/// `ignore ∪ filled` (either may be absent), as the photometric loss of `mask_loss = lpips`
/// takes it; `None` when neither is given.
pub fn photometric_ignore(ignore: Option<&Mask>, filled: Option<&Mask>) -> Option<Vec<bool>> {
    match (ignore, filled) {
        (None, None) => None,
        (Some(m), None) | (None, Some(m)) => Some(m.as_slice().to_vec()),
        (Some(a), Some(b)) => Some(
            a.as_slice()
                .iter()
                .zip(b.as_slice())
                .map(|(x, y)| *x || *y)
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::tensor_values;
    use crate::eval::lpips::Lpips;
    use burn::tensor::{Device, TensorData};

    fn image_tensor(rgb: &[f32], w: usize, h: usize, device: &Device) -> Tensor<3> {
        Tensor::<3>::from_data(TensorData::new(rgb.to_vec(), [h, w, 3]), device)
    }

    fn mask_with_box(w: u32, h: u32, x0: u32, y0: u32, x1: u32, y1: u32) -> Mask {
        let mut m = Mask::new(w, h);
        for y in y0..=y1 {
            for x in x0..=x1 {
                m.set(x, y, true);
            }
        }
        m
    }

    #[test]
    fn crops_hold_the_box_with_context_and_fit_the_network() {
        let cfg = MaskLpipsConfig {
            max_side: 64,
            margin_px: 4,
            ..MaskLpipsConfig::default()
        };
        // A small box grows to the network's minimum, inside the view.
        let c = crop_for(&mask_with_box(200, 120, 2, 3, 9, 12), &cfg, 31).unwrap();
        assert_eq!((c.pool, c.width, c.height), (1, 31, 31));
        assert_eq!((c.x0, c.y0), (0, 0));
        // A large one is pooled to at most max_side, sides multiples of the pool.
        let c = crop_for(&mask_with_box(400, 300, 50, 40, 249, 189), &cfg, 31).unwrap();
        assert_eq!(c.pool, 4, "{c:?}");
        assert!(c.width / c.pool <= 64 && c.height / c.pool >= 31, "{c:?}");
        assert_eq!(c.width % c.pool, 0);
        assert!(
            c.x0 <= 46 && c.x0 + c.width >= 250,
            "box with margin inside: {c:?}"
        );
        // Nothing filled, or a view smaller than the network: no term.
        assert!(crop_for(&Mask::new(100, 100), &cfg, 31).is_none());
        assert!(crop_for(&mask_with_box(30, 60, 1, 1, 5, 5), &cfg, 31).is_none());
    }

    /// The term is zero for a render equal to its fill, positive otherwise, and its gradient
    /// reaches the pixels of the crop only.
    #[test]
    fn loss_is_local_to_the_crop() {
        let lpips = Lpips::random_alex(11);
        let device = Device::flex().autodiff();
        let net = LpipsTensors::new(&lpips, &device);
        let (w, h) = (90usize, 70usize);
        let target: Vec<f32> = (0..w * h * 3)
            .map(|i| ((i * 37 % 101) as f32 / 101.0) * 0.8 + 0.1)
            .collect();
        let filled = mask_with_box(w as u32, h as u32, 30, 20, 49, 39);
        let cfg = MaskLpipsConfig {
            margin_px: 3,
            ..MaskLpipsConfig::default()
        };
        let t = image_tensor(&target, w, h, &device);
        let pt = PerceptualTarget::new(&net, &t, &filled, &cfg).unwrap();
        let same = tensor_values(pt.loss(&net, t.clone()))[0];
        assert!(same.abs() < 1e-6, "{same}");
        let other: Vec<f32> = target.iter().map(|v| 1.0 - v).collect();
        let render = image_tensor(&other, w, h, &device).require_grad();
        let loss = pt.loss(&net, render.clone());
        assert!(tensor_values(loss.clone())[0] > 1e-3);
        let grad = tensor_values(render.grad(&loss.backward()).unwrap());
        let c = pt.crop;
        for y in 0..h {
            for x in 0..w {
                let inside =
                    (c.x0..c.x0 + c.width).contains(&x) && (c.y0..c.y0 + c.height).contains(&y);
                let g: f32 = (0..3).map(|ch| grad[(y * w + x) * 3 + ch].abs()).sum();
                if !inside {
                    assert_eq!(g, 0.0, "pixel ({x}, {y}) outside {c:?}");
                }
            }
        }
        let inside: f32 = grad.iter().map(|g| g.abs()).sum();
        assert!(inside > 0.0);
    }

    #[test]
    fn the_photometric_mask_is_the_union() {
        let a = mask_with_box(8, 6, 0, 0, 1, 1);
        let b = mask_with_box(8, 6, 5, 3, 6, 4);
        let u = photometric_ignore(Some(&a), Some(&b)).unwrap();
        assert_eq!(u.iter().filter(|v| **v).count(), 8);
        assert!(photometric_ignore(None, None).is_none());
        assert_eq!(photometric_ignore(None, Some(&b)).unwrap(), b.as_slice());
    }

    #[test]
    fn mask_loss_names_parse() {
        for (text, want) in [
            ("\"l1\"", MaskLoss::L1),
            ("\"lpips\"", MaskLoss::Lpips),
            ("\"l1+lpips\"", MaskLoss::L1Lpips),
        ] {
            let got: MaskLoss = serde_json::from_str(text).unwrap();
            assert_eq!(got, want);
            assert_eq!(format!("\"{}\"", got.name()), text);
        }
        assert!(serde_json::from_str::<MaskLoss>("\"l2\"").is_err());
    }
}
