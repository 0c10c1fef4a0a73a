//! A plausibility check of a learned fill against the pixels around its hole, and the
//! inpainter that falls back to PatchMatch when a fill fails it.
//!
//! A generative inpainter can paint something that belongs nowhere in the picture: on the
//! generated 60-view 1008×567 scene MI-GAN fills a blue cylinder standing in front of a brick
//! wall on a green checker floor with a white blob, in both of its modes, where PatchMatch
//! continues the wall and the floor (README, `docs/synth60_key_view_inpainters.jpg`), and HoMM
//! then carries the blob to every view. Such a fill is brighter (or darker, or more saturated)
//! than anything around it. The check takes, per channel, the range the ring of pixels around
//! the hole spans (its 1st to 99th percentile) and counts the share of the fill's pixels with a
//! channel more than 0.1 outside it. PatchMatch copies the surroundings, so it (nearly) cannot
//! fail the check, which makes it the fallback.
//!
//! The measure, its margin and the default threshold (0.05) come from real fills (README):
//! MI-GAN's fills of the phantom objects score at most 0.000 on fern (24 fills) and 0.015 on DTU
//! scan 24 (42), its six fills of the generated scene's cylinder 0.108 to 0.329, and PatchMatch's
//! of the same holes at most 0.015. With a margin of 0.05 DTU's fills reached 0.103 and the
//! smallest blob 0.147; a colour-cell test (the share of the fill in cells of 16 levels a channel
//! that the ring leaves nearly empty) did not separate them at all (DTU 0.485, a blob 0.575).

use std::sync::Mutex;

use serde::Serialize;

use super::{InpaintError, Inpainter, PatchMatchInpainter, check_sizes};
use crate::image::{Mask, RgbImage};

/// The ring's range of each channel is taken between these quantiles of its pixels.
const RING_QUANTILES: (f32, f32) = (0.01, 0.99);
/// How far outside the ring's range a channel must be for the pixel to be foreign.
const RANGE_MARGIN: f32 = 0.1;

/// The share of the pixels under `mask` in `filled` with a channel outside the range that
/// channel spans in the ring of `ring_px` pixels around the mask (see the module header).
/// `None` when the mask or its ring is empty.
pub fn foreign_fraction(filled: &RgbImage, mask: &Mask, ring_px: u32) -> Option<f32> {
    let ring = mask.dilated(ring_px).difference(mask);
    if ring.is_empty() || mask.is_empty() {
        return None;
    }
    let mut channels: [Vec<f32>; 3] = Default::default();
    for (x, y, p) in filled.enumerate_pixels() {
        if ring.get(x as i64, y as i64) {
            for (c, values) in channels.iter_mut().enumerate() {
                values.push(p.0[c]);
            }
        }
    }
    let range = channels.map(|mut values| {
        values.sort_by(f32::total_cmp);
        let at = |q: f32| values[((values.len() - 1) as f32 * q).round() as usize];
        (
            at(RING_QUANTILES.0) - RANGE_MARGIN,
            at(RING_QUANTILES.1) + RANGE_MARGIN,
        )
    });
    let foreign = filled
        .enumerate_pixels()
        .filter(|(x, y, p)| {
            mask.get(*x as i64, *y as i64)
                && (0..3).any(|c| p.0[c] < range[c].0 || p.0[c] > range[c].1)
        })
        .count();
    Some(foreign as f32 / mask.count() as f32)
}

/// One checked fill: its foreign share and whether PatchMatch replaced it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FillCheck {
    pub foreign: f32,
    pub fell_back: bool,
}

/// What the checks of a run came to, for the run record.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FillCheckSummary {
    /// Fills whose foreign share is above this went to PatchMatch.
    pub max_foreign: f32,
    pub fills: usize,
    pub fell_back: usize,
    /// Every fill's foreign share, in the order they ran.
    pub foreign: Vec<f32>,
}

/// A learned inpainter whose fills are checked against their surroundings; a fill whose
/// foreign share exceeds `max_foreign` is redone by PatchMatch, said in the log and counted in
/// [`CheckedInpainter::summary`].
pub struct CheckedInpainter {
    learned: Box<dyn Inpainter>,
    fallback: PatchMatchInpainter,
    max_foreign: f32,
    ring_px: u32,
    checks: Mutex<Vec<FillCheck>>,
}

/// Ring width the check reads around a hole, in pixels.
pub const CHECK_RING_PX: u32 = 16;

