//! Adaptive density control, after gsplat's default strategy: accumulate each splat's
//! screen-space mean gradient (NDC units) over the views that saw it; every `refine_every`
//! steps inside [refine_start, refine_stop) grow splats whose mean gradient exceeds
//! `grow_grad2d` — clone the small ones, split the large ones in two samples of themselves
//! with scales / 1.6 — then prune the nearly transparent, after the first opacity reset the
//! oversized in 3D (off by default), and those whose projected radius exceeded a fraction of
//! the image in some view since the last refinement (the screen-space rule, which catches the
//! near-camera floaters that a 3D size rule misses and that 3D rule's scene-scale threshold
//! cannot tell from a large background splat); every `reset_every` steps clamp all opacities
//! to 2 × the prune threshold. When each of these happens is the run's [`Schedule`]. A cap on
//! the splat count keeps growth to the highest-gradient candidates.

use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use rand_distr_free::standard_normal;

use super::config::GsConfig;
use super::schedule::Schedule;
use crate::field::gs::splats::{Group, Splats, logit};
use crate::train::adam::AdamState;

/// Floats per splat of each group's tensor, in group order: the rows Adam's moments are
/// edited by, as the splats' own.
const STRIDES: [usize; 6] = [
    Group::Means.stride(),
    Group::LogScales.stride(),
    Group::Quats.stride(),
    Group::OpacityLogits.stride(),
    Group::ShDc.stride(),
    Group::ShRest.stride(),
];

/// Running statistics between refinements.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DensifyState {
    pub grad_accum: Vec<f32>,
    pub count: Vec<u32>,
    /// Largest projected radius (fraction of the larger image side) since the last refinement.
    pub max_radius2d: Vec<f32>,
}

/// What one refinement did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RefineReport {
    pub cloned: usize,
    pub split: usize,
    pub pruned: usize,
}

impl DensifyState {
    pub fn new(n: usize) -> Self {
        Self {
            grad_accum: vec![0.0; n],
            count: vec![0; n],
            max_radius2d: vec![0.0; n],
        }
    }

    pub fn accumulate(&mut self, mean2d_norm: &[f32], visible: &[bool], radius2d: &[f32]) {
        for i in 0..self.count.len().min(visible.len()) {
            if visible[i] {
                self.grad_accum[i] += mean2d_norm[i];
                self.count[i] += 1;
            }
            if let Some(&r) = radius2d.get(i) {
                self.max_radius2d[i] = self.max_radius2d[i].max(r);
            }
        }
    }

    fn reset(&mut self, n: usize) {
        *self = Self::new(n);
    }
}

/// [`DensifyState`] on the device, for runs whose splats stay there (GPU runs): each step adds
/// the rasteriser's probe with a few elementwise operations instead of reading `[N, 2]` back,
/// and the host copy is refreshed only where it is read (refinement, checkpoints, the end).
/// The counts are floats, exact below 2²⁴ steps.
#[derive(Clone, Debug)]
pub struct DeviceStats {
    grad_accum: Tensor<1>,
    count: Tensor<1>,
    max_radius2d: Tensor<1>,
}

impl DeviceStats {
    pub fn upload(state: &DensifyState, device: &Device) -> Self {
        let tensor = |values: Vec<f32>| {
            let n = values.len();
            Tensor::<1>::from_data(TensorData::new(values, [n]), device)
        };
        Self {
            grad_accum: tensor(state.grad_accum.clone()),
            count: tensor(state.count.iter().map(|&c| c as f32).collect()),
            max_radius2d: tensor(state.max_radius2d.clone()),
        }
    }

    /// The device side of [`DensifyState::accumulate`], from the probe's gradient `[N, 2]` =
    /// (‖∂L/∂μ₂‖, radius), radius > 0 meaning visible.
    pub fn accumulate(&mut self, probe: Tensor<2>) {
        let n = self.count.dims()[0];
        let norm = probe.clone().narrow(1, 0, 1).reshape([n]);
        let radius = probe.narrow(1, 1, 1).reshape([n]);
        let visible = radius.clone().greater_elem(0.0).float();
        self.grad_accum = self.grad_accum.clone() + norm * visible.clone();
        self.count = self.count.clone() + visible;
        self.max_radius2d = self.max_radius2d.clone().max_pair(radius);
    }

