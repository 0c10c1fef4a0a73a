//! The NeRF's schedules: one learning rate for every tensor, decaying exponentially from `lr`
//! to `lr_final` over the run (rather than over nerfacto's fixed 200 000 steps, so a short CPU
//! run still anneals), and nerfacto's cadence of proposal-field updates (every step at first,
//! then one in up to `proposal_update_every` steps by the end of the warm-up).

use crate::field::nerf::{NerfConfig, sampler};
use crate::train::adam::exponential_lr;

/// Learning rate at `step`: exponential from `lr` to `lr_final` over `steps`.
pub fn learning_rate(cfg: &NerfConfig, step: u64) -> f32 {
    exponential_lr(cfg.lr, cfg.lr_final / cfg.lr, step, cfg.steps)
}

/// Which steps give the proposal fields gradients (`sampler::update_interval`); between
/// them the fields run as constants, which also skips their backward.
#[derive(Clone, Debug, Default)]
pub struct ProposalUpdates {
    since_update: u64,
}

impl ProposalUpdates {
    /// Whether the step of 0-based `step` updates the proposal fields (called once per step).
    pub fn due(&mut self, step: u64, cfg: &NerfConfig) -> bool {
        self.since_update += 1;
        let interval =
            sampler::update_interval(step, cfg.proposal_warmup, cfg.proposal_update_every);
        let update = self.since_update as f64 > interval || step < 10;
        if update {
            self.since_update = 0;
        }
        update
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_decays_from_lr_to_lr_final() {
        let cfg = NerfConfig {
            steps: 100,
            lr: 1e-2,
            lr_final: 1e-4,
            ..NerfConfig::default()
        };
        assert!((learning_rate(&cfg, 0) - 1e-2).abs() < 1e-8);
        assert!((learning_rate(&cfg, 50) - 1e-3).abs() < 1e-7);
        assert!((learning_rate(&cfg, 100) - 1e-4).abs() < 1e-9);
        assert!((learning_rate(&cfg, 500) - 1e-4).abs() < 1e-9);
    }

    #[test]
    fn proposals_update_every_step_at_first_then_less_often() {
        let cfg = NerfConfig {
            proposal_warmup: 100,
            proposal_update_every: 5,
            ..NerfConfig::default()
        };
        let mut updates = ProposalUpdates::default();
        let due: Vec<bool> = (0..200).map(|step| updates.due(step, &cfg)).collect();
        assert!(due[..10].iter().all(|&d| d));
        let late = due[150..].iter().filter(|&&d| d).count();
        // After the warm-up an update needs more than 5 steps since the last: one in six.
        assert!((8..=9).contains(&late), "{late}");
    }
}
