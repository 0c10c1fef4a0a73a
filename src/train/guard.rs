//! The stopping rules both training loops apply the same way: a step whose loss or gradients
//! are not finite is skipped with a warning (one bad batch should not end a long run), and
//! too many in a row stop the run with [`Diverged`] rather than produce a garbage model; a
//! time limit stops it early with what it has.

use std::time::Instant;

/// More consecutive non-finite steps than the configuration tolerates.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "training diverged: {count} consecutive steps up to step {step} had a non-finite loss or \
     gradient; lower {lower} or check the input images"
)]
pub struct Diverged {
    pub step: u64,
    pub count: u32,
    /// What to lower, in the trainer's terms (its learning-rate settings).
    pub lower: &'static str,
}

/// Counts the skipped steps of a run and the current run of them.
#[derive(Clone, Debug)]
pub struct DivergenceGuard {
    max_bad_steps: u32,
    lower: &'static str,
    bad_run: u32,
    /// Steps skipped so far in this run.
    pub skipped: u64,
}

impl DivergenceGuard {
    /// Tolerates `max_bad_steps` non-finite steps in a row; `lower` names the settings
    /// [`Diverged`] advises to lower.
    pub fn new(max_bad_steps: u32, lower: &'static str) -> Self {
        Self {
            max_bad_steps,
            lower,
            bad_run: 0,
            skipped: 0,
        }
    }

    /// Whether step `step` (1-based) with this loss may be applied: `Ok(false)` skips it.
    pub fn admit(&mut self, step: u64, finite: bool, loss: f32) -> Result<bool, Diverged> {
        if finite {
            self.bad_run = 0;
            return Ok(true);
        }
        self.skipped += 1;
        self.bad_run += 1;
        tracing::warn!(step, loss, "non-finite loss or gradient: step skipped");
        if self.bad_run > self.max_bad_steps {
            return Err(Diverged {
                step,
                count: self.bad_run,
                lower: self.lower,
            });
        }
        Ok(false)
    }
}

/// Whether a run started at `started` has used up `limit_s` seconds (0 = no limit); says so.
pub fn time_limit_reached(started: Instant, limit_s: f64, step: u64) -> bool {
    let reached = limit_s > 0.0 && started.elapsed().as_secs_f64() > limit_s;
    if reached {
        tracing::warn!(step, "time limit of {} s reached; stopping early", limit_s);
    }
    reached
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_finite_step_ends_a_bad_run_and_too_long_a_run_stops() {
        let mut guard = DivergenceGuard::new(2, "nerf.lr");
        assert_eq!(guard.admit(1, false, f32::NAN), Ok(false));
        assert_eq!(guard.admit(2, true, 0.5), Ok(true));
        assert_eq!(guard.admit(3, false, f32::NAN), Ok(false));
        assert_eq!(guard.admit(4, false, f32::INFINITY), Ok(false));
        let err = guard.admit(5, false, f32::NAN).unwrap_err();
        assert_eq!((err.step, err.count, guard.skipped), (5, 3, 4));
        let text = err.to_string();
        assert!(
            text.contains("non-finite") && text.contains("lower nerf.lr"),
            "{text}"
        );
    }
}
