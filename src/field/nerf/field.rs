//! nerfacto's fields as burn tensor code over one flat parameter list.
//!
//! The main field: hash features (`op::encode`) → MLP (one hidden layer of `hidden`) →
//! `1 + geo_features` outputs; density = trunc_exp(out₀ − 1), as nerfacto_field.py. Colour: an
//! MLP (two hidden layers of `color_hidden`, sigmoid out) on [SH basis of the view direction
//! (4 bands = 16 values), geometry feature, per-image appearance embedding]. Each proposal
//! field: its own small hash grid → one hidden layer of `proposal_hidden` → density =
//! trunc_exp(out), as density_fields.py. Layers have no biases, as tiny-cuda-nn's fused MLPs.
//!
//! Parameters live as host vectors in a fixed order ([`Architecture::specs`]); each training
//! step makes them autodiff leaves, so the optimiser, the checkpoint and the model file all
//! deal with plain named `f32` arrays. trunc_exp clamps its argument at 15 before `exp`,
//! which bounds both the value and (unlike nerfstudio's, which clamps only in the backward)
//! the gradient; densities that large are opaque at any interval length in use anyway.

use std::sync::Arc;

use burn::tensor::{Int, Tensor, TensorData};
use rand::Rng;

use super::NerfConfig;
use super::hash::{GridLayout, GridSpec};
use super::op;

/// Values of the SH direction encoding (tiny-cuda-nn's "degree 4" = 4 bands).
pub const SH_DIM: usize = 16;

/// A parameter's name and shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<usize>,
}

impl ParamSpec {
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Index of each parameter in the flat list.
const GRID: usize = 0;
const BASE: [usize; 2] = [1, 2];
const HEAD: [usize; 3] = [3, 4, 5];
const APPEARANCE: usize = 6;
const PROPOSALS_START: usize = 7;

/// The networks' shapes for one configuration and image count.
#[derive(Clone, Debug)]
pub struct Architecture {
    pub grid: Arc<GridLayout>,
    pub proposal_grids: Vec<Arc<GridLayout>>,
    pub specs: Vec<ParamSpec>,
    pub geo_features: usize,
    pub appearance_dim: usize,
    pub num_images: usize,
}

fn spec(name: &str, shape: &[usize]) -> ParamSpec {
    ParamSpec {
        name: name.to_string(),
        shape: shape.to_vec(),
    }
}

/// The widest layer and the most images (appearance codes) an architecture may have.
pub const MAX_WIDTH: usize = 1 << 16;
pub const MAX_IMAGES: usize = 1 << 24;

impl Architecture {
    pub fn new(cfg: &NerfConfig, num_images: usize) -> Result<Self, super::NerfError> {
        cfg.validate()?;
        // The widths may come from a file's header: bound them far past any real network so
        // the shapes below cannot overflow (found by `scripts/fuzz.sh`).
        let widths = [
            ("hidden", cfg.hidden),
            ("color_hidden", cfg.color_hidden),
            ("geo_features", cfg.geo_features),
            ("appearance_dim", cfg.appearance_dim),
            ("proposal_hidden", cfg.proposal_hidden),
        ];
        if let Some((name, w)) = widths.iter().find(|(_, w)| *w > MAX_WIDTH) {
            return Err(super::NerfError::Config(format!(
                "nerf.{name} = {w} is over the limit of {MAX_WIDTH}"
            )));
        }
        if num_images > MAX_IMAGES {
            return Err(super::NerfError::Config(format!(
                "{num_images} images is over the limit of {MAX_IMAGES}"
            )));
        }
        let grid = Arc::new(GridLayout::new(&GridSpec {
            levels: cfg.levels,
            features: cfg.features_per_level,
            log2_table: cfg.log2_table,
            base_res: cfg.base_res,
            max_res: cfg.max_res,
        })?);
        let mut specs = vec![
            spec("field.grid", &[grid.params()]),
            spec("field.base.0", &[grid.out_dim(), cfg.hidden]),
            spec("field.base.1", &[cfg.hidden, 1 + cfg.geo_features]),
            spec(
                "field.head.0",
                &[
                    SH_DIM + cfg.geo_features + cfg.appearance_dim,
                    cfg.color_hidden,
                ],
            ),
            spec("field.head.1", &[cfg.color_hidden, cfg.color_hidden]),
            spec("field.head.2", &[cfg.color_hidden, 3]),
            spec("field.appearance", &[num_images.max(1), cfg.appearance_dim]),
        ];
        let mut proposal_grids = Vec::new();
        for (k, &max_res) in cfg.proposal_max_res.iter().enumerate() {
            let g = Arc::new(GridLayout::new(&GridSpec {
                levels: cfg.proposal_levels,
                features: cfg.features_per_level,
                log2_table: cfg.proposal_log2_table,
                base_res: cfg.base_res,
                max_res,
            })?);
            specs.push(spec(&format!("proposal.{k}.grid"), &[g.params()]));
            specs.push(spec(
                &format!("proposal.{k}.mlp.0"),
                &[g.out_dim(), cfg.proposal_hidden],
            ));
            specs.push(spec(
                &format!("proposal.{k}.mlp.1"),
                &[cfg.proposal_hidden, 1],
            ));
            proposal_grids.push(g);
        }
        Ok(Self {
            grid,
            proposal_grids,
            specs,
            geo_features: cfg.geo_features,
            appearance_dim: cfg.appearance_dim,
            num_images: num_images.max(1),
        })
    }

