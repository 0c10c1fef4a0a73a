//! Which mask file of a folder belongs to which view: the one place every reader of user masks
//! (`homer eval --masks`, a scene's `label/` and `test_label/` folders) pairs them.
//!
//! Datasets name their masks in two ways, and the rule follows them:
//! 1. By name: the view's own file name, else the same stem with any image extension (JPEG
//!    photographs usually come with PNG masks). Used whenever at least one view finds its mask so.
//! 2. By sorted order: when no view finds a mask by name, the folder's files all follow one
//!    numbered pattern (`out_00001.png` … as SPIn-NeRF names its test masks) and there are as many
//!    of them as views, mask k (by number) goes with view k (in the order given). One warning says
//!    so (the default log level shows warnings only). A numbered folder with another count is an error: pairing by order would shift every
//!    mask after a missing one onto the wrong view.
//!
//! Sizes are checked here too, from the files' headers: a mask within [`MASK_SIZE_TOLERANCE`] of
//! its view's size in each axis is accepted and resized (nearest) when loaded (SPIn-NeRF's test
//! masks are 1008×576 for 1008×567 views), with one warning per folder; a larger difference is an
//! error naming the file and both sizes.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::io::{ImageIoError, MASK_SIZE_TOLERANCE, SizeFit, image_info, is_image_file, size_fit};

/// A view masks are looked for: its file name and its image size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MaskTarget<'a> {
    pub name: &'a str,
    pub size: (u32, u32),
}

/// How a folder's masks were paired with the views.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairedBy {
    Name,
    SortedOrder,
}

/// The outcome of [`pair_masks`].
#[derive(Clone, Debug, PartialEq)]
pub struct MaskPairing {
    pub dir: PathBuf,
    pub by: PairedBy,
    /// One entry per target, in the targets' order: its mask file, if any.
    pub masks: Vec<Option<PathBuf>>,
    /// Image files in the folder that no target took.
    pub unpaired: usize,
    /// Paired masks whose size differs (within tolerance) from their view's.
    pub resized: usize,
}

impl MaskPairing {
    /// How many targets have a mask.
    pub fn found(&self) -> usize {
        self.masks.iter().filter(|m| m.is_some()).count()
    }
}

/// The image files of a mask folder, by file name (sorted).
fn list_mask_files(dir: &Path) -> Result<Vec<(String, PathBuf)>, ImageIoError> {
    let list_err = |source| ImageIoError::List {
        path: dir.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(list_err)? {
        let path = entry.map_err(list_err)?.path();
        if path.is_file()
            && is_image_file(&path)
            && let Some(name) = path.file_name().and_then(|n| n.to_str())
        {
            files.push((name.to_string(), path));
        }
    }
    files.sort();
    Ok(files)
}

/// The mask of `name` among `files`: the same file name, else the same stem (PNG first, then the
/// other extensions in name order).
fn by_name<'f>(files: &'f [(String, PathBuf)], name: &str) -> Option<&'f PathBuf> {
    if let Some((_, p)) = files.iter().find(|(n, _)| n == name) {
        return Some(p);
    }
    let stem = Path::new(name).file_stem()?;
    let same_stem = |(_, p): &&(String, PathBuf)| p.file_stem() == Some(stem);
    let png = |(_, p): &&(String, PathBuf)| {
        p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    };
    files
        .iter()
        .filter(same_stem)
        .find(png)
        .or_else(|| files.iter().find(same_stem))
        .map(|(_, p)| p)
}

/// A file stem split around its last run of digits: `out_00001` → ("out_", 1, "").
fn numbered(stem: &str) -> Option<(&str, u128, &str)> {
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    let number = stem[start..end].parse().ok()?;
    Some((&stem[..start], number, &stem[end..]))
}

/// The folder's files in numeric order when all follow one numbered pattern with distinct
/// numbers, with the pattern for the log (`out_#####.png`); `None` otherwise.
fn numbered_order(files: &[(String, PathBuf)]) -> Option<(Vec<&PathBuf>, String)> {
    let mut keyed = Vec::with_capacity(files.len());
    let mut pattern: Option<(&str, &str)> = None;
    for (name, path) in files {
        let stem = Path::new(name).file_stem()?.to_str()?;
        let (prefix, number, suffix) = numbered(stem)?;
        match pattern {
            None => pattern = Some((prefix, suffix)),
            Some(p) if p != (prefix, suffix) => return None,
            Some(_) => {}
        }
        keyed.push((number, path));
    }
    let (prefix, suffix) = pattern?;
    keyed.sort_by_key(|(n, _)| *n);
    if keyed.windows(2).any(|w| w[0].0 == w[1].0) {
        return None;
    }
    let digits = files
        .first()
        .and_then(|(n, _)| Path::new(n).file_stem()?.to_str())
        .map_or(1, |s| s.len() - prefix.len() - suffix.len());
    let extension = files
        .first()
        .and_then(|(n, _)| Path::new(n).extension()?.to_str())
        .unwrap_or("png");
    let shown = format!("{prefix}{}{suffix}.{extension}", "#".repeat(digits));
    Some((keyed.into_iter().map(|(_, p)| p).collect(), shown))
}

