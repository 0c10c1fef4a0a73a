//! The NeRF trainer's checkpoint: the model and its [`AdamState`], in the NeRF's file container
//! (`field::nerf::model`) as kind `checkpoint`: the parameters followed by Adam's first and
//! second moments (`adam.m.<name>`, `adam.v.<name>`), the per-tensor update counts in the
//! header's `adam_steps`. Written atomically, so a killed run resumes from its last one. ε is
//! not stored: a run takes it from the configuration it is given.

use std::path::Path;

use crate::field::nerf::model::{ModelError, NerfModel, Tensors};
use crate::train::adam::AdamState;

const KIND: &str = "checkpoint";

/// A resumable training state.
#[derive(Clone, Debug, PartialEq)]
pub struct NerfCheckpoint {
    pub model: NerfModel,
    pub adam: AdamState,
}

impl NerfCheckpoint {
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        self.model.save_as(
            path,
            KIND,
            self.adam.t.clone(),
            &[("adam.m.", &self.adam.m), ("adam.v.", &self.adam.v)],
        )
    }

    /// Reads a checkpoint; its Adam ε is the one of the configuration it was written with.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Self::from_parts(path, NerfModel::load_as(path, KIND, 2)?)
    }

    /// [`Self::load`] on the file's bytes (`path` names it in errors).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, ModelError> {
        Self::from_parts(path, NerfModel::from_bytes_as(path, bytes, KIND, 2)?)
    }

    fn from_parts(
        path: &Path,
        (model, moments, adam_steps): (NerfModel, Vec<Tensors>, Vec<u64>),
    ) -> Result<Self, ModelError> {
        if adam_steps.len() != model.params.len() {
            return Err(ModelError::Format {
                path: path.to_path_buf(),
                problem: "Adam step counts do not match the parameters".into(),
            });
        }
        let mut moments = moments.into_iter();
        let m = moments.next().unwrap_or_default();
        let v = moments.next().unwrap_or_default();
        let eps = model.config.adam_eps;
        Ok(Self {
            model,
            adam: AdamState {
                m,
                v,
                t: adam_steps,
                eps,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::nerf::model::tests::tiny_model;

    #[test]
    fn checkpoint_round_trip_and_a_model_is_not_a_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let model = tiny_model();
        let path = dir.path().join("model");
        model.save(&path).unwrap();
        let mut adam = AdamState::zeros(&model.params, model.config.adam_eps);
        adam.m[2][1] = 0.5;
        adam.v[0][3] = 0.25;
        adam.t[4] = 9;
        let ck = NerfCheckpoint { model, adam };
        let cpath = dir.path().join("checkpoint.bin");
        ck.save(&cpath).unwrap();
        assert_eq!(NerfCheckpoint::load(&cpath).unwrap(), ck);
        // A checkpoint is not a model and vice versa.
        let err = NerfModel::load(&cpath).unwrap_err().to_string();
        assert!(err.contains("checkpoint"), "{err}");
        assert!(NerfCheckpoint::load(&path).is_err());
    }

    /// A file written before the NeRF's Adam state became the shared `AdamState`
    /// (`tests/fixtures/checkpoints/nerf_checkpoint.bin`, by commit 2ba4cdf, from the state
    /// rebuilt here): it loads as that state and saves back to the same bytes. (The header
    /// holds the whole `[nerf]` section: a new configuration field changes the bytes written,
    /// and the fixture is then rewritten from this state.)
    #[test]
    fn files_of_the_previous_code_load_and_save_to_the_same_bytes() {
        use crate::field::nerf::NerfConfig;

        let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/checkpoints/nerf_checkpoint.bin");
        let config = NerfConfig {
            levels: 2,
            log2_table: 6,
            max_res: 32,
            hidden: 4,
            color_hidden: 4,
            appearance_dim: 2,
            proposal_levels: 2,
            proposal_log2_table: 4,
            proposal_max_res: vec![16],
            proposal_samples: vec![8],
            proposal_hidden: 4,
            field_samples: 4,
            ..NerfConfig::default()
        };
        let model = crate::field::nerf::model::tests::model_for(config, 2);
        let mut adam = AdamState::zeros(&model.params, model.config.adam_eps);
        adam.m[2][1] = 0.5;
        adam.v[0][3] = 0.25;
        adam.t[4] = 9;
        let want = NerfCheckpoint { model, adam };
        assert_eq!(NerfCheckpoint::load(&fixture).unwrap(), want);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("checkpoint.bin");
        want.save(&path).unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            std::fs::read(&fixture).unwrap()
        );
    }
}