    /// Overwrites `state` with the device's statistics.
    pub fn download(&self, state: &mut DensifyState) {
        let values = |t: &Tensor<1>| crate::compute::tensor_values(t.clone());
        state.grad_accum = values(&self.grad_accum);
        state.count = values(&self.count).iter().map(|&c| c as u32).collect();
        state.max_radius2d = values(&self.max_radius2d);
    }
}

/// Small normal sampler (Box–Muller) so the crate needs no extra distribution dependency.
mod rand_distr_free {
    use rand::Rng;
    pub fn standard_normal(rng: &mut impl Rng) -> f32 {
        let u1: f32 = rng.random_range(f32::EPSILON..1.0);
        let u2: f32 = rng.random::<f32>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f32::consts::PI * u2).cos()
    }
}

/// Runs what `schedule` plans after the optimisation step of 0-based `index`, if anything.
#[allow(clippy::too_many_arguments)]
pub fn refine(
    index: u64,
    schedule: &Schedule,
    cfg: &GsConfig,
    scene_scale: f32,
    splats: &mut Splats,
    adam: &mut AdamState,
    state: &mut DensifyState,
    rng: &mut impl Rng,
) -> Option<RefineReport> {
    let mut report = None;
    if schedule.refines_after(index) {
        let (mut r, origins) = grow(cfg, scene_scale, splats, adam, state, rng);
        // Clones and split children inherit their source's screen size, as in gsplat.
        let radii: Vec<f32> = origins.iter().map(|&o| state.max_radius2d[o]).collect();
        let size_check = schedule.after_first_reset(index);
        r.pruned = prune(cfg, size_check, scene_scale, &radii, splats, adam);
        state.reset(splats.len());
        report = Some(r);
    }
    if schedule.resets_after(index) {
        let cap = logit(cfg.prune_opacity * 2.0);
        splats
            .group_mut(Group::OpacityLogits)
            .iter_mut()
            .for_each(|o| *o = o.min(cap));
        adam.reset_tensor(Group::OpacityLogits.index());
    }
    report
}

fn grow(
    cfg: &GsConfig,
    scene_scale: f32,
    splats: &mut Splats,
    adam: &mut AdamState,
    state: &DensifyState,
    rng: &mut impl Rng,
) -> (RefineReport, Vec<usize>) {
    let n = splats.len();
    let mut candidates: Vec<(usize, f32)> = (0..n)
        .filter_map(|i| {
            let avg = state.grad_accum[i] / state.count[i].max(1) as f32;
            (state.count[i] > 0 && avg > cfg.grow_grad2d).then_some((i, avg))
        })
        .collect();
    // A split adds one splat net, a clone one: growth = candidates. Keep the strongest under the cap.
    let room = cfg.max_splats.saturating_sub(n);
    if candidates.len() > room {
        candidates.sort_by(|a, b| b.1.total_cmp(&a.1));
        candidates.truncate(room);
    }
    let small = |i: usize| splats.max_scale(i) <= cfg.grow_scale3d * scene_scale;
    let clone_idx: Vec<usize> = candidates
        .iter()
        .map(|c| c.0)
        .filter(|&i| small(i))
        .collect();
    let split_idx: Vec<usize> = candidates
        .iter()
        .map(|c| c.0)
        .filter(|&i| !small(i))
        .collect();
    splats.append_copies(&clone_idx);
    adam.grow_zero_rows(&STRIDES, clone_idx.len());
    // Each split splat becomes two samples from its own Gaussian, scales shrunk by 1.6.
    let first_new = splats.len();
    let doubled: Vec<usize> = split_idx.iter().chain(&split_idx).copied().collect();
    splats.append_copies(&doubled);
    adam.grow_zero_rows(&STRIDES, doubled.len());
    let shrink = 1.6f32.ln();
    for (k, &src) in doubled.iter().enumerate() {
        let q = splats.get(Group::Quats, src).to_vec();
        let ls = splats.get(Group::LogScales, src).to_vec();
        let scale = [ls[0].exp(), ls[1].exp(), ls[2].exp()];
        let local = [
            scale[0] * standard_normal(rng),
            scale[1] * standard_normal(rng),
            scale[2] * standard_normal(rng),
        ];
        let offset = rotate(&q, local);
        let dst = first_new + k;
        let m = splats.get_mut(Group::Means, dst);
        for a in 0..3 {
            m[a] += offset[a];
        }
        splats
            .get_mut(Group::LogScales, dst)
            .iter_mut()
            .for_each(|s| *s -= shrink);
    }
    let mut keep = vec![true; splats.len()];
    for &i in &split_idx {
        keep[i] = false;
    }
    splats.retain(&keep);
    adam.retain_rows(&STRIDES, &keep);
    // Which splat of before the growth each splat of after it came from.
    let origins: Vec<usize> = (0..n)
        .chain(clone_idx.iter().copied())
        .chain(doubled.iter().copied())
        .zip(&keep)
        .filter_map(|(o, &k)| k.then_some(o))
        .collect();
    (
        RefineReport {
            cloned: clone_idx.len(),
            split: split_idx.len(),
            pruned: 0,
        },
        origins,
    )
}