    /// Fresh parameters: tables U(−1e−4, 1e−4), layers Glorot-uniform, appearance codes
    /// N(0, `appearance_std`²) (torch's `Embedding` default is 1; see `NerfConfig`).
    pub fn init(&self, rng: &mut impl Rng, appearance_std: f32) -> Vec<Vec<f32>> {
        self.specs
            .iter()
            .map(|s| {
                if s.name.ends_with("grid") {
                    (0..s.len())
                        .map(|_| rng.random_range(-1e-4..1e-4))
                        .collect()
                } else if s.name == "field.appearance" {
                    (0..s.len())
                        .map(|_| {
                            // Box–Muller.
                            let (u, v): (f32, f32) = (rng.random(), rng.random());
                            appearance_std
                                * (-2.0 * (1.0 - u).ln()).sqrt()
                                * (std::f32::consts::TAU * v).cos()
                        })
                        .collect()
                } else {
                    let a = (6.0 / (s.shape[0] + s.shape[1]) as f32).sqrt();
                    (0..s.len()).map(|_| rng.random_range(-a..a)).collect()
                }
            })
            .collect()
    }

    /// Whether parameter `i` belongs to a proposal field (they train only on update steps).
    pub fn is_proposal_param(i: usize) -> bool {
        i >= PROPOSALS_START
    }

    pub fn num_proposals(&self) -> usize {
        self.proposal_grids.len()
    }
}

/// The parameters as tensors on one device, in [`Architecture::specs`] order.
#[derive(Clone, Debug)]
pub struct FieldTensors {
    pub params: Vec<Tensor<1>>,
    shapes: Vec<Vec<usize>>,
}

fn trunc_exp<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    x.clamp_max(15.0).exp()
}

impl FieldTensors {
    /// Copies `values` onto `device`; parameter `i` becomes an autodiff leaf when `track(i)`
    /// (on an autodiff device), else a constant whose ops autodiff does not record.
    pub fn new(
        arch: &Architecture,
        values: &[Vec<f32>],
        device: &burn::tensor::Device,
        track: impl Fn(usize) -> bool,
    ) -> Self {
        let params = arch
            .specs
            .iter()
            .zip(values)
            .enumerate()
            .map(|(i, (s, v))| {
                let t = Tensor::<1>::from_data(TensorData::new(v.clone(), [s.len()]), device);
                if track(i) { t.require_grad() } else { t }
            })
            .collect();
        Self::from_leaves(arch, params)
    }

    /// Wraps tensors already on the device (`train::resident::ResidentParams::leaves`).
    pub fn from_leaves(arch: &Architecture, params: Vec<Tensor<1>>) -> Self {
        Self {
            params,
            shapes: arch.specs.iter().map(|s| s.shape.clone()).collect(),
        }
    }

    fn matrix(&self, i: usize) -> Tensor<2> {
        let s = &self.shapes[i];
        self.params[i].clone().reshape([s[0], s[1]])
    }

    /// Proposal field `k`'s density at grid coordinates `positions [N, 3]`: `[N, 1]`.
    pub fn proposal_density(
        &self,
        arch: &Architecture,
        k: usize,
        positions: Tensor<2>,
    ) -> Tensor<2> {
        let base = PROPOSALS_START + 3 * k;
        let h = op::encode(
            self.params[base].clone(),
            positions,
            &arch.proposal_grids[k],
        );
        let h = h.matmul(self.matrix(base + 1)).clamp_min(0.0);
        trunc_exp(h.matmul(self.matrix(base + 2)))
    }

    /// The main field at grid coordinates `positions [N, 3]`, with the view directions' SH
    /// basis `sh [N, 16]` and per-sample appearance codes `appearance [N, A]`: density
    /// `[N, 1]` and colour `[N, 3]`.
    pub fn field(
        &self,
        arch: &Architecture,
        positions: Tensor<2>,
        sh: Tensor<2>,
        appearance: Tensor<2>,
    ) -> (Tensor<2>, Tensor<2>) {
        let h = op::encode(self.params[GRID].clone(), positions, &arch.grid);
        let h = h.matmul(self.matrix(BASE[0])).clamp_min(0.0);
        let out = h.matmul(self.matrix(BASE[1]));
        let n = out.dims()[0];
        let density = trunc_exp(out.clone().slice([0..n, 0..1]) - 1.0);
        let geo = out.slice([0..n, 1..1 + arch.geo_features]);
        let x = Tensor::cat(vec![sh, geo, appearance], 1);
        let x = x.matmul(self.matrix(HEAD[0])).clamp_min(0.0);
        let x = x.matmul(self.matrix(HEAD[1])).clamp_min(0.0);
        let rgb = burn::tensor::activation::sigmoid(x.matmul(self.matrix(HEAD[2])));
        (density, rgb)
    }

    /// Appearance codes of `images` (one index per sample): `[N, A]`.
    pub fn appearance_of(&self, images: Tensor<1, Int>) -> Tensor<2> {
        self.matrix(APPEARANCE).select(0, images)
    }

    /// The mean appearance code, repeated for `n` samples (nerfstudio's render-time choice
    /// for views that have no embedding of their own).
    pub fn mean_appearance(&self, n: usize) -> Tensor<2> {
        self.matrix(APPEARANCE).mean_dim(0).repeat_dim(0, n)
    }
}

/// The SH basis of unit direction `d`, 4 bands (the same real SH as the splats' colours).
pub fn sh_encoding(d: [f32; 3]) -> [f32; SH_DIM] {
    crate::field::gs::sh::basis(3, d)
}
