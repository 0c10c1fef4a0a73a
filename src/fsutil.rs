//! Filesystem helpers that keep the "nothing is lost" rule in one place: every output is written
//! to a temporary name beside its destination and renamed into place, so an interrupted run never
//! leaves a half-written file under the final name, and inputs are never opened for writing.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors from writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create directory {path}: {source}")]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode {path}: {source}")]
    Encode {
        path: PathBuf,
        source: ::image::ImageError,
    },
}

/// The temporary name used while `dest` is being written.
pub fn temp_path_for(dest: &Path) -> PathBuf {
    let mut name = dest
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp-{}", std::process::id()));
    dest.with_file_name(name)
}

/// Whether `name` is a temporary name of [`temp_path_for`] (`<name>.tmp-<pid>`).
fn is_temp_name(name: &str) -> bool {
    name.rsplit_once(".tmp-").is_some_and(|(stem, pid)| {
        !stem.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
    })
}

/// How deep [`remove_stale_temps`] looks below the output folder: deep enough for every layout
/// homer writes (`OUT/remove/masks/object_0/x.png`), shallow enough that a mistaken `--out` of a
/// large tree is not walked.
const STALE_TEMP_DEPTH: usize = 4;

/// Removes the temporary files a killed run (`kill -9`, power loss) left under `out`, so a rerun
/// into the same folder ends with exactly the files an uninterrupted run writes. Only names of
/// [`temp_path_for`]'s form from other processes are touched; returns how many were removed.
/// A folder that cannot be listed is skipped: this is tidying, the run's own writes still report
/// their errors.
pub fn remove_stale_temps(out: &Path) -> usize {
    let own = format!(".tmp-{}", std::process::id());
    let mut removed = 0;
    let mut stack = vec![(out.to_path_buf(), 0)];
    while let Some((dir, depth)) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            // Not followed through links: only what this folder itself holds.
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if kind.is_dir() {
                if depth < STALE_TEMP_DEPTH {
                    stack.push((path, depth + 1));
                }
                continue;
            }
            let name = entry.file_name();
            let Some(name) = name.to_str() else {
                continue;
            };
            if kind.is_file()
                && is_temp_name(name)
                && !name.ends_with(&own)
                && std::fs::remove_file(&path).is_ok()
            {
                tracing::info!("removed {} left by an interrupted run", path.display());
                removed += 1;
            }
        }
    }
    removed
}

/// Creates `dir` and its parents.
pub fn ensure_dir(dir: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })
}

/// Writes through `fill` into a temporary file beside `dest`, then renames it to `dest`.
pub fn write_atomic_with(
    dest: &Path,
    fill: impl FnOnce(&Path) -> Result<(), WriteError>,
) -> Result<(), WriteError> {
    if let Some(parent) = dest.parent().filter(|p| !p.as_os_str().is_empty()) {
        ensure_dir(parent)?;
    }
    let tmp = temp_path_for(dest);
    let result = fill(&tmp).and_then(|()| {
        std::fs::rename(&tmp, dest).map_err(|source| WriteError::Write {
            path: dest.to_path_buf(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `dest` atomically.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic_with(dest, |tmp| {
        let mut file = std::fs::File::create(tmp).map_err(|source| WriteError::Write {
            path: dest.to_path_buf(),
            source,
        })?;
        file.write_all(bytes)
            .and_then(|()| file.sync_all())
            .map_err(|source| WriteError::Write {
                path: dest.to_path_buf(),
                source,
            })
    })
}

/// Serialises `value` as pretty JSON and writes it atomically.
pub fn write_json_atomic<T: serde::Serialize>(dest: &Path, value: &T) -> Result<(), WriteError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| WriteError::Write {
        path: dest.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(dest, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("sub/out.txt");
        write_atomic(&dest, b"hello").unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"hello");
        let names: Vec<_> = std::fs::read_dir(dest.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "only the final file remains: {names:?}");
    }

    #[test]
    fn stale_temporaries_are_removed_and_outputs_kept() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("renders/test");
        std::fs::create_dir_all(&sub).unwrap();
        let keep = ["a.png", "b.png.tmp-x", "c.tmp-", "report.json"];
        for name in keep {
            std::fs::write(sub.join(name), b"k").unwrap();
        }
        std::fs::write(sub.join("a.png.tmp-999999"), b"half").unwrap();
        std::fs::write(dir.path().join("model.ply.tmp-12"), b"half").unwrap();
        // This process's own temporaries may be in use by a writer of this run.
        let own = temp_path_for(&sub.join("d.png"));
        std::fs::write(&own, b"mine").unwrap();
        assert_eq!(remove_stale_temps(dir.path()), 2);
        let mut left: Vec<_> = std::fs::read_dir(&sub)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        let mut want: Vec<String> = keep.iter().map(|s| s.to_string()).collect();
        want.push(own.file_name().unwrap().to_str().unwrap().to_string());
        want.sort();
        assert_eq!(left, want);
        assert!(!dir.path().join("model.ply.tmp-12").exists());
    }

    #[test]
    fn failed_fill_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("out.txt");
        std::fs::write(&dest, b"old").unwrap();
        let err = write_atomic_with(&dest, |_| {
            Err(WriteError::Write {
                path: dest.clone(),
                source: std::io::Error::other("boom"),
            })
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(&dest).unwrap(), b"old");
    }
}
