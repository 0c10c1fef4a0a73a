//! Rendering a trained model to image files and scoring image folders.
//!
//! `camera_path` interpolates a smooth camera path through a scene's poses (positions
//! linearly, rotations by quaternion slerp, between consecutive views in name order), for
//! videos of novel views. `evaluate_folders` pairs renders with ground truth by file stem and
//! scores them with `crate::eval`'s metrics, full image and inside the mask's bounding box.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, UnitQuaternion};
use serde::Serialize;

use crate::eval::{self, MetricError};
use crate::image::{ImageIoError, load_mask, load_rgb};
use crate::scene::Pose;

/// `frames` poses evenly spaced along the polyline through `poses`.
pub fn camera_path(poses: &[Pose], frames: usize) -> Vec<Pose> {
    if poses.is_empty() || frames == 0 {
        return Vec::new();
    }
    if poses.len() == 1 {
        return vec![poses[0]; frames];
    }
    let segments = poses.len() - 1;
    (0..frames)
        .map(|f| {
            let s = if frames == 1 {
                0.0
            } else {
                f as f64 / (frames - 1) as f64 * segments as f64
            };
            let i = (s.floor() as usize).min(segments - 1);
            let t = s - i as f64;
            let (a, b) = (&poses[i], &poses[i + 1]);
            let qa = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&a.rotation));
            let qb = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&b.rotation));
            let q = qa
                .try_slerp(&qb, t, 1e-9)
                .unwrap_or(if t < 0.5 { qa } else { qb });
            Pose {
                rotation: q.to_rotation_matrix().into_inner(),
                translation: a.translation * (1.0 - t) + b.translation * t,
            }
        })
        .collect()
}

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
    #[error(transparent)]
    Image(#[from] ImageIoError),
    #[error("{render}: {source}")]
    Metric {
        render: PathBuf,
        source: MetricError,
    },
}

/// Scores of one image.
#[derive(Clone, Debug, Serialize)]
pub struct ImageScore {
    pub name: String,
    pub psnr: f64,
    pub ssim: f64,
    /// Inside the bounding box of the image's mask, when a mask was given and is non-empty.
    pub bbox_psnr: Option<f64>,
    pub bbox_ssim: Option<f64>,
}

/// Per-image scores and their means (protocols: full image; bbox of the mask).
#[derive(Clone, Debug, Serialize)]
pub struct FolderScores {
    pub protocol: &'static str,
    pub images: Vec<ImageScore>,
    pub mean_psnr: f64,
    pub mean_ssim: f64,
    pub mean_bbox_psnr: Option<f64>,
    pub mean_bbox_ssim: Option<f64>,
}

fn files_by_stem(dir: &Path) -> Result<BTreeMap<String, PathBuf>, EvalError> {
    let entries = std::fs::read_dir(dir).map_err(|source| EvalError::List {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = BTreeMap::new();
    for e in entries.flatten() {
        let p = e.path();
        let is_image = p
            .extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| matches!(x.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"));
        if p.is_file()
            && is_image
            && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
        {
            out.insert(stem.to_string(), p);
        }
    }
    Ok(out)
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Scores every render in `renders` against the same-named image in `gt` (any extension),
/// and inside the bounding box of the same-named mask in `masks` when given.
pub fn evaluate_folders(
    renders: &Path,
    gt: &Path,
    masks: Option<&Path>,
) -> Result<FolderScores, EvalError> {
    let rendered = files_by_stem(renders)?;
    if rendered.is_empty() {
        return Err(EvalError::NoRenders(renders.to_path_buf()));
    }
    let truth = files_by_stem(gt)?;
    let mask_files = masks.map(files_by_stem).transpose()?.unwrap_or_default();
    let mut images = Vec::new();
    for (stem, path) in &rendered {
        let gt_path = truth
            .get(stem)
            .ok_or_else(|| EvalError::MissingGroundTruth {
                render: path.clone(),
                gt_dir: gt.to_path_buf(),
            })?;
        let a = load_rgb(path)?;
        let b = load_rgb(gt_path)?;
        let metric = |source| EvalError::Metric {
            render: path.clone(),
            source,
        };
        let psnr = eval::psnr(&a, &b).map_err(metric)?;
        let ssim = eval::ssim(&a, &b).map_err(metric)?;
        let (mut bbox_psnr, mut bbox_ssim) = (None, None);
        if let Some(mp) = mask_files.get(stem) {
            let mask = load_mask(mp, Some(a.dimensions()))?;
            if let Some(bbox) = mask.bounding_box() {
                bbox_psnr = Some(eval::psnr_in_box(&a, &b, &bbox).map_err(metric)?);
                // SSIM needs an 11×11 window: tiny boxes get no SSIM rather than an error.
                bbox_ssim = eval::ssim_in_box(&a, &b, &bbox).ok();
            }
        }
        images.push(ImageScore {
            name: stem.clone(),
            psnr,
            ssim,
            bbox_psnr,
            bbox_ssim,
        });
    }
    Ok(FolderScores {
        protocol: "full image; bbox = bounding box of the view's mask (min/max x, y)",
        mean_psnr: mean(images.iter().map(|s| s.psnr)).unwrap_or(f64::NAN),
        mean_ssim: mean(images.iter().map(|s| s.ssim)).unwrap_or(f64::NAN),
        mean_bbox_psnr: mean(images.iter().filter_map(|s| s.bbox_psnr)),
        mean_bbox_ssim: mean(images.iter().filter_map(|s| s.bbox_ssim)),
        images,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{Mask, RgbImage, save_mask, save_rgb};
    use nalgebra::{Point3, Vector3};

    #[test]
    fn path_passes_through_its_key_poses() {
        let up = Vector3::new(0.0, -1.0, 0.0);
        let poses: Vec<Pose> = (0..3)
            .map(|i| Pose::look_at(Point3::new(i as f64, 0.0, -3.0), Point3::origin(), up))
            .collect();
        let path = camera_path(&poses, 5);
        assert_eq!(path.len(), 5);
        assert!((path[0].translation - poses[0].translation).norm() < 1e-12);
        assert!((path[2].translation - poses[1].translation).norm() < 1e-12);
        assert!((path[4].rotation - poses[2].rotation).norm() < 1e-9);
        assert!((path[1].translation.x - 0.5).abs() < 1e-12);
    }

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
        std::fs::remove_file(g.join("a.png")).unwrap();
        let err = evaluate_folders(&r, &g, None).unwrap_err().to_string();
        assert!(err.contains("a.png"), "{err}");
    }
}
