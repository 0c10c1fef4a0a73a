use super::*;
use crate::image::test_images::{grain, mean_abs_error_inside};

const BROWN: [f32; 3] = [0.55, 0.30, 0.20];
const SLATE: [f32; 3] = [0.35, 0.40, 0.55];

fn textured(base: [f32; 3], x: u32, y: u32) -> ::image::Rgb<f32> {
    let g = 0.1 * grain(x, y);
    ::image::Rgb([base[0] + g, base[1] + g, base[2] + g])
}

/// The true edge of the generated scenes: normal at 20° through the image centre.
fn true_edge(w: u32, h: u32) -> ([f32; 2], f32) {
    let theta = 20f32.to_radians();
    let normal = [theta.cos(), theta.sin()];
    let offset = normal[0] * (w / 2) as f32 + normal[1] * (h / 2) as f32;
    (normal, offset)
}

/// Two textured surfaces meeting along a tilted straight edge, anti-aliased as a camera sees it
/// (a pixel on the edge mixes both by its coverage); `region` says where the slate one may be.
fn two_surfaces(w: u32, h: u32, region: impl Fn(u32, u32, f32) -> bool) -> RgbImage {
    let (normal, offset) = true_edge(w, h);
    RgbImage::from_fn(w, h, |x, y| {
        let d = normal[0] * x as f32 + normal[1] * y as f32 - offset;
        let slate = if region(x, y, d.abs()) {
            (d + 0.5).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (textured(SLATE, x, y), textured(BROWN, x, y));
        ::image::Rgb(std::array::from_fn(|c| slate * a[c] + (1.0 - slate) * b[c]))
    })
}

fn centre_hole(w: u32, h: u32, side: u32) -> Mask {
    let (x0, y0) = (w / 2 - side / 2, h / 2 - side / 2);
    Mask::from_fn(w, h, |x, y| {
        (x0..x0 + side).contains(&x) && (y0..y0 + side).contains(&y)
    })
}

#[test]
fn an_edge_through_the_hole_is_found_where_it_is() {
    let (w, h) = (128, 96);
    let image = two_surfaces(w, h, |_, _, _| true);
    let hole = centre_hole(w, h, 36);
    let edges = edges_through(&image, &hole, &LineConfig::default());
    assert_eq!(edges.len(), 1, "{edges:?}");
    let (normal, offset) = true_edge(w, h);
    let e = edges[0];
    let cos = (e.normal[0] * normal[0] + e.normal[1] * normal[1]).abs();
    assert!(cos > 1.5f32.to_radians().cos(), "normal {:?}", e.normal);
    // Where it crosses the hole: the found line's distance from points on the true one.
    for t in [-18.0f32, 0.0, 18.0] {
        let p = [
            normal[0] * offset - t * normal[1],
            normal[1] * offset + t * normal[0],
        ];
        let d = e.signed_distance(p[0], p[1]).abs();
        assert!(d < 1.0, "{d} px off the true edge at t = {t}");
    }
    assert!(
        e.support.iter().all(|&s| s > 0.8) && e.contrast > 0.1,
        "{e:?}"
    );
}

#[test]
fn texture_alone_has_no_edge_to_continue() {
    let (w, h) = (128, 96);
    let image = RgbImage::from_fn(w, h, |x, y| {
        let g = grain(x, y);
        let v = grain(y + 7, x + 3);
        ::image::Rgb([0.3 + 0.4 * g, 0.3 + 0.3 * v, 0.4])
    });
    let hole = centre_hole(w, h, 36);
    assert!(edges_through(&image, &hole, &LineConfig::default()).is_empty());
    // A flat image has none either.
    let flat = RgbImage::from_pixel(w, h, ::image::Rgb([0.5; 3]));
    assert!(edges_through(&flat, &hole, &LineConfig::default()).is_empty());
}

/// The slate surface ends at a corner inside the hole: the tilted edge enters from above and
/// the horizontal one leaves to the right, neither seen on both sides, so neither is continued.
#[test]
fn an_edge_that_ends_inside_the_hole_is_not_continued() {
    let (w, h) = (128, 96);
    let image = two_surfaces(w, h, |_, y, _| y < h / 2);
    let hole = centre_hole(w, h, 36);
    let edges = edges_through(&image, &hole, &LineConfig::default());
    assert!(edges.is_empty(), "{edges:?}");
}

/// A slate strip 9 px wide (a window frame, a table's edge) crosses a brown surface and the
/// hole, at every 15° and two hole sizes: plain PatchMatch breaks or bends it, the guided fill
/// finds both of its edges and keeps it straight, nearer the truth in every case.
#[test]
fn the_fill_continues_a_strip_across_the_hole() {
    let (w, h) = (128u32, 96u32);
    let (mut guided_sum, mut plain_sum, mut cases) = (0.0, 0.0, 0);
    for side in [40u32, 56] {
        for deg in (0..180).step_by(15) {
            let theta = (deg as f32).to_radians();
            let normal = [theta.cos(), theta.sin()];
            let offset = normal[0] * (w / 2) as f32 + normal[1] * (h / 2) as f32;
            let truth = RgbImage::from_fn(w, h, |x, y| {
                let d = normal[0] * x as f32 + normal[1] * y as f32 - offset;
                let slate = (4.5 - d.abs()).clamp(0.0, 1.0);
                let (a, b) = (textured(SLATE, x, y), textured(BROWN, x, y));
                ::image::Rgb(std::array::from_fn(|c| slate * a[c] + (1.0 - slate) * b[c]))
            });
            let hole = centre_hole(w, h, side);
            let guided =
                LineGuidedInpainter::new(PatchMatchInpainter::default(), LineConfig::default());
            let fill = guided.inpaint(&truth, &hole).unwrap();
            assert_eq!(guided.lines_per_fill(), [2], "side {side}, {deg}°");
            let plain = PatchMatchInpainter::default()
                .inpaint(&truth, &hole)
                .unwrap();
            let (error, plain_error) = (
                mean_abs_error_inside(&fill, &truth, &hole),
                mean_abs_error_inside(&plain, &truth, &hole),
            );
            assert!(
                error < plain_error,
                "side {side}, {deg}°: guided {error:.4} against plain PatchMatch {plain_error:.4}"
            );
            for (x, y, p) in fill.enumerate_pixels() {
                if !hole.get(x as i64, y as i64) {
                    assert_eq!(p, truth.get_pixel(x, y));
                }
            }
            guided_sum += error;
            plain_sum += plain_error;
            cases += 1;
        }
    }
    assert!(
        guided_sum < 0.9 * plain_sum,
        "mean error guided {:.4}, plain {:.4}",
        guided_sum / cases as f64,
        plain_sum / cases as f64
    );
}

/// Where no line crosses the hole the guided fill is plain PatchMatch, so the candidate rule
/// compares like with like.
#[test]
fn without_a_line_the_fill_is_plain_patchmatch() {
    let (w, h) = (128, 96);
    let hole = centre_hole(w, h, 40);
    let flat = RgbImage::from_fn(w, h, |x, y| textured(BROWN, x, y));
    let guided = LineGuidedInpainter::new(PatchMatchInpainter::default(), LineConfig::default());
    assert_eq!(
        guided.inpaint(&flat, &hole).unwrap(),
        PatchMatchInpainter::default()
            .inpaint(&flat, &hole)
            .unwrap()
    );
    assert_eq!(guided.lines_per_fill(), [0]);
}
