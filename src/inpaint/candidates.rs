//! Several fills for one hole, and a measured rule that picks one (`inpaint.candidates`).
//!
//! A learned inpainter's fill of a given hole is one sample of what could be there; the same
//! network on the mirrored view, at another crop, PatchMatch's exemplar copy, or copies of the
//! view shifted by its own periods (`inpaint::offsets`) give others, and which one is right
//! differs from hole to hole. A smooth fill tends to win on mean colour error; an exemplar fill
//! whose texture is right but placed wrongly loses (measured for the offsets: docs/BENCHMARKS.md). The rule needs no ground truth: it grows
//! the hole by a few pixels, lets every candidate fill the grown hole, and scores each by how
//! well it re-creates the ring of real pixels it was made to hide (mean absolute colour error
//! there). The candidate that best continues the surroundings it can be checked against fills
//! the real hole. Each choice, with every candidate's ring error, is kept for the run record.
//!
//! Why this rule: it is a held-out test of exactly the skill a fill needs (continuing the
//! structure that enters the hole), it costs one extra fill per candidate, and it is measured:
//! `benches/phantom.rs` prints how often it picks the candidate nearest the truth on real
//! photographs, and the unit tests check it beats chance on generated holes.

use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use super::{InpaintError, Inpainter, check_sizes};
use crate::image::{Mask, RgbImage};

/// One way of filling a hole, as `inpaint.candidates` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CandidateKind {
    /// The configured inpainter (`inpaint.method`).
    Method,
    /// The configured inpainter on the mirrored image, mirrored back.
    MethodFlipped,
    /// The configured inpainter on the image upside down, turned back.
    MethodFlippedVertically,
    /// The configured inpainter's fill re-textured by PatchMatch (`RetexturedInpainter`).
    MethodTextured,
    /// PatchMatch (built in).
    Patchmatch,
    /// PatchMatch continuing the straight edges that cross the hole (`inpaint::lines`).
    PatchmatchLines,
    /// Copies of the image shifted by its dominant offsets (`inpaint::offsets`), following a
    /// harmonic fill's layout.
    Offsets,
    /// The same copies following the configured inpainter's fill's layout.
    MethodOffsets,
}

/// How a candidate's inpainter sees the image: as it is, or mirrored (then its fill is mirrored
/// back). A learned fill is not symmetric, so each is another sample of the hole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mirror {
    None,
    /// Left to right.
    Horizontal,
    /// Upside down.
    Vertical,
}

impl Mirror {
    fn image(self, image: &RgbImage) -> RgbImage {
        match self {
            Mirror::None => image.clone(),
            Mirror::Horizontal => ::image::imageops::flip_horizontal(image),
            Mirror::Vertical => ::image::imageops::flip_vertical(image),
        }
    }

    fn mask(self, mask: &Mask) -> Mask {
        let (w, h) = (mask.width(), mask.height());
        Mask::from_fn(w, h, |x, y| match self {
            Mirror::None => mask.get(x as i64, y as i64),
            Mirror::Horizontal => mask.get((w - 1 - x) as i64, y as i64),
            Mirror::Vertical => mask.get(x as i64, (h - 1 - y) as i64),
        })
    }
}

/// A candidate: a label for the record, the inpainter, and how it sees the image.
#[derive(Clone)]
pub struct Candidate {
    pub label: String,
    pub inpainter: Arc<dyn Inpainter>,
    pub mirror: Mirror,
}

impl Candidate {
    /// This candidate's fill of `mask` in `image`.
    pub fn fill(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        if self.mirror == Mirror::None {
            return self.inpainter.inpaint(image, mask);
        }
        let filled = self
            .inpainter
            .inpaint(&self.mirror.image(image), &self.mirror.mask(mask))?;
        // Every mirror is its own inverse.
        Ok(self.mirror.image(&filled))
    }
}

/// One hole's choice: the candidate used and every candidate's ring error.
#[derive(Clone, Debug, Serialize)]
pub struct CandidateChoice {
    pub chosen: String,
    pub ring_errors: Vec<(String, f32)>,
}

/// The ring the rule scores on: `mask` grown by a width that follows the hole's size (a tenth of
/// the side of a square of its area, 3 to 16 pixels).
pub fn validation_ring_px(mask: &Mask) -> u32 {
    ((mask.count() as f64).sqrt() * 0.1)
        .round()
        .clamp(3.0, 16.0) as u32
}

