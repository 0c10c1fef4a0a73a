//! The one error type of scene I/O. Every variant names the file it is about, because a scene
//! folder holds dozens of files and "invalid data" without a path sends the user hunting.

use std::path::PathBuf;

use crate::fsutil::WriteError;
use crate::image::ImageIoError;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Image(#[from] ImageIoError),
    /// A text file (COLMAP `.txt`, `split.json`, `transforms.json`) that does not parse.
    #[error("{path}, line {line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A binary file (COLMAP `.bin`, `.npy`) that is truncated or corrupt.
    #[error("{path}, byte {offset}: {message}")]
    Corrupt {
        path: PathBuf,
        offset: u64,
        message: String,
    },
    #[error("{path}: camera {camera_id} ({model}) needs {expected} parameters, found {found}")]
    ParamCount {
        path: PathBuf,
        camera_id: u32,
        model: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("{path}: image `{image}` refers to unknown camera {camera_id}")]
    UnknownCamera {
        path: PathBuf,
        image: String,
        camera_id: u32,
    },
    #[error("{path}: image `{image}` does not exist in {image_dir}")]
    MissingImage {
        path: PathBuf,
        image: String,
        image_dir: PathBuf,
    },
    #[error(
        "{path}: image is {actual_w}×{actual_h}, but {first} (the first view) is \
         {expected_w}×{expected_h}; homer refuses views of another size rather than guess whether \
         they were scaled or cropped: resize or remove this view"
    )]
    MixedImageSizes {
        path: PathBuf,
        first: PathBuf,
        expected_w: u32,
        expected_h: u32,
        actual_w: u32,
        actual_h: u32,
    },
    #[error(
        "{path}: images are {image_w}×{image_h} but the camera is {camera_w}×{camera_h}; \
         the aspect ratios disagree, so the intrinsics cannot be scaled to the images"
    )]
    AspectMismatch {
        path: PathBuf,
        image_w: u32,
        image_h: u32,
        camera_w: u64,
        camera_h: u64,
    },
    #[error("{path}: {poses} poses for {images} images in {image_dir}")]
    PoseCount {
        path: PathBuf,
        poses: usize,
        images: usize,
        image_dir: PathBuf,
    },
    /// Anything else wrong with a file's content, said in words.
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl SceneError {
    pub(crate) fn read(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SceneError::Read {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        SceneError::Invalid {
            path: path.into(),
            message: message.into(),
        }
    }
}
