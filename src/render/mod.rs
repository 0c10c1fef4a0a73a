//! Rendering a trained model to image files and scoring image folders.
//!
//! `path` generates camera paths for videos of novel views (through the poses, LLFF's spiral, an
//! ellipse), `path_file` reads and writes them as nerfstudio's camera-path JSON. `evaluate_folders` pairs renders with ground truth by file stem, and
//! with masks as `image::pairing` pairs every mask folder (by name, else by sorted order for
//! numbered names such as SPIn-NeRF's `out_00001.png`; near sizes resized), and scores them with
//! `crate::eval::protocol`, full image and inside the mask's box. [`outputs`] says which images a
//! render writes, [`depth`] how its depth maps are written.

pub mod depth;
pub mod outputs;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::eval::{EvalScores, PerceptualModels, ScoreError, ViewPair, score_views};
use crate::image::{ImageIoError, MaskTarget, is_image_file, load_mask, load_rgb, pair_masks};

pub mod path;
pub mod path_file;

pub use path::{PathKind, interp as camera_path};
pub use path_file::{CameraPath, PathFileError, PathFrame};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("cannot list {path}: {source}")]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("no PNG renders in {0}")]
    NoRenders(PathBuf),
    #[error("render {render} has no ground truth with the same name in {gt_dir}")]
    MissingGroundTruth { render: PathBuf, gt_dir: PathBuf },
    #[error(
        "render {render} has no mask with the same name in {mask_dir} (masks are paired by \
         name, or by sorted order when all are numbered like out_00001.png, one per render)"
    )]
    MissingMask { render: PathBuf, mask_dir: PathBuf },
    #[error("render {render} is {rw}×{rh}, its ground truth {gt} is {gw}×{gh}")]
    SizeMismatch {
        render: PathBuf,
        gt: PathBuf,
        rw: u32,
        rh: u32,
        gw: u32,
        gh: u32,
    },
    #[error(transparent)]
    Image(#[from] ImageIoError),
    #[error(transparent)]
    Score(#[from] ScoreError),
}

/// Per-image scores and their means, full image and bbox, with LPIPS/FID when loaded.
pub type FolderScores = EvalScores;

fn files_by_stem(dir: &Path) -> Result<BTreeMap<String, PathBuf>, EvalError> {
    let entries = std::fs::read_dir(dir).map_err(|source| EvalError::List {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = BTreeMap::new();
    for e in entries.flatten() {
        let p = e.path();
        if p.is_file()
            && is_image_file(&p)
            && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
        {
            out.insert(stem.to_string(), p);
        }
    }
    Ok(out)
}

/// PSNR and SSIM of every render in `renders` against the same-named image in `gt` (any
/// extension), and inside the bounding box of the same-named mask in `masks` when given.
pub fn evaluate_folders(
    renders: &Path,
    gt: &Path,
    masks: Option<&Path>,
) -> Result<FolderScores, EvalError> {
    evaluate_folders_with(renders, gt, masks, &PerceptualModels::none(), false)
}

/// [`evaluate_folders`] with the perceptual metrics `models` holds (the `eval::protocol`
/// scores). Every render needs a ground truth of the same name and size, and, when `masks` is
/// given, a mask (paired by `image::pairing`: same name, else sorted order for a numbered folder
/// of one mask per render; within 2 % of the render's size it is resized). Errors name the files.
pub fn evaluate_folders_with(
    renders: &Path,
    gt: &Path,
    masks: Option<&Path>,
    models: &PerceptualModels,
    progress: bool,
) -> Result<FolderScores, EvalError> {
    let rendered = files_by_stem(renders)?;
    if rendered.is_empty() {
        return Err(EvalError::NoRenders(renders.to_path_buf()));
    }
    let truth = files_by_stem(gt)?;
    let mask_files = match masks {
        Some(dir) => {
            let names: Vec<String> = rendered
                .values()
                .map(|p| {
                    p.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                })
                .collect();
            let sizes = rendered
                .values()
                .map(|p| Ok(crate::image::image_info(p)?.size))
                .collect::<Result<Vec<_>, ImageIoError>>()?;
            let targets: Vec<MaskTarget<'_>> = names
                .iter()
                .zip(sizes)
                .map(|(name, size)| MaskTarget { name, size })
                .collect();
            Some(pair_masks(dir, &targets)?.masks)
        }
        None => None,
    };
    let mut loaded = Vec::with_capacity(rendered.len());
    for (k, (stem, path)) in rendered.iter().enumerate() {
        let gt_path = truth
            .get(stem)
            .ok_or_else(|| EvalError::MissingGroundTruth {
                render: path.clone(),
                gt_dir: gt.to_path_buf(),
            })?;
        let a = load_rgb(path)?;
        let b = load_rgb(gt_path)?;
        if a.dimensions() != b.dimensions() {
            return Err(EvalError::SizeMismatch {
                render: path.clone(),
                gt: gt_path.clone(),
                rw: a.width(),
                rh: a.height(),
                gw: b.width(),
                gh: b.height(),
            });
        }
        let mask = match (&mask_files, masks) {
            (Some(files), Some(dir)) => {
                let mp = files[k].as_ref().ok_or_else(|| EvalError::MissingMask {
                    render: path.clone(),
                    mask_dir: dir.to_path_buf(),
                })?;
                Some(load_mask(mp, Some(a.dimensions()))?)
            }
            _ => None,
        };
        loaded.push((stem.clone(), a, b, mask));
    }
    let views: Vec<ViewPair<'_>> = loaded
        .iter()
        .map(|(name, render, gt, mask)| ViewPair {
            name,
            render,
            gt,
            mask: mask.as_ref(),
        })
        .collect();
    Ok(score_views(&views, models, progress)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{Mask, RgbImage, save_mask, save_rgb};

    #[test]
    fn folders_are_paired_by_name_and_scored() {
        let dir = tempfile::tempdir().unwrap();
        let (r, g, m) = (
            dir.path().join("r"),
            dir.path().join("g"),
            dir.path().join("m"),
        );
        for d in [&r, &g, &m] {
            std::fs::create_dir_all(d).unwrap();
        }
        let gt = RgbImage::from_fn(32, 24, |x, y| {
            ::image::Rgb([x as f32 / 32.0, y as f32 / 24.0, 0.5])
        });
        let mut render = gt.clone();
        for x in 8..20 {
            for y in 4..16 {
                render.put_pixel(x, y, ::image::Rgb([0.0, 0.0, 0.0]));
            }
        }
        save_rgb(&gt, &g.join("a.png")).unwrap();
        save_rgb(&render, &r.join("a.png")).unwrap();
        save_mask(
            &Mask::from_fn(32, 24, |x, y| (8..20).contains(&x) && (4..16).contains(&y)),
            &m.join("a.png"),
        )
        .unwrap();
        let s = evaluate_folders(&r, &g, Some(&m)).unwrap();
        assert_eq!(s.images.len(), 1);
        // The damage is all inside the box: the box scores worse than the full image.
        let bbox = s.mean_bbox_psnr.unwrap();
        assert!(bbox < s.mean_psnr, "bbox {bbox}, full {}", s.mean_psnr);
        assert!(s.mean_ssim < 1.0);
        std::fs::remove_file(m.join("a.png")).unwrap();
        let err = evaluate_folders(&r, &g, Some(&m)).unwrap_err().to_string();
        assert!(err.contains("a.png") && err.contains("no mask"), "{err}");
        save_rgb(&RgbImage::new(16, 16), &g.join("b.png")).unwrap();
        save_rgb(&RgbImage::new(8, 8), &r.join("b.png")).unwrap();
        let err = evaluate_folders(&r, &g, None).unwrap_err().to_string();
        assert!(err.contains("b.png") && err.contains("8×8"), "{err}");
        std::fs::remove_file(g.join("a.png")).unwrap();
        let err = evaluate_folders(&r, &g, None).unwrap_err().to_string();
        assert!(err.contains("a.png"), "{err}");
    }
}