/// `after_first_reset` gates the 3D size rule as gsplat does (with resets off, never);
/// `radii[i]` is splat i's largest projected radius since the last refinement.
fn prune(
    cfg: &GsConfig,
    after_first_reset: bool,
    scene_scale: f32,
    radii: &[f32],
    splats: &mut Splats,
    adam: &mut AdamState,
) -> usize {
    let check_size = cfg.prune_scale3d > 0.0 && after_first_reset;
    let check_screen = cfg.prune_scale2d > 0.0;
    let keep: Vec<bool> = (0..splats.len())
        .map(|i| {
            let transparent = splats.opacity(i) < cfg.prune_opacity;
            let huge = check_size && splats.max_scale(i) > cfg.prune_scale3d * scene_scale;
            let huge_on_screen = check_screen && radii[i] > cfg.prune_scale2d;
            !(transparent || huge || huge_on_screen)
        })
        .collect();
    let removed = keep.iter().filter(|k| !**k).count();
    // Never prune everything: an empty model cannot recover.
    if removed == splats.len() {
        return 0;
    }
    splats.retain(&keep);
    adam.retain_rows(&STRIDES, &keep);
    removed
}

/// Rotates `v` by quaternion `q` (w, x, y, z; normalised here).
fn rotate(q: &[f32], v: [f32; 3]) -> [f32; 3] {
    let (_, _, r) = crate::field::gs::raster::quat_to_rot([q[0], q[1], q[2], q[3]]);
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::gs::splats::from_points;
    use rand::SeedableRng;

    /// The device statistics follow the host's over steps where splats are culled, seen with a
    /// zero gradient and seen, from a non-empty starting state (a resumed run's).
    #[test]
    fn device_statistics_match_the_host_accumulation() {
        let n = 7;
        let mut host = DensifyState::new(n);
        host.accumulate(&[0.5; 7], &[true; 7], &[0.01; 7]);
        let device = Device::flex();
        let mut on_device = DeviceStats::upload(&host, &device);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        for _ in 0..5 {
            let radius: Vec<f32> = (0..n)
                .map(|_| {
                    if rng.random_bool(0.3) {
                        0.0
                    } else {
                        rng.random_range(0.001..0.2)
                    }
                })
                .collect();
            let norm: Vec<f32> = radius
                .iter()
                .map(|&r| {
                    if r > 0.0 {
                        rng.random_range(0.0..0.01)
                    } else {
                        0.0
                    }
                })
                .collect();
            let visible: Vec<bool> = radius.iter().map(|&r| r > 0.0).collect();
            host.accumulate(&norm, &visible, &radius);
            let probe: Vec<f32> = norm
                .iter()
                .zip(&radius)
                .flat_map(|(&a, &r)| [a, r])
                .collect();
            on_device.accumulate(Tensor::<2>::from_data(
                TensorData::new(probe, [n, 2]),
                &device,
            ));
        }
        let mut downloaded = DensifyState::new(0);
        on_device.download(&mut downloaded);
        assert_eq!(downloaded.count, host.count);
        assert_eq!(downloaded.max_radius2d, host.max_radius2d);
        for (a, b) in downloaded.grad_accum.iter().zip(&host.grad_accum) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        assert!(host.count.iter().any(|&c| c < 6) && host.count.iter().any(|&c| c > 1));
    }

    /// The configuration's intervals taken as absolute steps, in a run long enough that the
    /// recovery stretch is far away.
    fn absolute(cfg: GsConfig) -> (GsConfig, Schedule) {
        let cfg = GsConfig {
            schedule_steps: 0,
            ..cfg
        };
        let schedule = Schedule::new(&cfg, 1_000_000);
        (cfg, schedule)
    }

    #[test]
    fn grows_high_gradient_splats_and_prunes_transparent_ones() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        let pts: Vec<[f32; 3]> = (0..4).map(|i| [i as f32, 0.0, 0.0]).collect();
        let mut splats = from_points(&pts, &[], 0.5, &mut rng);
        // Splat 0 small (cloned), splat 1 large (split), splat 2 transparent (pruned), 3 untouched.
        splats
            .get_mut(Group::LogScales, 0)
            .iter_mut()
            .for_each(|s| *s = (0.001f32).ln());
        splats
            .get_mut(Group::LogScales, 1)
            .iter_mut()
            .for_each(|s| *s = (0.5f32).ln());
        splats.group_mut(Group::OpacityLogits)[2] = logit(0.001);
        let mut adam = AdamState::zeros(&splats.data, 1e-15);
        let mut state = DensifyState::new(4);
        state.accumulate(&[1.0, 1.0, 0.0, 0.0], &[true; 4], &[0.01; 4]);
        let (cfg, schedule) = absolute(GsConfig {
            refine_start: 0,
            refine_every: 10,
            refine_stop: 1000,
            reset_every: 500,
            ..GsConfig::default()
        });
        let r = refine(
            10,
            &schedule,
            &cfg,
            1.0,
            &mut splats,
            &mut adam,
            &mut state,
            &mut rng,
        )
        .unwrap();
        assert_eq!(
            r,
            RefineReport {
                cloned: 1,
                split: 1,
                pruned: 1
            }
        );
        // 4 + 1 clone + 2 halves − 1 split original − 1 pruned = 5
        assert_eq!(splats.len(), 5);
        assert_eq!(adam.m[Group::Means.index()].len(), 15);
        let halves: Vec<usize> = (0..5)
            .filter(|&i| (splats.max_scale(i) - 0.5 / 1.6).abs() < 1e-4)
            .collect();
        assert_eq!(halves.len(), 2);
        assert_eq!(state.count.len(), 5);
    }

    #[test]
    fn cap_limits_growth_and_reset_clamps_opacity() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let pts: Vec<[f32; 3]> = (0..10).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
        let mut splats = from_points(&pts, &[], 0.9, &mut rng);
        let mut adam = AdamState::zeros(&splats.data, 1e-15);
        let mut state = DensifyState::new(10);
        state.accumulate(&[1.0; 10], &[true; 10], &[0.01; 10]);
        let (cfg, schedule) = absolute(GsConfig {
            refine_start: 0,
            refine_every: 100,
            refine_stop: 1000,
            reset_every: 100,
            max_splats: 13,
            ..GsConfig::default()
        });
        refine(
            100,
            &schedule,
            &cfg,
            1.0,
            &mut splats,
            &mut adam,
            &mut state,
            &mut rng,
        )
        .unwrap();
        assert_eq!(splats.len(), 13);
        assert!((0..13).all(|i| splats.opacity(i) <= cfg.prune_opacity * 2.0 + 1e-6));
    }
    #[test]
    fn oversized_splats_are_pruned_after_the_first_reset_only_when_asked() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(6);
        let pts: Vec<[f32; 3]> = (0..3).map(|i| [i as f32, 0.0, 0.0]).collect();
        let base = {
            let mut s = from_points(&pts, &[], 0.5, &mut rng);
            for i in 0..3 {
                let size: f32 = if i == 1 { 2.0 } else { 0.01 };
                s.get_mut(Group::LogScales, i)
                    .iter_mut()
                    .for_each(|v| *v = size.ln());
            }
            s
        };
        let run = |prune_scale3d: f32, step: u64| {
            let mut splats = base.clone();
            let mut adam = AdamState::zeros(&splats.data, 1e-15);
            let mut state = DensifyState::new(3);
            let (cfg, schedule) = absolute(GsConfig {
                refine_start: 0,
                refine_every: 10,
                refine_stop: 1000,
                reset_every: 100,
                prune_scale3d,
                ..GsConfig::default()
            });
            let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
            refine(
                step,
                &schedule,
                &cfg,
                1.0,
                &mut splats,
                &mut adam,
                &mut state,
                &mut rng,
            )
            .unwrap()
            .pruned
        };
        assert_eq!(run(0.1, 110), 1, "2.0 > 0.1 × scene scale after the reset");
        assert_eq!(run(0.1, 90), 0, "not before the first reset");
        assert_eq!(run(0.0, 110), 0, "0 turns the rule off (the default)");
        assert_eq!(GsConfig::default().prune_scale3d, 0.0);
    }

    #[test]
    fn splats_too_large_on_screen_are_pruned_and_growth_keeps_their_sizes() {
        let pts: Vec<[f32; 3]> = (0..4).map(|i| [i as f32, 0.0, 0.0]).collect();
        let base = from_points(&pts, &[], 0.5, &mut rand_pcg::Pcg64::seed_from_u64(8));
        let run = |prune_scale2d: f32| {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
            let mut splats = base.clone();
            let mut adam = AdamState::zeros(&splats.data, 1e-15);
            let mut state = DensifyState::new(4);
            // Splat 1 covered 40 % of the image in some view; splat 0 will be cloned (high
            // gradient, small) and its clone must inherit its (small) screen size.
            state.accumulate(&[1.0, 0.0, 0.0, 0.0], &[true; 4], &[0.02, 0.05, 0.01, 0.0]);
            state.accumulate(&[1.0, 0.0, 0.0, 0.0], &[true; 4], &[0.01, 0.4, 0.01, 0.0]);
            splats
                .get_mut(Group::LogScales, 0)
                .iter_mut()
                .for_each(|s| *s = (0.001f32).ln());
            let (cfg, schedule) = absolute(GsConfig {
                refine_start: 0,
                refine_every: 10,
                refine_stop: 1000,
                reset_every: 0,
                prune_scale2d,
                ..GsConfig::default()
            });
            let r = refine(
                10,
                &schedule,
                &cfg,
                1.0,
                &mut splats,
                &mut adam,
                &mut state,
                &mut rng,
            )
            .unwrap();
            (r, splats.len(), state.max_radius2d.len())
        };
        let (on, len_on, stats_on) = run(0.15);
        assert_eq!((on.cloned, on.pruned), (1, 1));
        assert_eq!((len_on, stats_on), (4, 4));
        let (off, len_off, _) = run(0.0);
        assert_eq!((off.cloned, off.pruned), (1, 0));
        assert_eq!(len_off, 5);
        // A culled splat (radius 0) never counts as large.
        let (tight, _, _) = run(0.03);
        assert_eq!(
            tight.pruned, 1,
            "only splat 1 (0.4) exceeds 0.03; the clone kept 0.02"
        );
    }
}
