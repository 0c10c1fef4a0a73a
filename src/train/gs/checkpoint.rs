//! Training checkpoints: splats, Adam moments, densification statistics and the step, in one
//! little-endian binary file written atomically, so a killed run resumes exactly where its
//! last checkpoint left off (`--resume`). The format is private to homer and versioned:
//! version 2 adds the run length the checkpoint was written for (a resume with another
//! `--steps` recomputes the schedule and says so) and the screen-size statistic; version 1
//! files still load, with those unknown.

use std::path::{Path, PathBuf};

use super::densify::DensifyState;
use crate::field::gs::splats::{Group, Splats};
use crate::fsutil::{self, WriteError};
use crate::train::adam::AdamState;

const MAGIC: &[u8; 8] = b"HOMERGS\0";
const VERSION: u32 = 2;

/// Everything a resumed run needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Steps completed.
    pub step: u64,
    /// The run length (`--steps`) of the run that wrote it; 0 = unknown (version 1).
    pub planned_steps: u64,
    pub splats: Splats,
    /// One tensor per group in group order; the groups are updated together, so one count.
    pub adam: AdamState,
    pub densify: DensifyState,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read checkpoint {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a homer checkpoint (or a newer version): {problem}")]
    Format { path: PathBuf, problem: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

pub fn save(ck: &Checkpoint, path: &Path) -> Result<(), CheckpointError> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&ck.step.to_le_bytes());
    out.extend_from_slice(&ck.planned_steps.to_le_bytes());
    // The file has one update count: the groups' counts are equal (see `adam`).
    let t = ck.adam.t.first().copied().unwrap_or(0);
    out.extend_from_slice(&t.to_le_bytes());
    out.extend_from_slice(&ck.adam.eps.to_le_bytes());
    for g in Group::ALL {
        put_f32s(&mut out, ck.splats.group(g));
        put_f32s(&mut out, &ck.adam.m[g.index()]);
        put_f32s(&mut out, &ck.adam.v[g.index()]);
    }
    put_f32s(&mut out, &ck.densify.grad_accum);
    let counts: Vec<f32> = ck.densify.count.iter().map(|&c| c as f32).collect();
    put_f32s(&mut out, &counts);
    put_f32s(&mut out, &ck.densify.max_radius2d);
    Ok(fsutil::write_atomic(path, &out)?)
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], CheckpointError> {
        // `n` comes from the file: compare without overflowing.
        if n > self.bytes.len() - self.pos {
            return Err(CheckpointError::Format {
                path: self.path.to_path_buf(),
                problem: "file ends early (truncated?)".into(),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, CheckpointError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().unwrap_or([0; 8]),
        ))
    }
    fn f32s(&mut self) -> Result<Vec<f32>, CheckpointError> {
        let n = self.u64()? as usize;
        let raw = self.take(n.saturating_mul(4))?;
        Ok(raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

pub fn load(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    from_bytes(&bytes, path)
}

/// [`load`] on the file's bytes (`path` names it in errors).
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bad = |problem: &str| CheckpointError::Format {
        path: path.to_path_buf(),
        problem: problem.to_string(),
    };
    let mut r = Reader {
        bytes,
        pos: 0,
        path,
    };
    if r.take(8)? != MAGIC {
        return Err(bad("wrong magic bytes"));
    }
    let version = u32::from_le_bytes(r.take(4)?.try_into().unwrap_or([0; 4]));
    if version == 0 || version > VERSION {
        return Err(bad(&format!(
            "version {version}, this build reads 1 to {VERSION}"
        )));
    }
    let step = r.u64()?;
    let planned_steps = if version >= 2 { r.u64()? } else { 0 };
    let t = r.u64()?;
    let eps = f32::from_le_bytes(r.take(4)?.try_into().unwrap_or([0; 4]));
    let mut splats = Splats::default();
    let mut adam = AdamState {
        t: vec![t; Group::ALL.len()],
        eps,
        ..Default::default()
    };
    for g in Group::ALL {
        *splats.group_mut(g) = r.f32s()?;
        adam.m.push(r.f32s()?);
        adam.v.push(r.f32s()?);
    }
    let n = splats.len();
    for g in Group::ALL {
        let want = n * g.stride();
        if splats.group(g).len() != want
            || adam.m[g.index()].len() != want
            || adam.v[g.index()].len() != want
        {
            return Err(bad(&format!("group {} does not hold {n} splats", g.name())));
        }
    }
    let grad_accum = r.f32s()?;
    let count: Vec<u32> = r.f32s()?.iter().map(|&c| c as u32).collect();
    let max_radius2d = if version >= 2 {
        r.f32s()?
    } else {
        vec![0.0; n]
    };
    if grad_accum.len() != n || count.len() != n || max_radius2d.len() != n {
        return Err(bad("densification statistics do not match the splat count"));
    }
    Ok(Checkpoint {
        step,
        planned_steps,
        splats,
        adam,
        densify: DensifyState {
            grad_accum,
            count,
            max_radius2d,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::gs::splats::from_points;
    use rand::SeedableRng;

    #[test]
    fn round_trip_and_truncation_is_an_error() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let pts: Vec<[f32; 3]> = (0..6).map(|i| [i as f32, 1.0, 2.0]).collect();
        let splats = from_points(&pts, &[[0.2, 0.4, 0.6]; 6], 0.1, &mut rng);
        let mut adam = AdamState::zeros(&splats.data, 1e-15);
        adam.t = vec![17; 6];
        adam.m[0][4] = 0.25;
        let mut densify = DensifyState::new(6);
        densify.accumulate(
            &[0.5; 6],
            &[true, false, true, true, false, true],
            &[0.1, 0.0, 0.2, 0.3, 0.0, 0.05],
        );
        let ck = Checkpoint {
            step: 321,
            planned_steps: 7000,
            splats,
            adam,
            densify,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ck.bin");
        save(&ck, &path).unwrap();
        assert_eq!(load(&path).unwrap(), ck);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
        let err = load(&path).unwrap_err().to_string();
        assert!(err.contains("truncated") && err.contains("ck.bin"), "{err}");
    }

    #[test]
    fn version_1_files_still_load() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(10);
        let splats = from_points(&[[0.0, 1.0, 2.0]; 2], &[[0.5; 3]; 2], 0.1, &mut rng);
        let adam = AdamState::zeros(&splats.data, 1e-15);
        let ck = Checkpoint {
            step: 5,
            planned_steps: 9,
            splats,
            adam,
            densify: DensifyState::new(2),
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ck.bin");
        save(&ck, &path).unwrap();
        // Rewrite as version 1: no planned steps after the step, no radius statistic at the end.
        let bytes = std::fs::read(&path).unwrap();
        let mut v1 = bytes[..8].to_vec();
        v1.extend_from_slice(&1u32.to_le_bytes());
        v1.extend_from_slice(&bytes[12..20]);
        v1.extend_from_slice(&bytes[28..bytes.len() - (8 + 2 * 4)]);
        std::fs::write(&path, &v1).unwrap();
        let back = load(&path).unwrap();
        assert_eq!((back.step, back.planned_steps), (5, 0));
        assert_eq!(back.splats, ck.splats);
        assert_eq!(back.densify.max_radius2d, vec![0.0; 2]);
        let mut future = bytes.clone();
        future[8..12].copy_from_slice(&3u32.to_le_bytes());
        std::fs::write(&path, &future).unwrap();
        let err = load(&path).unwrap_err().to_string();
        assert!(err.contains("version 3"), "{err}");
    }

    /// A file written before the splat trainer's Adam state became the shared `AdamState`
    /// (`tests/fixtures/checkpoints/gs_checkpoint_v2.bin`, by commit 2ba4cdf, from the state
    /// rebuilt here): it loads as that state and saves back to the same bytes.
    #[test]
    fn files_of_the_previous_code_load_and_save_to_the_same_bytes() {
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/checkpoints/gs_checkpoint_v2.bin");
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let pts: Vec<[f32; 3]> = (0..3).map(|i| [i as f32, 1.0, 2.0]).collect();
        let splats = from_points(&pts, &[[0.2, 0.4, 0.6]; 3], 0.1, &mut rng);
        let mut adam = AdamState::zeros(&splats.data, 1e-15);
        adam.t = vec![17; 6];
        adam.m[0][4] = 0.25;
        adam.v[5][7] = 0.5;
        let mut densify = DensifyState::new(3);
        densify.accumulate(&[0.5; 3], &[true, false, true], &[0.1, 0.0, 0.2]);
        let want = Checkpoint {
            step: 321,
            planned_steps: 7000,
            splats,
            adam,
            densify,
        };
        assert_eq!(load(&fixture).unwrap(), want);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ck.bin");
        save(&want, &path).unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            std::fs::read(&fixture).unwrap()
        );
    }

    /// Fuzz regression: a length of 2^64 − 1 made `pos + n` overflow (a panic) before the
    /// bounds check.
    #[test]
    fn a_huge_length_is_an_error_not_a_panic() {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&VERSION.to_le_bytes());
        for v in [1u64, 2, 3] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(&1e-15f32.to_le_bytes());
        for count in [u64::MAX, u64::MAX / 4 + 1, 1 << 40] {
            let mut b = bytes.clone();
            b.extend_from_slice(&count.to_le_bytes());
            b.extend_from_slice(&[0; 64]);
            let err = from_bytes(&b, Path::new("ck.bin")).unwrap_err().to_string();
            assert!(err.contains("truncated") && err.contains("ck.bin"), "{err}");
        }
    }
}
