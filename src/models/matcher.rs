//! The `Matcher` trait: point correspondences between two images, the input of HoMM's
//! homography estimation.
//!
//! Coordinates are continuous pixels of the full-resolution images given (pixel centres at
//! integer + 0.5), whatever resolution an implementation works at internally, so
//! `geometry::estimate_homography` can consume them directly.

use std::path::PathBuf;

use crate::image::RgbImage;

pub use crate::geometry::Match;

#[derive(Debug, thiserror::Error)]
pub enum MatcherError {
    #[error("matcher weights not found at {path}: {hint}")]
    WeightsMissing { path: PathBuf, hint: String },
    #[error("cannot read matcher weights {path}: {message}")]
    BadWeights { path: PathBuf, message: String },
    #[error("image too small for matching: {width}×{height} (at least {min}×{min} needed)")]
    ImageTooSmall { width: u32, height: u32, min: u32 },
    #[error("matcher failed: {0}")]
    Inference(String),
}

pub trait Matcher: Send + Sync {
    /// A short name for logs and run reports.
    fn name(&self) -> &str;
    /// Correspondences from `a` to `b`, best first is not required.
    fn match_pair(&self, a: &RgbImage, b: &RgbImage) -> Result<Vec<Match>, MatcherError>;
}

/// Per-image results kept for the last few images a matcher saw, keyed by the pixels' content.
///
/// HoMM matches view pairs (0,1), (1,2), ...: every view but the ends appears in two pairs, so
/// remembering the last images' features halves the detection work without changing the
/// `Matcher` interface. Content keys (not addresses) make a stale hit impossible in practice.
#[derive(Debug)]
pub struct FeatureCache<F> {
    capacity: usize,
    entries: std::sync::Mutex<std::collections::VecDeque<(u64, std::sync::Arc<F>)>>,
}

impl<F> FeatureCache<F> {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            entries: std::sync::Mutex::new(std::collections::VecDeque::new()),
        }
    }

    /// The cached value for `image`, or `compute(image)` stored for next time.
    pub fn get_or_compute<E>(
        &self,
        image: &RgbImage,
        compute: impl FnOnce(&RgbImage) -> Result<F, E>,
    ) -> Result<std::sync::Arc<F>, E> {
        let key = image_fingerprint(image);
        if let Ok(entries) = self.entries.lock()
            && let Some((_, value)) = entries.iter().find(|(k, _)| *k == key)
        {
            return Ok(value.clone());
        }
        let value = std::sync::Arc::new(compute(image)?);
        if self.capacity > 0
            && let Ok(mut entries) = self.entries.lock()
        {
            if entries.len() >= self.capacity {
                entries.pop_front();
            }
            entries.push_back((key, value.clone()));
        }
        Ok(value)
    }
}

/// A 64-bit hash of an image's size and every channel's bits (FNV-1a over 64-bit words).
pub fn image_fingerprint(image: &RgbImage) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut mix = |v: u64| {
        h ^= v;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    mix(((image.width() as u64) << 32) | image.height() as u64);
    for pair in image.as_raw().chunks(2) {
        let lo = pair[0].to_bits() as u64;
        let hi = pair.get(1).map_or(0, |v| v.to_bits() as u64);
        mix(lo | (hi << 32));
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cache_reuses_results_for_equal_content_only() {
        let cache = FeatureCache::new(2);
        let calls = std::cell::Cell::new(0);
        let img = |v: f32| RgbImage::from_pixel(4, 3, ::image::Rgb([v, 0.0, 0.0]));
        let compute = |i: &RgbImage| -> Result<f32, ()> {
            calls.set(calls.get() + 1);
            Ok(i.get_pixel(0, 0).0[0])
        };
        assert_eq!(*cache.get_or_compute(&img(0.1), compute).unwrap(), 0.1);
        assert_eq!(*cache.get_or_compute(&img(0.1), compute).unwrap(), 0.1);
        assert_eq!(calls.get(), 1);
        assert_eq!(*cache.get_or_compute(&img(0.2), compute).unwrap(), 0.2);
        assert_eq!(*cache.get_or_compute(&img(0.3), compute).unwrap(), 0.3);
        assert_eq!(calls.get(), 3);
        // 0.1 was evicted (capacity 2).
        cache.get_or_compute(&img(0.1), compute).unwrap();
        assert_eq!(calls.get(), 4);
        assert_ne!(
            image_fingerprint(&img(0.1)),
            image_fingerprint(&RgbImage::from_pixel(3, 4, ::image::Rgb([0.1, 0.0, 0.0])))
        );
    }
}
