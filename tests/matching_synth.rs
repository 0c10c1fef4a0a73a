//! Each matcher (built-in, XFeat) + RANSAC between adjacent views of a generated scene: the
//! homography must explain the next view far better than no motion does, which is what HoMM's
//! mask warping needs.

use homer::geometry::warp::warp_rgb;
use homer::geometry::{Homography, RansacParams, estimate_homography};
use homer::image::RgbImage;
use homer::models::matcher::Matcher;
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::models::xfeat::XFeatMatcher;
use homer::synth::{SynthConfig, generate};
use std::path::Path;

/// Fraction of the pixels covered by the warp where `prev` warped by `h` matches `next` to within
/// `tolerance` (mean absolute colour difference): the share of the view the homography explains.
fn explained_fraction(prev: &RgbImage, next: &RgbImage, h: &Homography, tolerance: f32) -> f64 {
    let (warped, valid) = warp_rgb(prev, h, next.width(), next.height());
    let (mut good, mut n) = (0usize, 0usize);
    for (x, y, p) in next.enumerate_pixels() {
        if valid.get(x as i64, y as i64) {
            let q = warped.get_pixel(x, y);
            let diff = (0..3).map(|c| (p.0[c] - q.0[c]).abs()).sum::<f32>() / 3.0;
            good += (diff < tolerance) as usize;
            n += 1;
        }
    }
    assert!(
        n > (next.width() * next.height() / 2) as usize,
        "warp covers too little"
    );
    good as f64 / n as f64
}

fn check_adjacent_generated_views(matcher: &dyn Matcher) {
    let scene = generate(&SynthConfig {
        views: 5,
        test_views: 0,
        width: 400,
        height: 300,
        objects: 0,
        seed: 3,
        ..SynthConfig::default()
    })
    .expect("scene generation");
    for pair in scene.views.windows(2) {
        let (a, b) = (&pair[0].ground_truth, &pair[1].ground_truth);
        let matches = matcher.match_pair(a, b).expect("matching");
        let fit = estimate_homography(&matches, &RansacParams::default()).unwrap_or_else(|e| {
            panic!(
                "{}: {} → {}: {e} ({} matches)",
                matcher.name(),
                pair[0].name,
                pair[1].name,
                matches.len()
            )
        });
        assert!(
            fit.num_inliers >= 30,
            "{} inliers of {}",
            fit.num_inliers,
            matches.len()
        );
        let fitted = explained_fraction(a, b, &fit.h, 0.03);
        let still = explained_fraction(a, b, &Homography::identity(), 0.03);
        // One homography explains one plane (the wall or the ground), not both: most of the view,
        // and far more than assuming no motion.
        assert!(
            fitted > 0.45 && fitted > still + 0.2,
            "{}: {} → {}: homography explains {fitted:.3} of the view, no motion {still:.3}",
            matcher.name(),
            pair[0].name,
            pair[1].name
        );
    }
}

#[test]
fn builtin_homographies_explain_adjacent_generated_views() {
    check_adjacent_generated_views(&BuiltinMatcher::default());
}

#[test]
fn xfeat_homographies_explain_adjacent_generated_views() {
    let path = XFeatMatcher::default_path(Path::new(env!("CARGO_MANIFEST_DIR")));
    assert!(
        path.is_file(),
        "XFeat weights missing at {}: run scripts/fetch_xfeat.sh first",
        path.display()
    );
    check_adjacent_generated_views(&XFeatMatcher::load(&path).expect("XFeat weights load"));
}