/// Each candidate's mean absolute colour error on the ring it was made to re-create; `None`
/// where the ring is empty (a hole that covers the image).
pub fn ring_errors(
    candidates: &[Candidate],
    image: &RgbImage,
    mask: &Mask,
) -> Result<Option<Vec<f32>>, InpaintError> {
    let grown = mask.dilated(validation_ring_px(mask));
    let ring = grown.difference(mask);
    let ring_px = ring.count();
    if ring_px == 0 {
        return Ok(None);
    }
    let mut errors = Vec::with_capacity(candidates.len());
    for candidate in candidates {
        let filled = candidate.fill(image, &grown)?;
        let mut sum = 0.0f64;
        for (x, y, p) in filled.enumerate_pixels() {
            if ring.get(x as i64, y as i64) {
                let q = image.get_pixel(x, y);
                sum += (0..3).map(|c| (p[c] - q[c]).abs() as f64).sum::<f64>() / 3.0;
            }
        }
        errors.push((sum / ring_px as f64) as f32);
    }
    Ok(Some(errors))
}

/// The inpainter that fills with the candidate the rule picks (see the module header).
pub struct ChosenInpainter {
    candidates: Vec<Candidate>,
    name: String,
    choices: Mutex<Vec<CandidateChoice>>,
}

impl ChosenInpainter {
    /// `candidates` must not be empty; the first one is used when the rule cannot score.
    pub fn new(candidates: Vec<Candidate>) -> Result<Self, InpaintError> {
        if candidates.is_empty() {
            return Err(InpaintError::Input("no fill candidates".into()));
        }
        let labels: Vec<&str> = candidates.iter().map(|c| c.label.as_str()).collect();
        let name = format!("best of {}", labels.join(", "));
        Ok(Self {
            candidates,
            name,
            choices: Mutex::new(Vec::new()),
        })
    }