impl CheckedInpainter {
    pub fn new(
        learned: Box<dyn Inpainter>,
        fallback: PatchMatchInpainter,
        max_foreign: f32,
    ) -> Self {
        Self {
            learned,
            fallback,
            max_foreign,
            ring_px: CHECK_RING_PX,
            checks: Mutex::new(Vec::new()),
        }
    }

    pub fn summary(&self) -> FillCheckSummary {
        let checks = self.checks.lock().unwrap_or_else(|e| e.into_inner());
        FillCheckSummary {
            max_foreign: self.max_foreign,
            fills: checks.len(),
            fell_back: checks.iter().filter(|c| c.fell_back).count(),
            foreign: checks.iter().map(|c| c.foreign).collect(),
        }
    }
}

impl Inpainter for CheckedInpainter {
    fn name(&self) -> &str {
        self.learned.name()
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        check_sizes(image, mask)?;
        let filled = self.learned.inpaint(image, mask)?;
        let Some(foreign) = foreign_fraction(&filled, mask, self.ring_px) else {
            return Ok(filled);
        };
        let fell_back = foreign > self.max_foreign;
        self.checks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(FillCheck { foreign, fell_back });
        if !fell_back {
            return Ok(filled);
        }
        tracing::warn!(
            "{}'s fill of {} pixels is {:.0} % colours its surroundings lack (over {:.0} %); \
             PatchMatch fills it instead",
            self.learned.name(),
            mask.count(),
            100.0 * foreign,
            100.0 * self.max_foreign
        );
        self.fallback.inpaint(image, mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inpaint::PatchMatchConfig;

    /// Red bricks over a green floor, 96 × 64, with a square hole in the middle.
    fn scene() -> (RgbImage, Mask) {
        let image = RgbImage::from_fn(96, 64, |x, y| {
            if y < 32 {
                if (x % 12 == 0) || (y % 6 == 0) {
                    ::image::Rgb([0.7, 0.68, 0.65])
                } else {
                    ::image::Rgb([0.62, 0.2, 0.15])
                }
            } else if ((x / 8) + (y / 8)) % 2 == 0 {
                ::image::Rgb([0.25, 0.4, 0.2])
            } else {
                ::image::Rgb([0.35, 0.33, 0.22])
            }
        });
        let mask = Mask::from_fn(96, 64, |x, y| {
            (36..60).contains(&x) && (20..48).contains(&y)
        });
        (image, mask)
    }

    /// Paints the hole one colour.
    struct Flat([f32; 3]);

    impl Inpainter for Flat {
        fn name(&self) -> &str {
            "flat"
        }
        fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
            let mut out = image.clone();
            for (x, y, p) in out.enumerate_pixels_mut() {
                if mask.get(x as i64, y as i64) {
                    *p = ::image::Rgb(self.0);
                }
            }
            Ok(out)
        }
    }

    #[test]
    fn a_fill_of_the_surroundings_colours_passes_and_a_foreign_one_does_not() {
        let (image, mask) = scene();
        let brick = Flat([0.62, 0.2, 0.15]).inpaint(&image, &mask).unwrap();
        let white = Flat([0.97, 0.97, 0.97]).inpaint(&image, &mask).unwrap();
        assert_eq!(foreign_fraction(&brick, &mask, CHECK_RING_PX), Some(0.0));
        assert_eq!(foreign_fraction(&white, &mask, CHECK_RING_PX), Some(1.0));
        assert_eq!(
            foreign_fraction(&image, &Mask::new(96, 64), CHECK_RING_PX),
            None
        );
    }

    #[test]
    fn a_failed_fill_goes_to_patchmatch_and_is_counted() {
        let (image, mask) = scene();
        let fallback = PatchMatchInpainter::new(PatchMatchConfig::default());
        let white = CheckedInpainter::new(Box::new(Flat([0.97; 3])), fallback.clone(), 0.3);
        let out = white.inpaint(&image, &mask).unwrap();
        assert_eq!(out, fallback.inpaint(&image, &mask).unwrap());
        let brick = CheckedInpainter::new(Box::new(Flat([0.62, 0.2, 0.15])), fallback, 0.3);
        let kept = brick.inpaint(&image, &mask).unwrap();
        assert_eq!(
            kept,
            Flat([0.62, 0.2, 0.15]).inpaint(&image, &mask).unwrap()
        );
        let summary = white.summary();
        assert_eq!((summary.fills, summary.fell_back), (1, 1));
        assert_eq!(summary.foreign, vec![1.0]);
        assert_eq!(brick.summary().fell_back, 0);
        assert_eq!(white.name(), "flat");
    }
}
