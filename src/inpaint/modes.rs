//! The ways of filling the views that the evaluation compares (per view, warping propagation,
//! propagation with real background from other views), and scoring each against ground truth:
//! what the inpainting tests, `benches/inpaint.rs` and `benches/phantom.rs` report.

use crate::image::RgbImage;

/// One way of filling the views, as compared in the evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Every view inpainted on its own.
    PerView,
    /// Warping-based propagation with key views (the paper).
    Warp,
    /// Propagation, with real background from other views first.
    WarpBackground,
}

impl Mode {
    pub const ALL: [Mode; 3] = [Mode::PerView, Mode::Warp, Mode::WarpBackground];

    pub fn label(self) -> &'static str {
        match self {
            Mode::PerView => "per-view inpainting",
            Mode::Warp => "warping propagation",
            Mode::WarpBackground => "propagation + background from views",
        }
    }

    /// `base` with this mode's switches set.
    pub fn config(self, base: &super::InpaintConfig) -> super::InpaintConfig {
        let mut c = base.clone();
        c.propagation = match self {
            Mode::PerView => super::Propagation::PerView,
            _ => super::Propagation::Warp,
        };
        c.background_from_views = self == Mode::WarpBackground;
        c
    }
}

/// What one mode achieved on a scene with ground truth.
#[derive(Clone, Debug)]
pub struct ModeScore {
    pub mode: Mode,
    /// Mean over views of the PSNR inside the mask against the truth.
    pub psnr_in_mask: f64,
    /// Largest change to any pixel outside the masks (must be 0).
    pub max_change_outside: f32,
    /// Mean over views of the fraction of masked pixels invented.
    pub invented: f64,
    pub seconds_per_view: f64,
}

/// Fills `set` in each mode and scores it against `truth`.
pub fn score_modes(
    set: &super::ViewSet,
    truth: &[RgbImage],
    inpainter: &dyn super::Inpainter,
    base: &super::InpaintConfig,
) -> Result<Vec<ModeScore>, super::InpaintError> {
    let mut scores = Vec::new();
    for mode in Mode::ALL {
        let start = std::time::Instant::now();
        let fill = super::fill_views(set, inpainter, &mode.config(base))?;
        let seconds_per_view = start.elapsed().as_secs_f64() / set.images.len().max(1) as f64;
        let (mut psnr_sum, mut n, mut max_change) = (0.0, 0usize, 0.0f32);
        for (v, out) in fill.images.iter().enumerate() {
            let mask = &set.union_masks[v];
            if let Ok(p) = crate::eval::metrics::psnr_masked(out, &truth[v], mask) {
                psnr_sum += p.min(99.0);
                n += 1;
            }
            for ((x, y, p), q) in out.enumerate_pixels().zip(set.images[v].pixels()) {
                if !mask.get(x as i64, y as i64) {
                    for c in 0..3 {
                        max_change = max_change.max((p[c] - q[c]).abs());
                    }
                }
            }
        }
        let invented = fill
            .reports
            .iter()
            .map(|r| r.fraction_invented)
            .sum::<f64>()
            / fill.reports.len().max(1) as f64;
        scores.push(ModeScore {
            mode,
            psnr_in_mask: psnr_sum / n.max(1) as f64,
            max_change_outside: max_change,
            invented,
            seconds_per_view,
        });
    }
    Ok(scores)
}

/// The scores as a plain-text table.
pub fn format_scores(title: &str, scores: &[ModeScore]) -> String {
    let mut s = format!(
        "{title}\n{:<38} {:>12} {:>10} {:>10} {:>12}\n",
        "mode", "PSNR mask", "invented", "s/view", "max Δ outside"
    );
    for m in scores {
        s.push_str(&format!(
            "{:<38} {:>9.2} dB {:>9.1}% {:>10.3} {:>12.4}\n",
            m.mode.label(),
            m.psnr_in_mask,
            100.0 * m.invented,
            m.seconds_per_view,
            m.max_change_outside
        ));
    }
    s
}