    /// Every choice so far, in order.
    pub fn choices(&self) -> Vec<CandidateChoice> {
        self.choices
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

impl Inpainter for ChosenInpainter {
    fn name(&self) -> &str {
        &self.name
    }

    fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
        check_sizes(image, mask)?;
        if mask.is_empty() {
            return Ok(image.clone());
        }
        let errors = ring_errors(&self.candidates, image, mask)?;
        let best = errors.as_ref().map_or(0, |e| {
            (0..e.len())
                .min_by(|&a, &b| e[a].total_cmp(&e[b]))
                .unwrap_or(0)
        });
        let chosen = &self.candidates[best];
        tracing::debug!(chosen = %chosen.label, ?errors, "fill candidate chosen");
        self.choices
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(CandidateChoice {
                chosen: chosen.label.clone(),
                ring_errors: self
                    .candidates
                    .iter()
                    .zip(errors.unwrap_or_default())
                    .map(|(c, e)| (c.label.clone(), e))
                    .collect(),
            });
        chosen.fill(image, mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inpaint::PatchMatchInpainter;
    use crate::inpaint::harmonic::harmonic_fill_image;

    /// The smooth membrane fill: a real but weak candidate on textured holes.
    struct Membrane;
    impl Inpainter for Membrane {
        fn name(&self) -> &str {
            "membrane"
        }
        fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
            Ok(harmonic_fill_image(image, mask))
        }
    }

    /// A flat grey fill: the worst candidate.
    struct Grey;
    impl Inpainter for Grey {
        fn name(&self) -> &str {
            "grey"
        }
        fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
            let mut out = image.clone();
            for (x, y, p) in out.enumerate_pixels_mut() {
                if mask.get(x as i64, y as i64) {
                    p.0 = [0.5; 3];
                }
            }
            Ok(out)
        }
    }

    /// Each hole pixel takes the colour of the nearest known pixel to its left in its row.
    struct FromLeft;
    impl Inpainter for FromLeft {
        fn name(&self) -> &str {
            "from the left"
        }
        fn inpaint(&self, image: &RgbImage, mask: &Mask) -> Result<RgbImage, InpaintError> {
            let mut out = image.clone();
            for y in 0..image.height() {
                for x in 1..image.width() {
                    if mask.get(x as i64, y as i64) {
                        let left = *out.get_pixel(x - 1, y);
                        out.put_pixel(x, y, left);
                    }
                }
            }
            Ok(out)
        }
    }

    fn candidates() -> Vec<Candidate> {
        let c = |label: &str, inpainter: Arc<dyn Inpainter>| Candidate {
            label: label.into(),
            inpainter,
            mirror: Mirror::None,
        };
        vec![
            c("grey", Arc::new(Grey)),
            c("membrane", Arc::new(Membrane)),
            c("patchmatch", Arc::new(PatchMatchInpainter::default())),
        ]
    }

    /// Generated holes on generated textures (stripes, smooth gradients, checkers at several
    /// scales and angles): the rule's pick is the candidate nearest the truth inside the hole
    /// far more often than one time in three.
    #[test]
    fn the_rule_picks_the_truth_nearest_candidate_more_often_than_chance() {
        let candidates = candidates();
        let (w, h) = (64u32, 48u32);
        let (mut picked_best, mut trials) = (0usize, 0usize);
        for case in 0..12u32 {
            let f = 0.15 + 0.05 * case as f32;
            let angle = 0.4 * case as f32;
            let (ca, sa) = (angle.cos(), angle.sin());
            let image = RgbImage::from_fn(w, h, |x, y| {
                let (u, v) = (
                    x as f32 * ca + y as f32 * sa,
                    -(x as f32) * sa + y as f32 * ca,
                );
                let stripes = 0.5 + 0.4 * (f * u).sin();
                let smooth = 0.2 + 0.6 * (y as f32 / h as f32);
                let checker = if ((u / 6.0).floor() + (v / 6.0).floor()) as i32 % 2 == 0 {
                    0.2
                } else {
                    0.8
                };
                match case % 3 {
                    0 => ::image::Rgb([stripes, 0.5 * stripes + 0.2, 0.3]),
                    1 => ::image::Rgb([smooth, 0.8 - 0.5 * smooth, 0.4 + 0.1 * stripes]),
                    _ => ::image::Rgb([checker, checker * 0.5 + 0.25, 1.0 - checker]),
                }
            });
            let (x0, y0) = (18 + case % 5 * 3, 12 + case % 4 * 2);
            let mask = Mask::from_fn(w, h, |x, y| {
                (x0..x0 + 16).contains(&x) && (y0..y0 + 14).contains(&y)
            });
            let truth_error: Vec<f64> = candidates
                .iter()
                .map(|c| {
                    let fill = c.fill(&image, &mask).unwrap();
                    let mut sum = 0.0;
                    for (x, y, p) in fill.enumerate_pixels() {
                        if mask.get(x as i64, y as i64) {
                            let q = image.get_pixel(x, y);
                            sum += (0..3).map(|c| (p[c] - q[c]).abs() as f64).sum::<f64>();
                        }
                    }
                    sum
                })
                .collect();
            let best = (0..3)
                .min_by(|&a, &b| truth_error[a].total_cmp(&truth_error[b]))
                .unwrap();
            let chooser = ChosenInpainter::new(candidates.clone()).unwrap();
            let out = chooser.inpaint(&image, &mask).unwrap();
            let choice = &chooser.choices()[0];
            assert_eq!(choice.ring_errors.len(), 3);
            let chosen = candidates
                .iter()
                .position(|c| c.label == choice.chosen)
                .unwrap();
            // What it returns is that candidate's fill, and nothing outside the hole changed.
            assert_eq!(out, candidates[chosen].fill(&image, &mask).unwrap());
            picked_best += (chosen == best) as usize;
            trials += 1;
        }
        assert!(
            picked_best * 3 > trials * 2,
            "picked the truth-nearest candidate {picked_best} times in {trials} (chance: a third)"
        );
    }

    #[test]
    fn a_flipped_candidate_fills_the_same_hole_and_keeps_the_rest() {
        let image = RgbImage::from_fn(40, 30, |x, y| {
            ::image::Rgb([x as f32 / 40.0, y as f32 / 30.0, 0.5])
        });
        let mask = Mask::from_fn(40, 30, |x, y| (5..12).contains(&x) && (8..20).contains(&y));
        for mirror in [Mirror::Horizontal, Mirror::Vertical] {
            let flipped = Candidate {
                label: "grey flipped".into(),
                inpainter: Arc::new(Grey),
                mirror,
            };
            let out = flipped.fill(&image, &mask).unwrap();
            for (x, y, p) in out.enumerate_pixels() {
                let expected = if mask.get(x as i64, y as i64) {
                    [0.5; 3]
                } else {
                    image.get_pixel(x, y).0
                };
                assert_eq!(p.0, expected, "{mirror:?} at {x},{y}");
            }
        }
        // The fill comes back where the hole is: a one-sided fill (the left neighbour's colour,
        // which mirrored is the right one's) differs between the mirrors and the plain view.
        let plain = Candidate {
            label: "left".into(),
            inpainter: Arc::new(FromLeft),
            mirror: Mirror::None,
        };
        let mirrored = Candidate {
            mirror: Mirror::Horizontal,
            ..plain.clone()
        };
        let (a, b) = (
            plain.fill(&image, &mask).unwrap(),
            mirrored.fill(&image, &mask).unwrap(),
        );
        assert_eq!(a.get_pixel(8, 10).0, image.get_pixel(4, 10).0);
        assert_eq!(b.get_pixel(8, 10).0, image.get_pixel(12, 10).0);
        assert!(ChosenInpainter::new(Vec::new()).is_err());
    }
}
