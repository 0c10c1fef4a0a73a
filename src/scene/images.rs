//! The image side of a scene folder: which image folder to use, the images in it, their common
//! size, and the masks beside them.
//!
//! Folder choice: the caller's choice (`LoadOptions::image_folder`) if given, else the first of
//! `images_4`, `images_8`, `images_2`, `images` that exists. `images_4` comes first because it is
//! the resolution SPIn-NeRF and most removal papers evaluate at (1008×567); LLFF's forward-facing
//! scenes usually ship `images_8` (504×378), the NeRF paper's resolution, next.
//!
//! Masks live in `<image folder>/label/` (the objects to remove) and, in the SPIn-NeRF layout,
//! `<image folder>/test_label/` (where the object stood in the object-free test views); how a
//! folder's files are paired with the views (by name, else by sorted order for numbered names) and
//! how near sizes are fitted is `image::pairing`'s, the one rule for every mask folder.

use std::path::{Path, PathBuf};

use super::SceneError;
use crate::image::{ImageInfo, MaskPairing, MaskTarget, pair_masks};

/// Image folders tried, in order, when the caller names none.
pub const IMAGE_FOLDER_PREFERENCE: [&str; 4] = ["images_4", "images_8", "images_2", "images"];

/// Sub-folder of the image folder holding removal masks.
pub const MASK_FOLDER: &str = "label";

/// Sub-folder whose presence marks the SPIn-NeRF layout (masks of the test views).
pub const SPINNERF_TEST_MASK_FOLDER: &str = "test_label";

/// Picks the image folder under `root`.
pub fn choose_image_dir(root: &Path, requested: Option<&str>) -> Result<PathBuf, SceneError> {
    if let Some(name) = requested {
        let dir = root.join(name);
        if !dir.is_dir() {
            return Err(SceneError::invalid(
                &dir,
                "the requested image folder does not exist",
            ));
        }
        return Ok(dir);
    }
    IMAGE_FOLDER_PREFERENCE
        .iter()
        .map(|name| root.join(name))
        .find(|dir| dir.is_dir())
        .ok_or_else(|| {
            SceneError::invalid(
                root,
                format!(
                    "no image folder: expected one of {}",
                    IMAGE_FOLDER_PREFERENCE.join(", ")
                ),
            )
        })
}

pub use crate::image::is_image_file;

/// The image file names directly in `dir`, sorted (byte order, as LLFF and SPIn-NeRF sort).
pub fn list_images(dir: &Path) -> Result<Vec<String>, SceneError> {
    let entries = std::fs::read_dir(dir).map_err(|e| SceneError::read(dir, e))?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| SceneError::read(dir, e))?;
        let path = entry.path();
        if path.is_file() && is_image_file(&path) {
            match entry.file_name().into_string() {
                Ok(name) => names.push(name),
                Err(name) => {
                    return Err(SceneError::invalid(
                        dir,
                        format!("image file name {name:?} is not valid UTF-8"),
                    ));
                }
            }
        }
    }
    names.sort();
    Ok(names)
}

/// Width and height of an image file as loaded (EXIF orientation applied), read from its header
/// and metadata only.
pub fn image_size(path: &Path) -> Result<(u32, u32), SceneError> {
    Ok(crate::image::image_info(path)?.size)
}

/// The size shared by all `paths` and each file's header facts; the first file that differs is
/// named in the error. Views of another size are refused rather than resized: a different size
/// may as well be a crop as a scale, and resizing a crop would silently break its intrinsics.
pub fn common_size(paths: &[PathBuf]) -> Result<((u32, u32), Vec<ImageInfo>), SceneError> {
    let Some(first) = paths.first() else {
        return Err(SceneError::invalid(".", "no images to size"));
    };
    let infos = paths
        .iter()
        .map(|p| crate::image::image_info(p))
        .collect::<Result<Vec<_>, _>>()?;
    let expected = infos[0].size;
    if let Some((path, info)) = paths.iter().zip(&infos).find(|(_, i)| i.size != expected) {
        return Err(SceneError::MixedImageSizes {
            path: path.clone(),
            first: first.clone(),
            expected_w: expected.0,
            expected_h: expected.1,
            actual_w: info.size.0,
            actual_h: info.size.1,
        });
    }
    Ok((expected, infos))
}

/// Pairs the masks of `image_dir/<folder>` (if that folder exists) with `targets`.
pub fn pair_mask_folder(
    image_dir: &Path,
    folder: &str,
    targets: &[MaskTarget<'_>],
) -> Result<Option<MaskPairing>, SceneError> {
    let dir = image_dir.join(folder);
    if !dir.is_dir() {
        return Ok(None);
    }
    Ok(Some(pair_masks(&dir, targets)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_by_name_then_png_stem_and_sorted_listing() {
        let dir = tempfile::tempdir().unwrap();
        let images = dir.path().join("images");
        std::fs::create_dir_all(images.join(MASK_FOLDER)).unwrap();
        for name in ["b.JPG", "a.jpg", "c.png", "notes.txt"] {
            std::fs::write(images.join(name), b"").unwrap();
        }
        assert_eq!(
            list_images(&images).unwrap(),
            vec!["a.jpg", "b.JPG", "c.png"]
        );
        let names = ["a.jpg", "b.JPG", "c.png"];
        let targets: Vec<MaskTarget<'_>> = names
            .iter()
            .map(|name| MaskTarget { name, size: (4, 3) })
            .collect();
        for name in ["a.png", "c.png"] {
            crate::image::save_mask(
                &crate::image::Mask::new(4, 3),
                &images.join(MASK_FOLDER).join(name),
            )
            .unwrap();
        }
        let pairing = pair_mask_folder(&images, MASK_FOLDER, &targets)
            .unwrap()
            .unwrap();
        assert_eq!(
            pairing.masks,
            vec![
                Some(images.join("label/a.png")),
                None,
                Some(images.join("label/c.png"))
            ]
        );
        assert!(
            pair_mask_folder(&images, SPINNERF_TEST_MASK_FOLDER, &targets)
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn folder_preference_and_missing_folder() {
        let dir = tempfile::tempdir().unwrap();
        let err = choose_image_dir(dir.path(), None).unwrap_err().to_string();
        assert!(
            err.contains("images_4, images_8, images_2, images"),
            "{err}"
        );
        for name in ["images", "images_2", "images_8"] {
            std::fs::create_dir_all(dir.path().join(name)).unwrap();
        }
        assert_eq!(
            choose_image_dir(dir.path(), None).unwrap(),
            dir.path().join("images_8")
        );
        assert_eq!(
            choose_image_dir(dir.path(), Some("images")).unwrap(),
            dir.path().join("images")
        );
    }
}
