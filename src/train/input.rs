//! What both trainers train on: posed views held in memory (images, cameras, poses, optional
//! ignore masks) and the scene's sparse points. Nothing here reads files, so `homer train` can
//! hand over views read from disk and the removal pipeline its inpainted views alike
//! (`scene_input` builds them from a scene). The checks every trainer needs (image and mask
//! sizes against the camera) are here; each trainer checks on top what its renderer supports.

use crate::image::{Mask, RgbImage};
use crate::scene::{Camera, Pose};

/// One posed image to train on (or to evaluate against).
#[derive(Clone, Debug)]
pub struct TrainView {
    pub name: String,
    pub image: RgbImage,
    pub camera: Camera,
    pub cam_to_world: Pose,
    /// Pixels to ignore (set = ignored), e.g. the removed objects' masks.
    pub ignore: Option<Mask>,
    /// Pixels whose target is a fill rather than a photograph (the removal's inpainted
    /// region), which a trainer's `mask_loss` may train differently (`eval::lpips_loss`).
    pub filled: Option<Mask>,
    pub near_far: Option<(f64, f64)>,
}

/// Views plus the scene's sparse points (position, RGB in [0, 1]), possibly none.
#[derive(Clone, Debug, Default)]
pub struct TrainInput {
    pub views: Vec<TrainView>,
    pub points: Vec<([f32; 3], [f32; 3])>,
}

/// Training input that no trainer can use.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("no training views")]
    NoViews,
    #[error("{images} replacement images for {views} views")]
    ImageCount { views: usize, images: usize },
    #[error("{masks} masks to ignore for {views} views")]
    MaskCount { views: usize, masks: usize },
    #[error("view {view}: image is {image_w}×{image_h} but its camera is {camera_w}×{camera_h}")]
    ImageSize {
        view: String,
        image_w: u32,
        image_h: u32,
        camera_w: u32,
        camera_h: u32,
    },
    #[error("view {view}: ignore mask is {mask_w}×{mask_h}, image is {image_w}×{image_h}")]
    MaskSize {
        view: String,
        mask_w: u32,
        mask_h: u32,
        image_w: u32,
        image_h: u32,
    },
}

impl TrainView {
    /// The image is as large as its camera, and the ignore mask (if any) as the image.
    pub fn check_sizes(&self) -> Result<(), InputError> {
        let (w, h) = self.image.dimensions();
        if (w, h) != (self.camera.width, self.camera.height) {
            return Err(InputError::ImageSize {
                view: self.name.clone(),
                image_w: w,
                image_h: h,
                camera_w: self.camera.width,
                camera_h: self.camera.height,
            });
        }
        self.ignore
            .iter()
            .chain(&self.filled)
            .try_for_each(|m| self.check_mask(m))
    }

    /// `mask` is as large as the image.
    fn check_mask(&self, mask: &Mask) -> Result<(), InputError> {
        let (w, h) = self.image.dimensions();
        if mask.dimensions() == (w, h) {
            return Ok(());
        }
        Err(InputError::MaskSize {
            view: self.name.clone(),
            mask_w: mask.width(),
            mask_h: mask.height(),
            image_w: w,
            image_h: h,
        })
    }
}

impl TrainInput {
    /// At least one view.
    pub fn check_views(&self) -> Result<(), InputError> {
        if self.views.is_empty() {
            return Err(InputError::NoViews);
        }
        Ok(())
    }

    /// Swaps in replacement images (e.g. `homer remove`'s inpainted views, `Removal::fill.images`,
    /// in the same view order), keeping cameras and poses; every size must match its camera.
    pub fn replace_images(&mut self, images: Vec<RgbImage>) -> Result<(), InputError> {
        if images.len() != self.views.len() {
            return Err(InputError::ImageCount {
                views: self.views.len(),
                images: images.len(),
            });
        }
        for (view, image) in self.views.iter_mut().zip(images) {
            view.image = image;
            view.check_sizes()?;
        }
        Ok(())
    }