/// Pairs the masks in `dir` with `targets` (see the module documentation for the rules) and
/// checks the paired masks' sizes. Targets without a mask get `None`; whether that is an error is
/// the caller's to say.
pub fn pair_masks(dir: &Path, targets: &[MaskTarget<'_>]) -> Result<MaskPairing, ImageIoError> {
    let files = list_mask_files(dir)?;
    let named: Vec<Option<PathBuf>> = targets
        .iter()
        .map(|t| by_name(&files, t.name).cloned())
        .collect();
    let (by, masks) = if named.iter().any(Option::is_some) || files.is_empty() || targets.is_empty()
    {
        (PairedBy::Name, named)
    } else if let Some((ordered, pattern)) = numbered_order(&files) {
        if ordered.len() != targets.len() {
            return Err(ImageIoError::MaskCount {
                dir: dir.to_path_buf(),
                pattern,
                masks: ordered.len(),
                views: targets.len(),
            });
        }
        // A warning, not an info line: the default log level shows it, and pairing by order is
        // a guess the user should be able to check.
        tracing::warn!(
            "{}: no mask is named like a view; the {} masks named {pattern} are paired with \
             the {} views by sorted order",
            dir.display(),
            ordered.len(),
            targets.len()
        );
        (
            PairedBy::SortedOrder,
            ordered.into_iter().cloned().map(Some).collect(),
        )
    } else {
        (PairedBy::Name, named)
    };
    let mut resized = Vec::new();
    for (target, mask) in targets.iter().zip(&masks) {
        let Some(path) = mask else { continue };
        let actual = image_info(path)?.size;
        match size_fit(actual, target.size) {
            SizeFit::Same => {}
            SizeFit::Resize => resized.push((path, actual, target.size)),
            SizeFit::TooFar => {
                return Err(ImageIoError::MaskSize {
                    path: path.clone(),
                    mask_w: actual.0,
                    mask_h: actual.1,
                    view_w: target.size.0,
                    view_h: target.size.1,
                });
            }
        }
    }
    if let Some((path, actual, expected)) = resized.first() {
        tracing::warn!(
            "{}: {} of {} masks differ in size from their views by at most {} % per axis \
             (e.g. {} is {}×{}, its view {}×{}); they are resized (nearest)",
            dir.display(),
            resized.len(),
            masks.iter().flatten().count(),
            MASK_SIZE_TOLERANCE * 100.0,
            path.display(),
            actual.0,
            actual.1,
            expected.0,
            expected.1
        );
    }
    let taken: std::collections::BTreeSet<&PathBuf> = masks.iter().flatten().collect();
    let unpaired = files.iter().filter(|(_, p)| !taken.contains(p)).count();
    Ok(MaskPairing {
        dir: dir.to_path_buf(),
        by,
        resized: resized.len(),
        masks,
        unpaired,
    })
}

impl MaskPairing {
    /// What `homer info` prints of a pairing: `12 of 100 views, by name` and so on.
    pub fn describe(&self) -> String {
        describe(self)
    }
}

fn describe(pairing: &MaskPairing) -> String {
    let mut s = format!(
        "{} of {} views, {}",
        pairing.found(),
        pairing.masks.len(),
        match pairing.by {
            PairedBy::Name => "by name",
            PairedBy::SortedOrder => "by sorted order (numbered names, one per view)",
        }
    );
    if pairing.resized > 0 {
        s.push_str(&format!(
            ", {} resized (within {} %)",
            pairing.resized,
            MASK_SIZE_TOLERANCE * 100.0
        ));
    }
    if pairing.unpaired > 0 {
        s.push_str(&format!(", {} files unpaired", pairing.unpaired));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{Mask, load_mask, save_mask};

    fn targets<'a>(names: &'a [&'a str], size: (u32, u32)) -> Vec<MaskTarget<'a>> {
        names.iter().map(|name| MaskTarget { name, size }).collect()
    }

    /// A mask with one set pixel at column `k`, so a test sees which file went where.
    fn marked(dir: &Path, name: &str, size: (u32, u32), k: u32) {
        save_mask(
            &Mask::from_fn(size.0, size.1, |x, y| x == k && y == 0),
            &dir.join(name),
        )
        .unwrap();
    }

    #[test]
    fn numbered_names_split_around_their_last_digits() {
        assert_eq!(numbered("out_00001"), Some(("out_", 1, "")));
        assert_eq!(numbered("frame12_mask"), Some(("frame", 12, "_mask")));
        assert_eq!(numbered("0042"), Some(("", 42, "")));
        assert_eq!(numbered("mask"), None);
    }

    #[test]
    fn same_name_then_same_stem_and_missing_ones_stay_none() {
        let dir = tempfile::tempdir().unwrap();
        marked(dir.path(), "a.png", (4, 3), 0);
        marked(dir.path(), "b.png", (4, 3), 1);
        marked(dir.path(), "stray.png", (4, 3), 2);
        let p = pair_masks(dir.path(), &targets(&["a.png", "b.JPG", "c.png"], (4, 3))).unwrap();
        assert_eq!(p.by, PairedBy::Name);
        assert_eq!(
            p.masks,
            vec![
                Some(dir.path().join("a.png")),
                Some(dir.path().join("b.png")),
                None
            ]
        );
        assert_eq!((p.found(), p.unpaired, p.resized), (2, 1, 0));
    }

    #[test]
    fn numbered_masks_pair_by_sorted_order_when_no_name_matches() {
        let dir = tempfile::tempdir().unwrap();
        // Unpadded numbers: numeric order (2 before 10), not byte order.
        for (k, n) in [1, 2, 10].iter().enumerate() {
            marked(dir.path(), &format!("out_{n}.png"), (4, 3), k as u32);
        }
        let views = [
            "20220819_104221.png",
            "20220819_104305.png",
            "20220819_104400.png",
        ];
        let p = pair_masks(dir.path(), &targets(&views, (4, 3))).unwrap();
        assert_eq!(p.by, PairedBy::SortedOrder);
        let want: Vec<_> = ["out_1.png", "out_2.png", "out_10.png"]
            .iter()
            .map(|n| Some(dir.path().join(n)))
            .collect();
        assert_eq!(p.masks, want);
        assert!(
            p.describe().contains("3 of 3 views, by sorted order"),
            "{}",
            p.describe()
        );

        // One view more than masks: no order pairing, an error with both counts.
        let four = [&views[..], &["20220819_104500.png"]].concat();
        let err = pair_masks(dir.path(), &targets(&four, (4, 3)))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("3 masks named out_#.png") && err.contains("4 views"),
            "{err}"
        );

        // A view found by name: names rule, nothing is paired by order.
        marked(dir.path(), "20220819_104221.png", (4, 3), 3);
        let p = pair_masks(dir.path(), &targets(&views, (4, 3))).unwrap();
        assert_eq!(p.by, PairedBy::Name);
        assert_eq!(p.found(), 1);
    }

    #[test]
    fn mixed_patterns_are_not_paired_by_order() {
        let dir = tempfile::tempdir().unwrap();
        marked(dir.path(), "out_1.png", (4, 3), 0);
        marked(dir.path(), "mask_2.png", (4, 3), 0);
        let p = pair_masks(dir.path(), &targets(&["a.png", "b.png"], (4, 3))).unwrap();
        assert_eq!((p.by, p.found(), p.unpaired), (PairedBy::Name, 0, 2));
    }

    #[test]
    fn near_sizes_are_resized_and_far_ones_refused_by_name() {
        assert_eq!(size_fit((126, 72), (126, 72)), SizeFit::Same);
        // SPIn-NeRF's 1008×576 masks for 1008×567 views: 1.6 %.
        assert_eq!(size_fit((1008, 576), (1008, 567)), SizeFit::Resize);
        assert_eq!(size_fit((1008, 580), (1008, 567)), SizeFit::TooFar);
        let dir = tempfile::tempdir().unwrap();
        // 126×71 for a 126×70 view (1.4 %): the marked bottom row lands on the view's last row.
        let tall = Mask::from_fn(126, 71, |x, y| y == 70 && x < 10);
        save_mask(&tall, &dir.path().join("v.png")).unwrap();
        let p = pair_masks(dir.path(), &targets(&["v.png"], (126, 70))).unwrap();
        assert_eq!(p.resized, 1);
        let m = load_mask(&dir.path().join("v.png"), Some((126, 70))).unwrap();
        assert_eq!(m.dimensions(), (126, 70));
        assert!(m.get(0, 69) && m.get(9, 69) && !m.get(10, 69) && !m.get(0, 0));
        // 126×71 for a 126×68 view (4.4 %): refused, naming the file and both sizes.
        let err = pair_masks(dir.path(), &targets(&["v.png"], (126, 68)))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("v.png") && err.contains("126×71") && err.contains("126×68"),
            "{err}"
        );
    }
}
