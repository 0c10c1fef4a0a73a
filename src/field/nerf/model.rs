//! The NeRF's files: `OUT/model` (what `homer render` reads back) and the container the
//! training checkpoint (`train::nerf::checkpoint`) is written in, one versioned format for
//! both: a file of a `kind` holding the model's parameters and, after them, tensor groups
//! shaped as the parameters (`NerfModel::save_as`, `load_as`).
//!
//! Layout (all integers little-endian):
//!
//! ```text
//! 8 bytes   magic "HOMERNRF"
//! u32       format version (1)
//! u64       header length H in bytes
//! H bytes   header, UTF-8 JSON: {"kind": "model" | "checkpoint", "config": {…[nerf] section…},
//!           "num_images", "norm": {"rotation", "center", "scale"}, "steps", "adam_steps",
//!           "tensors": [{"name", "shape"}, …]}
//! then      each tensor of "tensors" in order, product(shape) little-endian f32, no padding
//! ```
//!
//! Nothing may follow the last tensor. The configuration rebuilds the architecture, whose
//! parameter names and shapes must match the listed tensors, so a file from another version or
//! a truncated or padded one is refused with the file's name and what is wrong. A checkpoint
//! holds the parameters followed by Adam's moments (`adam.m.<name>`, `adam.v.<name>`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::NerfConfig;
use super::field::Architecture;
use super::sampler::SceneNorm;
use crate::fsutil::{self, WriteError};

pub const MAGIC: &[u8; 8] = b"HOMERNRF";
pub const VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a readable homer NeRF file: {problem}")]
    Format { path: PathBuf, problem: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct TensorEntry {
    name: String,
    shape: Vec<usize>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    kind: String,
    config: NerfConfig,
    num_images: usize,
    norm: SceneNorm,
    steps: u64,
    /// Adam updates per parameter (checkpoints only; empty in a model).
    adam_steps: Vec<u64>,
    tensors: Vec<TensorEntry>,
}

/// A trained field: its configuration, the scene normalisation it was trained in, and the
/// parameters in `Architecture::specs` order.
#[derive(Clone, Debug)]
pub struct NerfModel {
    pub config: NerfConfig,
    pub arch: Architecture,
    pub norm: SceneNorm,
    pub num_images: usize,
    /// Training steps done (the render-time proposal annealing follows it).
    pub steps: u64,
    pub params: Vec<Vec<f32>>,
}

impl PartialEq for NerfModel {
    fn eq(&self, o: &Self) -> bool {
        self.config == o.config
            && self.norm == o.norm
            && self.num_images == o.num_images
            && self.steps == o.steps
            && self.params == o.params
    }
}

/// Whether `path` starts with the NeRF container's magic bytes (how `homer render` tells a
/// NeRF from a splat `.ply`).
pub fn is_nerf_file(path: &Path) -> bool {
    use std::io::Read;
    let mut buf = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut buf))
        .is_ok_and(|()| &buf == MAGIC)
}

