//! The image side of a scene folder: which image folder to use, the images in it, their common
//! size, and the masks beside them.
//!
//! Folder choice: the caller's choice (`LoadOptions::image_folder`) if given, else the first of
//! `images_4`, `images_8`, `images_2`, `images` that exists. `images_4` comes first because it is
//! the resolution SPIn-NeRF and most removal papers evaluate at (1008×567); LLFF's forward-facing
//! scenes usually ship `images_8` (504×378), the NeRF paper's resolution, next.
//!
//! Masks live in `<image folder>/label/` under the image's own file name, or the same stem with
//! `.png` (JPEG photos usually come with PNG masks).

use std::path::{Path, PathBuf};

use super::SceneError;

/// Image folders tried, in order, when the caller names none.
pub const IMAGE_FOLDER_PREFERENCE: [&str; 4] = ["images_4", "images_8", "images_2", "images"];

/// Sub-folder of the image folder holding removal masks.
pub const MASK_FOLDER: &str = "label";

/// Sub-folder whose presence marks the SPIn-NeRF layout (masks of the test views).
pub const SPINNERF_TEST_MASK_FOLDER: &str = "test_label";

const IMAGE_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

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

pub fn is_image_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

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

/// Width and height of an image file, read from its header only.
pub fn image_size(path: &Path) -> Result<(u32, u32), SceneError> {
    ::image::image_dimensions(path).map_err(|source| {
        SceneError::Image(crate::image::ImageIoError::Read {
            path: path.to_path_buf(),
            source,
        })
    })
}

/// The size shared by all `paths`; the first file that differs is named in the error.
pub fn common_size(paths: &[PathBuf]) -> Result<(u32, u32), SceneError> {
    let Some(first) = paths.first() else {
        return Err(SceneError::invalid(".", "no images to size"));
    };
    let expected = image_size(first)?;
    for path in &paths[1..] {
        let actual = image_size(path)?;
        if actual != expected {
            return Err(SceneError::MixedImageSizes {
                path: path.clone(),
                expected_w: expected.0,
                expected_h: expected.1,
                actual_w: actual.0,
                actual_h: actual.1,
            });
        }
    }
    Ok(expected)
}

/// The mask of image `name` in `image_dir/label/`, if there is one.
pub fn find_mask(image_dir: &Path, name: &str) -> Option<PathBuf> {
    let dir = image_dir.join(MASK_FOLDER);
    let same_name = dir.join(name);
    if same_name.is_file() {
        return Some(same_name);
    }
    let png = dir.join(Path::new(name).with_extension("png"));
    png.is_file().then_some(png)
}

/// Checks a mask file has the images' size (header only).
pub fn check_mask_size(path: &Path, expected: (u32, u32)) -> Result<(), SceneError> {
    let actual = image_size(path)?;
    if actual != expected {
        return Err(SceneError::MaskSize {
            path: path.to_path_buf(),
            expected_w: expected.0,
            expected_h: expected.1,
            actual_w: actual.0,
            actual_h: actual.1,
        });
    }
    Ok(())
}
