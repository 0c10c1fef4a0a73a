//! What the graph cut needs around it besides the cut itself: the signed distance to the coarse
//! mask's boundary (the spatial prior keeping the answer near the guess) and the clean-up of
//! unsupported foreground specks after the cut. Plain array code on the working-resolution ROI.

use super::Seed;

/// Two-pass chamfer (3-4) distance to the mask boundary, positive inside, in pixels.
pub(super) fn signed_distance(mask: &[bool], w: usize, h: usize) -> Vec<f64> {
    let inside = chamfer(mask, w, h, false);
    let outside = chamfer(mask, w, h, true);
    (0..w * h)
        .map(|i| if mask[i] { inside[i] } else { -outside[i] })
        .collect()
}

/// Distance from each pixel whose value is `!target`... i.e. for `target = false`: distance of
/// set pixels to the nearest unset pixel; for `true`: of unset pixels to the nearest set one.
fn chamfer(mask: &[bool], w: usize, h: usize, target: bool) -> Vec<f64> {
    const INF: f64 = 1e12;
    let mut d: Vec<f64> = mask
        .iter()
        .map(|&b| if b == target { 0.0 } else { INF })
        .collect();
    let (a, b) = (1.0, std::f64::consts::SQRT_2);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1] + a);
            }
            if y > 0 {
                v = v.min(d[i - w] + a);
                if x > 0 {
                    v = v.min(d[i - w - 1] + b);
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1] + b);
                }
            }
            d[i] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            let mut v = d[i];
            if x + 1 < w {
                v = v.min(d[i + 1] + a);
            }
            if y + 1 < h {
                v = v.min(d[i + w] + a);
                if x + 1 < w {
                    v = v.min(d[i + w + 1] + b);
                }
                if x > 0 {
                    v = v.min(d[i + w - 1] + b);
                }
            }
            d[i] = v;
        }
    }
    // Pixels with no pixel of the other kind at all (an all-set ROI) get a large finite value.
    d.iter().map(|&v| v.min((w + h) as f64)).collect()
}

/// Removes foreground specks that nothing supports: keeps an 8-connected component when it holds
/// a positive seed, or when at least half of it lies in the coarse mask; with neither kind of
/// evidence (box-only prompt) the largest component is kept.
pub(super) fn keep_supported_components(
    labels: &mut [bool],
    w: usize,
    h: usize,
    seeds: &[Seed],
    coarse: Option<&[bool]>,
) {
    let mut comp = vec![u32::MAX; w * h];
    let mut stack = Vec::new();
    let mut components: Vec<(usize, bool, usize)> = Vec::new(); // (size, has seed, in coarse)
    for start in 0..w * h {
        if !labels[start] || comp[start] != u32::MAX {
            continue;
        }
        let id = components.len() as u32;
        let (mut size, mut seeded, mut inside) = (0usize, false, 0usize);
        comp[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            seeded |= seeds[i] == Seed::Fg;
            inside += coarse.is_some_and(|c| c[i]) as usize;
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if labels[j] && comp[j] == u32::MAX {
                        comp[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        components.push((size, seeded, inside));
    }
    let any_evidence = components
        .iter()
        .any(|&(s, seeded, inside)| seeded || 2 * inside >= s);
    let largest = components
        .iter()
        .enumerate()
        .max_by_key(|c| c.1.0)
        .map(|c| c.0);
    let keep: Vec<bool> = components
        .iter()
        .enumerate()
        .map(|(k, &(s, seeded, inside))| {
            if any_evidence {
                seeded || 2 * inside >= s
            } else {
                Some(k) == largest
            }
        })
        .collect();
    for (l, &c) in labels.iter_mut().zip(&comp) {
        if *l {
            *l = keep[c as usize];
        }
    }
}
