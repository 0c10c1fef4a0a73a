//! The refinement schedule of one splat-training run: when to grow and prune, when to reset
//! opacities, when to switch on the next SH band.
//!
//! The `[gs]` section writes these for a reference run of `schedule_steps` steps (gsplat's
//! 30 000 by default) and every run scales them to its own length, as gsplat's `steps_scaler`
//! does: a 7000-step run refines until step 3500, not 15 000. The *intervals* (refine every,
//! reset every, next SH band every) shrink with the run only down to `min_interval_scale` of
//! their reference (0.25): scaled all the way, a 1000-step run would densify every 3 steps, on
//! statistics from 3 views, and reset opacities every 100 steps, faster than a reset recovers.
//! Two guards hold for every run length, whatever the configuration says:
//!
//! - nothing refines or resets after the last optimisation step (the model written is always
//!   an optimised one), and
//! - nothing refines or resets in the last `recovery_steps` steps (500, at most a quarter of
//!   the run): an opacity reset makes every splat nearly transparent and a split leaves
//!   unoptimised children, which need steps to recover. On llff_fern (3000 steps, reset at
//!   750) the training PSNR fell from 25.3 to 14.2 dB and needed 140 steps to climb back, so
//!   the default leaves over three times that.
//!
//! Steps are counted as gsplat counts them: `index` is the 0-based index of the optimisation
//! step just taken; a run of `steps` steps has indices `0..steps`.

use serde::Serialize;

use super::config::GsConfig;

/// The schedule actually used by a run (written to the run record).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Schedule {
    /// Optimisation steps in the run.
    pub steps: u64,
    /// `steps / schedule_steps` (1 when the configuration is already absolute).
    pub scale: f64,
    pub refine_start: u64,
    pub refine_stop: u64,
    pub refine_every: u64,
    /// 0 = never.
    pub reset_every: u64,
    pub sh_degree_interval: u64,
    /// No refinement or reset at or after this step index.
    pub quiet_from: u64,
}

/// The recovery stretch of a run: `recovery_steps`, but at most a quarter of the run (a short
/// run would otherwise never refine), and at least the last step.
fn quiet_tail(recovery_steps: u64, steps: u64) -> u64 {
    recovery_steps.min(steps / 4).max(1)
}

impl Schedule {
    /// The schedule for a run of `steps` steps under `cfg`.
    pub fn new(cfg: &GsConfig, steps: u64) -> Self {
        let scale = if cfg.schedule_steps == 0 {
            1.0
        } else {
            steps as f64 / cfg.schedule_steps as f64
        };
        let scaled = |v: u64| (v as f64 * scale).round() as u64;
        let interval_scale = if cfg.schedule_steps == 0 {
            1.0
        } else {
            scale.max(cfg.min_interval_scale as f64)
        };
        // Intervals never fall to 0: an interval of 0 steps means "every step" to a modulo.
        let interval = |v: u64| ((v as f64 * interval_scale).round() as u64).max(1);
        Self {
            steps,
            scale,
            refine_start: scaled(cfg.refine_start),
            refine_stop: scaled(cfg.refine_stop),
            refine_every: interval(cfg.refine_every),
            reset_every: if cfg.reset_every == 0 {
                0
            } else {
                interval(cfg.reset_every)
            },
            sh_degree_interval: interval(cfg.sh_degree_interval),
            quiet_from: steps.saturating_sub(quiet_tail(cfg.recovery_steps, steps)),
        }
    }

    fn active(&self, index: u64) -> bool {
        index < self.refine_stop && index < self.quiet_from
    }

    /// Whether densification runs after step `index`.
    pub fn refines_after(&self, index: u64) -> bool {
        self.active(index) && index > self.refine_start && index.is_multiple_of(self.refine_every)
    }

    /// Whether opacities are reset after step `index`.
    pub fn resets_after(&self, index: u64) -> bool {
        self.active(index)
            && self.reset_every > 0
            && index > 0
            && index.is_multiple_of(self.reset_every)
    }

    /// Whether `index` lies past the first opacity reset (gsplat prunes oversized splats
    /// only then: before it, large splats are still the initial, unrefined ones).
    pub fn after_first_reset(&self, index: u64) -> bool {
        self.reset_every > 0 && index > self.reset_every
    }

    /// The SH degree in use at step `index`.
    pub fn sh_degree(&self, index: u64, max_degree: u32) -> u32 {
        ((index / self.sh_degree_interval) as u32).min(max_degree)
    }

