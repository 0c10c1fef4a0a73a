//! Prepared images, cached per view: the segmenter's per-image work (SAM's encoder, the graph
//! cut's working image and edge weights) runs once per view, and every click after that only
//! prompts the cached result, which is what keeps the overlay within a second.
//!
//! The cache borrows the workspace's images for the server's whole life, so a prepared image
//! is a plain borrow (no copies, no self-referential structs). It keeps the `capacity` views
//! used last: a learned encoder's output is several MB per view. Propagation goes through
//! [`CachedSegmenter`], which reuses what the page already prepared (the source view at least)
//! and prepares the rest without keeping them.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::image::{Mask, RgbImage};
use crate::models::segmenter::{PreparedImage, SegmentError, SegmentPrompt, Segmenter};

type Shared<'a> = Arc<dyn PreparedImage + 'a>;

pub struct PreparedCache<'a> {
    segmenter: &'a dyn Segmenter,
    images: &'a [RgbImage],
    /// One slot per view; a slot's lock is held while that view is prepared, so two clicks on a
    /// fresh view prepare it once.
    slots: Vec<Mutex<Option<Shared<'a>>>>,
    /// Views in the cache, least recently used first.
    order: Mutex<VecDeque<usize>>,
    capacity: usize,
}

/// How a view's prepared image was obtained.
pub struct Lookup<'a> {
    pub prepared: Shared<'a>,
    /// True when it came from the cache.
    pub cached: bool,
    /// Time spent preparing now (0 when cached), milliseconds.
    pub prepare_ms: f64,
}

impl<'a> PreparedCache<'a> {
    pub fn new(segmenter: &'a dyn Segmenter, images: &'a [RgbImage], capacity: usize) -> Self {
        Self {
            segmenter,
            images,
            slots: images.iter().map(|_| Mutex::new(None)).collect(),
            order: Mutex::new(VecDeque::new()),
            capacity: capacity.max(1),
        }
    }

    /// The prepared image of view `view` (an index into the workspace's images), prepared now
    /// if it is not cached.
    pub fn get(&self, view: usize) -> Result<Lookup<'a>, SegmentError> {
        let lookup = {
            let mut slot = self.slots[view].lock().unwrap_or_else(|p| p.into_inner());
            match slot.as_ref() {
                Some(p) => Lookup {
                    prepared: p.clone(),
                    cached: true,
                    prepare_ms: 0.0,
                },
                None => {
                    let start = Instant::now();
                    let prepared: Shared<'a> =
                        Arc::from(self.segmenter.prepare(&self.images[view])?);
                    *slot = Some(prepared.clone());
                    Lookup {
                        prepared,
                        cached: false,
                        prepare_ms: start.elapsed().as_secs_f64() * 1e3,
                    }
                }
            }
        };
        self.touch(view);
        Ok(lookup)
    }

    /// The cached prepared image of `view`, without preparing.
    pub fn peek(&self, view: usize) -> Option<Shared<'a>> {
        self.slots[view]
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Number of views cached now.
    pub fn len(&self) -> usize {
        self.slots
            .iter()
            .filter(|s| s.lock().unwrap_or_else(|p| p.into_inner()).is_some())
            .count()
    }

    /// Marks `view` most recently used and drops the least recently used beyond capacity. The
    /// victims' slots are cleared after the order lock is released, so this never waits on a
    /// view being prepared while holding it.
    fn touch(&self, view: usize) {
        let victims: Vec<usize> = {
            let mut order = self.order.lock().unwrap_or_else(|p| p.into_inner());
            order.retain(|&v| v != view);
            order.push_back(view);
            let excess = order.len().saturating_sub(self.capacity);
            order.drain(..excess).collect()
        };
        for v in victims {
            *self.slots[v].lock().unwrap_or_else(|p| p.into_inner()) = None;
        }
    }

    /// Which workspace view `image` is (by address: the cache holds borrows of exactly these).
    fn view_of(&self, image: &RgbImage) -> Option<usize> {
        self.images.iter().position(|i| std::ptr::eq(i, image))
    }
}

/// The configured segmenter, reusing the cache's prepared images for the workspace's views.
pub struct CachedSegmenter<'c, 'a> {
    pub cache: &'c PreparedCache<'a>,
}

