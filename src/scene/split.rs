//! Train/test splits, decided once at load time by the first rule that applies:
//!
//! 1. `root/split.json` (`{"train": [names], "test": [names]}`), written by homer's scene
//!    generator or by hand: every view must be listed exactly once.
//! 2. The SPIn-NeRF layout (the image folder has a `test_label/` sub-folder): the first 40 views
//!    by sorted name are the test views (photographed without the object), the rest train.
//! 3. The LLFF convention: every 8th view in sorted order (index % 8 == 0) is a test view.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{SceneError, Split};

pub const SPLIT_FILE: &str = "split.json";
/// SPIn-NeRF's number of test views (object-free photographs, first by name).
pub const SPINNERF_TEST_VIEWS: usize = 40;
/// LLFF's hold-out stride.
pub const LLFF_TEST_EVERY: usize = 8;

/// The content of `split.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitFile {
    pub train: Vec<String>,
    pub test: Vec<String>,
}

/// Which rule produced a split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitRule {
    SplitFile,
    SpinNerf,
    LlffEvery8,
}

/// Splits for `names` (sorted) by the first applicable rule.
pub fn assign_splits(
    root: &Path,
    image_dir: &Path,
    names: &[String],
) -> Result<(SplitRule, Vec<Split>), SceneError> {
    let split_file = root.join(SPLIT_FILE);
    if split_file.is_file() {
        return Ok((SplitRule::SplitFile, from_split_file(&split_file, names)?));
    }
    if image_dir
        .join(super::images::SPINNERF_TEST_MASK_FOLDER)
        .is_dir()
    {
        if names.len() <= SPINNERF_TEST_VIEWS {
            return Err(SceneError::invalid(
                image_dir,
                format!(
                    "SPIn-NeRF layout (test_label/ present) needs more than {SPINNERF_TEST_VIEWS} \
                     views, found {}",
                    names.len()
                ),
            ));
        }
        let splits = (0..names.len())
            .map(|i| {
                if i < SPINNERF_TEST_VIEWS {
                    Split::Test
                } else {
                    Split::Train
                }
            })
            .collect();
        return Ok((SplitRule::SpinNerf, splits));
    }
    let splits = (0..names.len())
        .map(|i| {
            if i % LLFF_TEST_EVERY == 0 {
                Split::Test
            } else {
                Split::Train
            }
        })
        .collect();
    Ok((SplitRule::LlffEvery8, splits))
}

fn from_split_file(path: &Path, names: &[String]) -> Result<Vec<Split>, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::read(path, e))?;
    let file: SplitFile = serde_json::from_str(&text).map_err(|e| SceneError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        message: e.to_string(),
    })?;
    let known: BTreeSet<&str> = names.iter().map(String::as_str).collect();
    let mut assigned: BTreeMap<&str, Split> = BTreeMap::new();
    for (list, split) in [(&file.train, Split::Train), (&file.test, Split::Test)] {
        for name in list {
            if !known.contains(name.as_str()) {
                return Err(SceneError::invalid(
                    path,
                    format!("lists `{name}`, which is not a view of the scene"),
                ));
            }
            if assigned.insert(name, split).is_some() {
                return Err(SceneError::invalid(
                    path,
                    format!("lists `{name}` more than once"),
                ));
            }
        }
    }
    names
        .iter()
        .map(|name| {
            assigned.get(name.as_str()).copied().ok_or_else(|| {
                SceneError::invalid(path, format!("view `{name}` is in neither train nor test"))
            })
        })
        .collect()
}

/// Writes `split.json` for `views` (name, split) atomically.
pub fn write_split_file<'a>(
    path: &Path,
    views: impl IntoIterator<Item = (&'a str, Split)>,
) -> Result<(), SceneError> {
    let mut file = SplitFile::default();
    for (name, split) in views {
        match split {
            Split::Train => file.train.push(name.to_string()),
            Split::Test => file.test.push(name.to_string()),
        }
    }
    let json = serde_json::to_vec_pretty(&file)
        .map_err(|e| SceneError::invalid(path, format!("cannot encode: {e}")))?;
    Ok(crate::fsutil::write_atomic(path, &json)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("{i:03}.png")).collect()
    }

    #[test]
    fn llff_every_eighth_and_spinnerf_first_forty() {
        let dir = tempfile::tempdir().unwrap();
        let images = dir.path().join("images_4");
        std::fs::create_dir_all(&images).unwrap();
        let (rule, s) = assign_splits(dir.path(), &images, &names(20)).unwrap();
        assert_eq!(rule, SplitRule::LlffEvery8);
        let test: Vec<usize> = (0..20).filter(|&i| s[i] == Split::Test).collect();
        assert_eq!(test, vec![0, 8, 16]);

        std::fs::create_dir_all(images.join("test_label")).unwrap();
        let (rule, s) = assign_splits(dir.path(), &images, &names(100)).unwrap();
        assert_eq!(rule, SplitRule::SpinNerf);
        assert_eq!(s.iter().filter(|&&x| x == Split::Test).count(), 40);
        assert!(s[..40].iter().all(|&x| x == Split::Test));
        assert!(assign_splits(dir.path(), &images, &names(40)).is_err());
    }

    #[test]
    fn split_file_wins_and_is_checked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(SPLIT_FILE);
        let n = names(4);
        let views = [
            ("000.png", Split::Train),
            ("001.png", Split::Test),
            ("002.png", Split::Train),
            ("003.png", Split::Test),
        ];
        write_split_file(&path, views).unwrap();
        let (rule, s) = assign_splits(dir.path(), dir.path(), &n).unwrap();
        assert_eq!(rule, SplitRule::SplitFile);
        assert_eq!(s, views.map(|v| v.1).to_vec());

        std::fs::write(&path, r#"{"train": ["000.png", "009.png"], "test": []}"#).unwrap();
        let err = assign_splits(dir.path(), dir.path(), &n)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("split.json") && err.contains("009.png"),
            "{err}"
        );
        std::fs::write(&path, r#"{"train": ["000.png"], "test": ["000.png"]}"#).unwrap();
        let err = assign_splits(dir.path(), dir.path(), &n)
            .unwrap_err()
            .to_string();
        assert!(err.contains("more than once"), "{err}");
        std::fs::write(
            &path,
            r#"{"train": ["000.png", "001.png", "002.png"], "test": []}"#,
        )
        .unwrap();
        let err = assign_splits(dir.path(), dir.path(), &n)
            .unwrap_err()
            .to_string();
        assert!(err.contains("003.png") && err.contains("neither"), "{err}");
        std::fs::write(&path, "{ not json").unwrap();
        let err = assign_splits(dir.path(), dir.path(), &n)
            .unwrap_err()
            .to_string();
        assert!(err.contains("split.json, line 1"), "{err}");
    }
}