    /// One line for the console and the log.
    pub fn describe(&self) -> String {
        let reset = if self.reset_every == 0 {
            "never".to_string()
        } else {
            format!("every {}", self.reset_every)
        };
        format!(
            "{} steps (×{:.3} of the configured schedule): refine every {} from {} to {}, \
             opacity reset {reset}, next SH band every {}, nothing after step {}",
            self.steps,
            self.scale,
            self.refine_every,
            self.refine_start,
            self.refine_stop.min(self.quiet_from),
            self.sh_degree_interval,
            self.quiet_from,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn default_schedule_scales_with_the_run_like_gsplat() {
        let cfg = GsConfig::default();
        let full = Schedule::new(&cfg, 30_000);
        assert_eq!(
            (
                full.refine_start,
                full.refine_stop,
                full.refine_every,
                full.reset_every
            ),
            (500, 15_000, 100, 3000)
        );
        let half = Schedule::new(&cfg, 15_000);
        assert_eq!(
            (
                half.refine_start,
                half.refine_stop,
                half.refine_every,
                half.reset_every,
                half.sh_degree_interval
            ),
            (250, 7500, 50, 1500, 500)
        );
        // Below a quarter of the reference, the stretches keep shrinking but the intervals stop.
        let short = Schedule::new(&cfg, 3000);
        assert_eq!(
            (
                short.refine_start,
                short.refine_stop,
                short.refine_every,
                short.reset_every,
                short.sh_degree_interval
            ),
            (50, 1500, 25, 750, 250)
        );
        let fully = Schedule::new(
            &GsConfig {
                min_interval_scale: 0.0,
                ..GsConfig::default()
            },
            3000,
        );
        assert_eq!((fully.refine_every, fully.reset_every), (10, 300));
        let absolute = Schedule::new(
            &GsConfig {
                schedule_steps: 0,
                ..GsConfig::default()
            },
            3000,
        );
        assert_eq!(absolute.refine_stop, 15_000);
        assert_eq!(absolute.reset_every, 3000);
    }

    /// The bug this module fixes: 3000 steps with an absolute reset every 3000 reset the
    /// opacities after the last step and the written model was transparent.
    #[test]
    fn absolute_schedule_never_resets_on_the_last_step() {
        let cfg = GsConfig {
            schedule_steps: 0,
            ..GsConfig::default()
        };
        let s = Schedule::new(&cfg, 3000);
        assert!(!(0..3000).any(|i| s.resets_after(i)));
        assert!(!(2500..3000).any(|i| s.refines_after(i)));
        assert!(s.refines_after(2400));
    }

    #[test]
    fn sh_degree_steps_up_and_caps() {
        let s = Schedule::new(&GsConfig::default(), 30_000);
        assert_eq!(s.sh_degree(0, 3), 0);
        assert_eq!(s.sh_degree(999, 3), 0);
        assert_eq!(s.sh_degree(1000, 3), 1);
        assert_eq!(s.sh_degree(29_999, 3), 3);
        assert_eq!(s.sh_degree(29_999, 1), 1);
    }

    fn check_quiet_tail(cfg: &GsConfig, steps: u64) -> Result<(), TestCaseError> {
        let s = Schedule::new(cfg, steps);
        let tail = quiet_tail(cfg.recovery_steps, steps);
        // Every index of the run plus a margin past its end (a resumed run asks about those).
        for index in steps.saturating_sub(tail)..steps + 2 * tail + 10 {
            prop_assert!(
                !s.refines_after(index) && !s.resets_after(index),
                "steps {steps}: activity after index {index} ({})",
                s.describe()
            );
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        /// Run lengths from 1 to 40 000, biased to multiples of the refine and reset
        /// intervals (scaled or absolute) and their neighbours: nothing happens in the
        /// recovery stretch nor after the last step.
        #[test]
        fn nothing_refines_or_resets_in_the_last_stretch(
            base in 1u64..40_000,
            snap in 0usize..4,
            delta in -1i64..=1,
            absolute in any::<bool>(),
            recovery in 1u64..1500,
            refine_every in 1u64..400,
            reset_every in 0u64..5000,
        ) {
            let cfg = GsConfig {
                schedule_steps: if absolute { 0 } else { 30_000 },
                recovery_steps: recovery,
                refine_every,
                reset_every,
                refine_stop: 50_000,
                ..GsConfig::default()
            };
            let period = [1, refine_every, reset_every.max(1), 100][snap];
            let snapped = (base / period).max(1) * period;
            let steps = (snapped as i64 + delta).clamp(1, 40_000) as u64;
            check_quiet_tail(&cfg, steps)?;
        }
    }

    #[test]
    fn every_multiple_of_the_default_intervals_is_safe() {
        for cfg in [
            GsConfig::default(),
            GsConfig {
                schedule_steps: 0,
                ..GsConfig::default()
            },
        ] {
            for steps in (100..=40_000).step_by(100) {
                check_quiet_tail(&cfg, steps).unwrap();
            }
        }
    }
}