struct SharedPrepared<'a>(Shared<'a>);

impl PreparedImage for SharedPrepared<'_> {
    fn segment(&self, prompt: &SegmentPrompt) -> Result<Mask, SegmentError> {
        self.0.segment(prompt)
    }
}

impl Segmenter for CachedSegmenter<'_, '_> {
    fn name(&self) -> &str {
        self.cache.segmenter.name()
    }

    // Forwarded, not left to the trait's default: HoMM prompts propagated views with these, and
    // without them the page propagated SAM's masks with the built-in segmenter's prompts (the
    // page's masks then differed from `homer masks`' on some views).
    fn propagation_prompts(&self) -> crate::models::segmenter::PropagationPrompts {
        self.cache.segmenter.propagation_prompts()
    }

    fn prepare<'b>(
        &'b self,
        image: &'b RgbImage,
    ) -> Result<Box<dyn PreparedImage + 'b>, SegmentError> {
        if let Some(p) = self.cache.view_of(image).and_then(|v| self.cache.peek(v)) {
            return Ok(Box::new(SharedPrepared(p)));
        }
        self.cache.segmenter.prepare(image)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Counts `prepare` calls; segments as "everything inside the box".
    struct Counting(AtomicUsize);
    struct BoxOnly(u32, u32);
    impl PreparedImage for BoxOnly {
        fn segment(&self, p: &SegmentPrompt) -> Result<Mask, SegmentError> {
            let b = p.bbox.unwrap_or([0.0; 4]);
            Ok(Mask::from_fn(self.0, self.1, |x, y| {
                (x as f32 + 0.5) >= b[0]
                    && (x as f32 + 0.5) <= b[2]
                    && (y as f32 + 0.5) >= b[1]
                    && (y as f32 + 0.5) <= b[3]
            }))
        }
    }
    impl Segmenter for Counting {
        fn name(&self) -> &str {
            "counting"
        }
        fn prepare<'a>(
            &'a self,
            image: &'a RgbImage,
        ) -> Result<Box<dyn PreparedImage + 'a>, SegmentError> {
            self.0.fetch_add(1, Ordering::SeqCst);
            Ok(Box::new(BoxOnly(image.width(), image.height())))
        }
        fn propagation_prompts(&self) -> crate::models::segmenter::PropagationPrompts {
            crate::models::segmenter::PropagationPrompts {
                box_from_coarse: true,
                outside_points: 3,
                ..Default::default()
            }
        }
    }

    #[test]
    fn prepares_each_view_once_and_keeps_the_latest() {
        let images: Vec<RgbImage> = (0..4).map(|_| RgbImage::new(8, 6)).collect();
        let seg = Counting(AtomicUsize::new(0));
        let cache = PreparedCache::new(&seg, &images, 2);
        assert!(!cache.get(0).unwrap().cached);
        assert!(cache.get(0).unwrap().cached);
        cache.get(1).unwrap();
        assert_eq!(seg.0.load(Ordering::SeqCst), 2);
        cache.get(2).unwrap(); // drops view 0, the least recently used
        assert_eq!(cache.len(), 2);
        assert!(cache.peek(0).is_none() && cache.peek(1).is_some());
        assert!(!cache.get(0).unwrap().cached);
        assert_eq!(seg.0.load(Ordering::SeqCst), 4);

        // Through the Segmenter face: a cached view costs no prepare, another image one.
        let wrapped = CachedSegmenter { cache: &cache };
        let before = seg.0.load(Ordering::SeqCst);
        let prompt = SegmentPrompt {
            bbox: Some([0.0, 0.0, 4.0, 3.0]),
            ..Default::default()
        };
        assert_eq!(wrapped.segment(&images[0], &prompt).unwrap().count(), 12);
        assert_eq!(seg.0.load(Ordering::SeqCst), before);
        let copy = images[0].clone();
        wrapped.segment(&copy, &prompt).unwrap();
        assert_eq!(seg.0.load(Ordering::SeqCst), before + 1);
        assert_eq!(wrapped.name(), "counting");
        // HoMM asks the segmenter it is given how to prompt propagated views: the cache's face
        // must answer as the segmenter behind it does.
        let through = wrapped.propagation_prompts();
        assert!(through.box_from_coarse);
        assert_eq!(through.outside_points, 3);
    }
}
