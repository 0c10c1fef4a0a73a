//! The shadow an object casts beside it, added to its source-view mask (`homm.shadow`, off).
//!
//! Removing an object and leaving its shadow leaves a dark ghost of it on the ground; SPIn-NeRF's
//! and HOMER's masks include the shadow by hand. Here it is found from the object's mask: in a
//! band around the object, pixels clearly darker than the ground further out (a share of its
//! median brightness) with nearly the same chromaticity (a shadow dims a surface, it does not
//! recolour it) form candidate regions, and those touching the object are its shadow. The
//! segmenter is then prompted on that dark region (its box and an interior point, the object's
//! interior as a negative), and its answer, kept to the dark region's neighbourhood, sets the
//! shadow's edge; where it returns nothing or the object again, the dark region itself is used.
//! Propagation carries the union to every view like any mask.
//!
//! Off by default: the box benchmark's phantom objects cast no shadow, so it can only be judged
//! there by what it wrongly adds; on the real dtu_scan24 capture it found no shadow beside the
//! house (masks identical to off, docs/BENCHMARKS.md); and a scene's own dark texture beside an
//! object cannot be told from a cast shadow by colour alone.

use serde::{Deserialize, Serialize};

use crate::image::{Mask, RgbImage};
use crate::models::segmenter::{PreparedImage, SegmentError, SegmentPrompt};

/// Config `[homm.shadow]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowConfig {
    pub enabled: bool,
    /// A pixel is dark at most this share of the surrounding ground's median brightness.
    pub darker_than: f32,
    /// Largest difference of chromaticity (r, g, b over their sum) from the ground's median.
    pub max_chroma_shift: f32,
    /// The band searched, as a multiple of the object's equivalent radius √(area/π).
    pub band: f32,
    /// Shadows smaller than this share of the object's area are ignored (noise, dark seams).
    pub min_share: f32,
    /// Dark regions larger than this share of the object's area are not taken as its shadow
    /// (a dark floor, not a shadow).
    pub max_share: f32,
}

impl Default for ShadowConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            darker_than: 0.7,
            max_chroma_shift: 0.05,
            band: 1.0,
            min_share: 0.03,
            max_share: 1.5,
        }
    }
}

fn brightness(p: &::image::Rgb<f32>) -> f32 {
    (p[0] + p[1] + p[2]) / 3.0
}

fn chroma(p: &::image::Rgb<f32>) -> [f32; 2] {
    let sum = (p[0] + p[1] + p[2]).max(1e-4);
    [p[0] / sum, p[1] / sum]
}

fn median(mut values: Vec<f32>) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
}

/// The dark region touching `object` that is its shadow by colour (see the module header), or
/// `None` when there is none of a plausible size.
pub fn dark_region(image: &RgbImage, object: &Mask, config: &ShadowConfig) -> Option<Mask> {
    let area = object.count();
    if area == 0 {
        return None;
    }
    let radius = (area as f32 / std::f32::consts::PI).sqrt();
    let band_px = (config.band * radius).round().max(2.0) as u32;
    let band = object.dilated(band_px).difference(object);
    let ground = object
        .dilated(2 * band_px)
        .difference(&object.dilated(band_px));
    let (mut levels, mut rs, mut gs) = (Vec::new(), Vec::new(), Vec::new());
    for (x, y, p) in image.enumerate_pixels() {
        if ground.get(x as i64, y as i64) {
            levels.push(brightness(p));
            let c = chroma(p);
            rs.push(c[0]);
            gs.push(c[1]);
        }
    }
    let level = median(levels)?;
    let ground_chroma = [median(rs)?, median(gs)?];
    let (w, h) = image.dimensions();
    let dark = Mask::from_fn(w, h, |x, y| {
        if !band.get(x as i64, y as i64) {
            return false;
        }
        let p = image.get_pixel(x, y);
        let c = chroma(p);
        brightness(p) <= config.darker_than * level
            && (c[0] - ground_chroma[0])
                .abs()
                .max((c[1] - ground_chroma[1]).abs())
                <= config.max_chroma_shift
    });
    // One-pixel specks and seams go; what remains must touch the object.
    let dark = dark.eroded(1).dilated(1);
    let touching = object.dilated(2);
    let shadow = connected_touching(&dark, &touching);
    let share = shadow.count() as f32 / area as f32;
    (share >= config.min_share && share <= config.max_share).then_some(shadow)
}

/// The 4-connected components of `region` that meet `seed`.
fn connected_touching(region: &Mask, seed: &Mask) -> Mask {
    let (w, h) = region.dimensions();
    let mut out = Mask::new(w, h);
    let mut stack: Vec<(u32, u32)> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if region.get(x as i64, y as i64) && seed.get(x as i64, y as i64) {
                stack.push((x, y));
            }
        }
    }
    while let Some((x, y)) = stack.pop() {
        if out.get(x as i64, y as i64) || !region.get(x as i64, y as i64) {
            continue;
        }
        out.set(x, y, true);
        for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx >= 0 && ny >= 0 && nx < w as i64 && ny < h as i64 {
                stack.push((nx as u32, ny as u32));
            }
        }
    }
    out
}

/// The object's shadow on the source view: the segmenter's answer to a prompt on the dark
/// region, kept within 3 px of it, else the dark region; `None` without a dark region.
pub fn shadow_of(
    image: &RgbImage,
    object: &Mask,
    prepared: &dyn PreparedImage,
    config: &ShadowConfig,
) -> Result<Option<Mask>, SegmentError> {
    let Some(dark) = dark_region(image, object, config) else {
        return Ok(None);
    };
    let Some(bbox) = dark.bounding_box() else {
        return Ok(None);
    };
    // The dark pixel deepest inside the region is a point surely on the shadow.
    let inner = deepest_point(&dark);
    let mut prompt = SegmentPrompt {
        positive: vec![[inner.0 as f32 + 0.5, inner.1 as f32 + 0.5]],
        bbox: Some(bbox.prompt_box()),
        ..SegmentPrompt::default()
    };
    let object_point = deepest_point(object);
    prompt
        .negative
        .push([object_point.0 as f32 + 0.5, object_point.1 as f32 + 0.5]);
    let answer = prepared.segment(&prompt)?;
    let near = dark.dilated(3);
    let kept = answer.intersection(&near).difference(object);
    let mostly_object = answer.intersection(object).count() * 2 > answer.count();
    Ok(Some(if kept.count() * 2 < dark.count() || mostly_object {
        dark
    } else {
        kept
    }))
}

/// The pixel of `mask` farthest from its edge (by repeated erosion).
fn deepest_point(mask: &Mask) -> (u32, u32) {
    let mut current = mask.clone();
    loop {
        let next = current.eroded(1);
        if next.is_empty() {
            break;
        }
        current = next;
    }
    let (w, _) = current.dimensions();
    current
        .as_slice()
        .iter()
        .position(|&m| m)
        .map_or((0, 0), |i| (i as u32 % w, i as u32 / w))
}

#[cfg(test)]
mod tests;