    /// Also ignores `masks[v]` in view v (united with what each view ignores already).
    pub fn ignore_also(&mut self, masks: &[Mask]) -> Result<(), InputError> {
        if masks.len() != self.views.len() {
            return Err(InputError::MaskCount {
                views: self.views.len(),
                masks: masks.len(),
            });
        }
        for (view, mask) in self.views.iter().zip(masks) {
            view.check_mask(mask)?;
        }
        for (view, mask) in self.views.iter_mut().zip(masks) {
            view.ignore = match view.ignore.take() {
                Some(ignored) => Some(ignored.union(mask)),
                // Nothing to ignore stays nothing, so a trainer keeps its unmasked path.
                None if mask.is_empty() => None,
                None => Some(mask.clone()),
            };
        }
        Ok(())
    }

    /// [`Self::replace_images`] with fills: `filled[v]` marks the pixels of `images[v]` that
    /// are a fill, not a photograph.
    pub fn replace_with_fills(
        &mut self,
        images: Vec<RgbImage>,
        filled: Vec<Mask>,
    ) -> Result<(), InputError> {
        if filled.len() != self.views.len() {
            return Err(InputError::ImageCount {
                views: self.views.len(),
                images: filled.len(),
            });
        }
        for (view, mask) in self.views.iter_mut().zip(filled) {
            view.filled = Some(mask);
        }
        self.replace_images(images)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A `w × h` pinhole view at the origin, black, with no mask or bounds.
    pub(crate) fn view(w: u32, h: u32) -> TrainView {
        TrainView {
            name: "v.png".into(),
            image: RgbImage::new(w, h),
            camera: Camera::pinhole(1, w, h, 10.0, 10.0, w as f64 / 2.0, h as f64 / 2.0),
            cam_to_world: Pose::identity(),
            ignore: None,
            filled: None,
            near_far: None,
        }
    }

    #[test]
    fn replacement_images_must_match_count_and_size() {
        let mut input = TrainInput {
            views: vec![view(8, 6), view(8, 6)],
            points: Vec::new(),
        };
        assert!(matches!(
            input.replace_images(vec![RgbImage::new(8, 6)]),
            Err(InputError::ImageCount { .. })
        ));
        let err = input
            .replace_images(vec![RgbImage::new(8, 6), RgbImage::new(4, 4)])
            .unwrap_err()
            .to_string();
        assert!(err.contains("4×4") && err.contains("8×6"), "{err}");
        let mut white = RgbImage::new(8, 6);
        white.pixels_mut().for_each(|p| *p = ::image::Rgb([1.0; 3]));
        input.replace_images(vec![white.clone(), white]).unwrap();
        assert_eq!(input.views[1].image.get_pixel(3, 3)[0], 1.0);
    }

    #[test]
    fn a_mask_must_be_the_size_of_its_image() {
        let mut v = view(8, 6);
        v.ignore = Some(Mask::new(8, 5));
        let err = v.check_sizes().unwrap_err().to_string();
        assert!(err.contains("8×5") && err.contains("8×6"), "{err}");
    }

    #[test]
    fn more_pixels_to_ignore_unite_with_those_already_ignored() {
        let mut input = TrainInput {
            views: vec![view(8, 6), view(8, 6)],
            points: Vec::new(),
        };
        input.views[0].ignore = Some(Mask::from_fn(8, 6, |x, _| x == 0));
        let more = vec![
            Mask::from_fn(8, 6, |_, y| y == 5),
            Mask::from_fn(8, 6, |x, y| x == 2 && y == 2),
        ];
        input
            .ignore_also(&[Mask::new(8, 6), Mask::new(8, 6)])
            .unwrap();
        assert_eq!(
            input.views[1].ignore, None,
            "nothing to ignore adds no mask"
        );
        input.ignore_also(&more).unwrap();
        let first = input.views[0].ignore.as_ref().unwrap();
        assert_eq!(first.count(), 6 + 8 - 1);
        assert!(first.get(0, 0) && first.get(7, 5) && !first.get(3, 3));
        assert_eq!(input.views[1].ignore.as_ref(), Some(&more[1]));
        assert!(matches!(
            input.ignore_also(&more[..1]),
            Err(InputError::MaskCount { .. })
        ));
        let wrong = vec![Mask::new(8, 5), Mask::new(8, 6)];
        assert!(matches!(
            input.ignore_also(&wrong),
            Err(InputError::MaskSize { .. })
        ));
    }
}
