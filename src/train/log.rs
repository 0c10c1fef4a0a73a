//! The step log both trainers keep: the training curve as exponential moving averages of the
//! loss and PSNR (a single batch is too noisy to read), sampled every 10 steps into the run's
//! history (the run record's `history`), shown on the progress bar and, every 100 steps, in
//! the log, which is what batch runs without a terminal show.

use indicatif::ProgressBar;
use serde::Serialize;

/// A sample of the training curve.
#[derive(Clone, Debug, Serialize)]
pub struct StepLog {
    pub step: u64,
    pub loss: f32,
    pub psnr: f32,
    /// The splat count (the splat trainer's model grows and shrinks; the NeRF's does not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub splats: Option<usize>,
}

/// What a training step that counted reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStats {
    pub loss: f32,
    /// PSNR of the prediction over the pixels that count.
    pub psnr: f32,
}

/// The moving averages, the bar and the history of a run.
pub struct Curve {
    event: &'static str,
    steps: u64,
    bar: Option<ProgressBar>,
    ema_loss: f32,
    ema_psnr: f32,
    pub history: Vec<StepLog>,
}

impl Curve {
    /// A curve for a run of `steps` steps starting after `start_step`, with a bar labelled
    /// `label` when `show_progress`; `event` is the log events' message.
    pub fn new(
        label: &'static str,
        event: &'static str,
        steps: u64,
        start_step: u64,
        show_progress: bool,
    ) -> Self {
        let bar = show_progress.then(|| {
            let b = crate::progress::bar(steps, label);
            b.set_position(start_step);
            b
        });
        Self {
            event,
            steps,
            bar,
            ema_loss: f32::NAN,
            ema_psnr: f32::NAN,
            history: Vec::new(),
        }
    }

    /// Adds step `step`'s loss and PSNR (`splats`: the model's size after it, if it varies).
    pub fn record(&mut self, step: u64, stats: StepStats, splats: Option<usize>) {
        let StepStats { loss, psnr } = stats;
        self.ema_loss = if self.ema_loss.is_nan() {
            loss
        } else {
            0.9 * self.ema_loss + 0.1 * loss
        };
        self.ema_psnr = if self.ema_psnr.is_nan() {
            psnr
        } else {
            0.9 * self.ema_psnr + 0.1 * psnr
        };
        if step.is_multiple_of(10) || step == self.steps {
            if let Some(b) = &self.bar {
                b.set_position(step);
                b.set_message(self.message(splats));
            }
            if step.is_multiple_of(100) {
                tracing::info!(
                    step,
                    loss = self.ema_loss,
                    psnr = self.ema_psnr,
                    splats,
                    "{}",
                    self.event
                );
            }
            self.history.push(StepLog {
                step,
                loss: self.ema_loss,
                psnr: self.ema_psnr,
                splats,
            });
        }
    }

    /// Leaves the bar at the run's last averages.
    pub fn finish(&self, splats: Option<usize>) {
        if let Some(b) = &self.bar {
            b.finish_with_message(self.message(splats));
        }
    }

    fn message(&self, splats: Option<usize>) -> String {
        let (loss, psnr) = (self.ema_loss, self.ema_psnr);
        match splats {
            Some(n) => format!("loss {loss:.4} psnr {psnr:.2} splats {n}"),
            None => format!("loss {loss:.4} psnr {psnr:.2}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_history_samples_the_moving_averages_every_ten_steps_and_at_the_end() {
        let mut curve = Curve::new("train nerf", "training nerf", 25, 0, false);
        for step in 1..=25 {
            let (loss, psnr) = (step as f32, 2.0 * step as f32);
            curve.record(step, StepStats { loss, psnr }, None);
        }
        let steps: Vec<u64> = curve.history.iter().map(|s| s.step).collect();
        assert_eq!(steps, [10, 20, 25]);
        // The average lags the rising loss and starts at the first value.
        let first = &curve.history[0];
        assert!(first.loss > 1.0 && first.loss < 10.0, "{}", first.loss);
        assert!((first.psnr - 2.0 * first.loss).abs() < 1e-4);
        let json = serde_json::to_string(first).unwrap();
        assert!(!json.contains("splats"), "{json}");
        let mut gs = Curve::new("train gs", "training", 10, 0, false);
        let stats = StepStats {
            loss: 0.5,
            psnr: 20.0,
        };
        gs.record(10, stats, Some(7));
        let json = serde_json::to_string(&gs.history[0]).unwrap();
        assert!(json.contains("\"splats\":7"), "{json}");
    }
}