fn encode(header: &Header, tensors: &[&[f32]]) -> Vec<u8> {
    let json = serde_json::to_vec(header).unwrap_or_default();
    let total: usize = tensors.iter().map(|t| t.len() * 4).sum();
    let mut out = Vec::with_capacity(20 + json.len() + total);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    for t in tensors {
        for v in *t {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

fn decode(path: &Path, bytes: &[u8]) -> Result<(Header, Vec<Vec<f32>>), ModelError> {
    let bad = |problem: String| ModelError::Format {
        path: path.to_path_buf(),
        problem,
    };
    if bytes.len() < 20 || &bytes[..8] != MAGIC {
        return Err(bad(
            "wrong magic bytes (expected a homer NeRF model or checkpoint)".into(),
        ));
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != VERSION {
        return Err(bad(format!(
            "format version {version}, this build reads version {VERSION}"
        )));
    }
    let mut len8 = [0u8; 8];
    len8.copy_from_slice(&bytes[12..20]);
    let hlen = u64::from_le_bytes(len8) as usize;
    let body = &bytes[20..];
    if hlen > body.len() {
        return Err(bad("file ends inside the header (truncated?)".into()));
    }
    let header: Header = serde_json::from_slice(&body[..hlen])
        .map_err(|e| bad(format!("header is not valid: {e}")))?;
    let mut data = &body[hlen..];
    // The shapes come from the file: a product or sum past usize is a corrupt header, not a panic.
    let sizes: Option<Vec<usize>> = header
        .tensors
        .iter()
        .map(|t| {
            t.shape
                .iter()
                .try_fold(4usize, |acc, &d| acc.checked_mul(d))
        })
        .collect();
    let need = sizes
        .and_then(|s| s.into_iter().try_fold(0usize, |acc, n| acc.checked_add(n)))
        .ok_or_else(|| bad("the header's tensor shapes overflow".into()))?;
    if data.len() < need {
        return Err(bad(format!(
            "tensor data is {} bytes, the header lists {need} (truncated?)",
            data.len()
        )));
    }
    if data.len() > need {
        return Err(bad(format!(
            "{} bytes follow the last tensor",
            data.len() - need
        )));
    }
    let mut tensors = Vec::with_capacity(header.tensors.len());
    for t in &header.tensors {
        let n = t.shape.iter().product::<usize>();
        let (head, rest) = data.split_at(n * 4);
        tensors.push(
            head.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        );
        data = rest;
    }
    Ok((header, tensors))
}

fn header_for(model: &NerfModel, kind: &str, adam_steps: Vec<u64>, extra: &[&str]) -> Header {
    let mut tensors = Vec::new();
    for prefix in std::iter::once("").chain(extra.iter().copied()) {
        for s in &model.arch.specs {
            tensors.push(TensorEntry {
                name: format!("{prefix}{}", s.name),
                shape: s.shape.clone(),
            });
        }
    }
    Header {
        kind: kind.to_string(),
        config: model.config.clone(),
        num_images: model.num_images,
        norm: model.norm.clone(),
        steps: model.steps,
        adam_steps,
        tensors,
    }
}

/// One value vector per parameter tensor.
pub type Tensors = Vec<Vec<f32>>;

/// Rebuilds the model of `header` and checks that `tensors` are its parameters (then, for a
/// checkpoint, its Adam moments).
fn model_from(
    path: &Path,
    header: &Header,
    mut tensors: Vec<Vec<f32>>,
    copies: usize,
) -> Result<(NerfModel, Vec<Tensors>), ModelError> {
    let bad = |problem: String| ModelError::Format {
        path: path.to_path_buf(),
        problem,
    };
    let arch = Architecture::new(&header.config, header.num_images)
        .map_err(|e| bad(format!("its configuration is not usable: {e}")))?;
    let n = arch.specs.len();
    if header.tensors.len() != n * copies {
        return Err(bad(format!(
            "{} tensors, the architecture has {} (× {copies})",
            header.tensors.len(),
            n
        )));
    }
    for (i, entry) in header.tensors.iter().enumerate() {
        let s = &arch.specs[i % n];
        if !entry.name.ends_with(&s.name) || entry.shape != s.shape {
            return Err(bad(format!(
                "tensor {i} is {} {:?}, expected {} {:?}",
                entry.name, entry.shape, s.name, s.shape
            )));
        }
    }
    let mut groups = Vec::new();
    while !tensors.is_empty() {
        let rest = tensors.split_off(n);
        groups.push(std::mem::replace(&mut tensors, rest));
    }
    let params = groups.remove(0);
    Ok((
        NerfModel {
            config: header.config.clone(),
            arch,
            norm: header.norm.clone(),
            num_images: header.num_images,
            steps: header.steps,
            params,
        },
        groups,
    ))
}

impl NerfModel {
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        self.save_as(path, "model", Vec::new(), &[])
    }

    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Ok(Self::load_as(path, "model", 0)?.0)
    }

    /// Writes the model as a file of `kind` whose parameters are followed by `groups` (a name
    /// prefix and one tensor per parameter, shaped as it: a checkpoint's Adam moments), with
    /// `adam_steps` in the header.
    pub fn save_as(
        &self,
        path: &Path,
        kind: &str,
        adam_steps: Vec<u64>,
        groups: &[(&str, &[Vec<f32>])],
    ) -> Result<(), ModelError> {
        let prefixes: Vec<&str> = groups.iter().map(|(prefix, _)| *prefix).collect();
        let header = header_for(self, kind, adam_steps, &prefixes);
        let tensors: Vec<&[f32]> = self
            .params
            .iter()
            .chain(groups.iter().flat_map(|(_, group)| group.iter()))
            .map(|p| p.as_slice())
            .collect();
        Ok(fsutil::write_atomic(path, &encode(&header, &tensors))?)
    }

    /// Reads a file of `kind` with `groups` tensor groups after the parameters: the model,
    /// the groups, and the header's `adam_steps`.
    pub fn load_as(
        path: &Path,
        kind: &str,
        groups: usize,
    ) -> Result<(Self, Vec<Tensors>, Vec<u64>), ModelError> {
        let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes_as(path, &bytes, kind, groups)
    }

    /// [`Self::load_as`] on the file's bytes (`path` names it in errors).
    pub fn from_bytes_as(
        path: &Path,
        bytes: &[u8],
        kind: &str,
        groups: usize,
    ) -> Result<(Self, Vec<Tensors>, Vec<u64>), ModelError> {
        let (header, tensors) = decode(path, bytes)?;
        if header.kind != kind {
            return Err(ModelError::Format {
                path: path.to_path_buf(),
                problem: format!("it is a {}, not a {kind}", header.kind),
            });
        }
        let (model, groups) = model_from(path, &header, tensors, 1 + groups)?;
        Ok((model, groups, header.adam_steps))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The smallest architecture the tests train (shared with the training tests).
    pub(crate) fn tiny_config() -> NerfConfig {
        NerfConfig {
            levels: 2,
            log2_table: 8,
            max_res: 32,
            hidden: 8,
            color_hidden: 8,
            appearance_dim: 4,
            proposal_levels: 2,
            proposal_log2_table: 6,
            proposal_max_res: vec![16],
            proposal_samples: vec![8],
            field_samples: 4,
            ..NerfConfig::default()
        }
    }

    /// A tiny model for three images, its parameters initialised, 42 steps trained.
    pub(crate) fn tiny_model() -> NerfModel {
        model_for(tiny_config(), 3)
    }

    /// A model of `config` for `num_images` images, its parameters initialised from seed 0, a
    /// fixed scene normalisation, 42 steps trained.
    pub(crate) fn model_for(config: NerfConfig, num_images: usize) -> NerfModel {
        let arch = Architecture::new(&config, num_images).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
        let params = arch.init(&mut rng, 1.0);
        NerfModel {
            config,
            arch,
            norm: SceneNorm {
                rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                center: [0.5, -1.0, 2.0],
                scale: 0.25,
            },
            num_images,
            steps: 42,
            params,
        }
    }

    #[test]
    fn model_and_grouped_files_round_trip_and_keep_their_kinds() {
        let dir = tempfile::tempdir().unwrap();
        let model = tiny_model();
        let path = dir.path().join("model");
        model.save(&path).unwrap();
        assert!(is_nerf_file(&path));
        assert_eq!(NerfModel::load(&path).unwrap(), model);
        let doubled: Vec<Vec<f32>> = model
            .params
            .iter()
            .map(|p| p.iter().map(|v| 2.0 * v).collect())
            .collect();
        let steps: Vec<u64> = (0..model.params.len() as u64).collect();
        let gpath = dir.path().join("grouped");
        model
            .save_as(
                &gpath,
                "checkpoint",
                steps.clone(),
                &[("double.", &doubled)],
            )
            .unwrap();
        let (back, groups, back_steps) = NerfModel::load_as(&gpath, "checkpoint", 1).unwrap();
        assert_eq!((back, groups, back_steps), (model, vec![doubled], steps));
        // A file of one kind is not one of another.
        let err = NerfModel::load(&gpath).unwrap_err().to_string();
        assert!(err.contains("it is a checkpoint, not a model"), "{err}");
        assert!(NerfModel::load_as(&path, "checkpoint", 1).is_err());
    }

    #[test]
    fn truncated_padded_and_foreign_files_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model");
        tiny_model().save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let check = |b: &[u8], want: &str| {
            std::fs::write(&path, b).unwrap();
            let err = NerfModel::load(&path).unwrap_err().to_string();
            assert!(err.contains(want) && err.contains("model"), "{err}");
        };
        check(&bytes[..bytes.len() - 6], "truncated");
        check(&bytes[..30], "truncated");
        let mut padded = bytes.clone();
        padded.extend_from_slice(&[0; 4]);
        check(&padded, "follow the last tensor");
        let mut v2 = bytes.clone();
        v2[8] = 2;
        check(&v2, "version 2");
        check(b"ply\nformat binary_little_endian 1.0\n", "magic");
        assert!(!is_nerf_file(&dir.path().join("missing")));
    }

    /// Fuzz regression: tensor shapes whose product (or whose sizes' sum) passes usize made
    /// the size computation overflow (a panic) before the length check.
    #[test]
    fn overflowing_tensor_shapes_are_an_error_not_a_panic() {
        let model = tiny_model();
        for shapes in [vec![vec![usize::MAX / 2, 3]], vec![vec![usize::MAX / 5]; 2]] {
            let mut header = header_for(&model, "model", Vec::new(), &[]);
            for (t, shape) in header.tensors.iter_mut().zip(shapes) {
                t.shape = shape;
            }
            let bytes = encode(&header, &[]);
            let err = NerfModel::from_bytes_as(Path::new("model"), &bytes, "model", 0)
                .unwrap_err()
                .to_string();
            assert!(err.contains("overflow") && err.contains("model"), "{err}");
        }
    }

    /// Fuzz regression (`scripts/fuzz.sh`, nerf-model and nerf-checkpoint): a header whose
    /// configuration claimed a width near 2^64 overflowed `Architecture::new`'s shapes (a panic).
    #[test]
    fn absurd_widths_in_the_header_are_an_error_not_a_panic() {
        let model = tiny_model();
        for (field, set) in [
            (
                "geo_features",
                (|c: &mut NerfConfig| c.geo_features = usize::MAX) as fn(&mut _),
            ),
            ("appearance_dim", |c| c.appearance_dim = usize::MAX - 2),
            ("hidden", |c| c.hidden = usize::MAX),
        ] {
            let mut header = header_for(&model, "model", Vec::new(), &[]);
            set(&mut header.config);
            // The parameters as listed, so the file passes the length checks.
            let tensors: Vec<&[f32]> = model.params.iter().map(|p| p.as_slice()).collect();
            let bytes = encode(&header, &tensors);
            let err = NerfModel::from_bytes_as(Path::new("model"), &bytes, "model", 0)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(field) && err.contains("over the limit"),
                "{err}"
            );
        }
    }
}
