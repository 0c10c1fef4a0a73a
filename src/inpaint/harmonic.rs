//! Harmonic (membrane) interpolation: fills unknown cells of a 3-channel grid with the smooth
//! function that takes the known cells' values at the boundary (Laplace's equation).
//!
//! Two stages need this one idea: the initial guess inside a hole before patch matching (a
//! diffusion fill), and seam removal, where the colour offset measured on a ring around a pasted
//! region is spread smoothly over it (the membrane form of Poisson blending). Plain Gauss–Seidel
//! converges in O(n²) sweeps for an n-pixel-wide hole, so the solve runs coarse to fine: each
//! level halves the grid, the coarsest is solved to convergence and each finer level starts from
//! the upsampled solution and needs only a few sweeps.

use crate::image::{Mask, RgbImage};

/// One cell's role in the solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// Fixed value (Dirichlet boundary).
    Known,
    /// To be filled.
    Solve,
    /// Outside the domain: neither a value nor a neighbour.
    Ignore,
}

const FINE_SWEEPS: usize = 12;
const COARSE_SWEEPS: usize = 200;
const COARSEST_SIDE: usize = 8;

/// Fills the `Solve` cells of `values` (row-major `width × height`) harmonically from the
/// `Known` ones, 4-connected. Solve cells with no path to a known cell get the mean of all known
/// values (or zero if there are none).
pub fn harmonic_fill(values: &mut [[f32; 3]], cells: &[Cell], width: usize, height: usize) {
    debug_assert_eq!(values.len(), width * height);
    debug_assert_eq!(cells.len(), width * height);
    if !cells.contains(&Cell::Solve) {
        return;
    }
    if width <= COARSEST_SIDE || height <= COARSEST_SIDE {
        let mean = mean_known(values, cells);
        for (v, c) in values.iter_mut().zip(cells) {
            if *c == Cell::Solve {
                *v = mean;
            }
        }
        sweep(values, cells, width, height, COARSE_SWEEPS);
        return;
    }
    let (cw, ch) = (width.div_ceil(2), height.div_ceil(2));
    let mut coarse_values = vec![[0.0f32; 3]; cw * ch];
    let mut coarse_cells = vec![Cell::Ignore; cw * ch];
    for cy in 0..ch {
        for cx in 0..cw {
            let mut sum = [0.0f32; 3];
            let (mut known, mut solve) = (0u32, false);
            for (x, y) in children(cx, cy, width, height) {
                let i = y * width + x;
                match cells[i] {
                    Cell::Known => {
                        known += 1;
                        for c in 0..3 {
                            sum[c] += values[i][c];
                        }
                    }
                    Cell::Solve => solve = true,
                    Cell::Ignore => {}
                }
            }
            let ci = cy * cw + cx;
            if known > 0 {
                coarse_cells[ci] = Cell::Known;
                coarse_values[ci] = sum.map(|s| s / known as f32);
            } else if solve {
                coarse_cells[ci] = Cell::Solve;
            }
        }
    }
    harmonic_fill(&mut coarse_values, &coarse_cells, cw, ch);
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            if cells[i] == Cell::Solve {
                values[i] = coarse_values[(y / 2) * cw + x / 2];
            }
        }
    }
    sweep(values, cells, width, height, FINE_SWEEPS);
}

/// `image` with the pixels under `mask` replaced by the harmonic fill of the others (the membrane
/// fill of a hole; every other pixel unchanged).
pub fn harmonic_fill_image(image: &RgbImage, mask: &Mask) -> RgbImage {
    if mask.is_empty() {
        return image.clone();
    }
    let (w, h) = image.dimensions();
    let mut values: Vec<[f32; 3]> = image.pixels().map(|p| p.0).collect();
    let cells: Vec<Cell> = (mask.as_slice().iter())
        .map(|&m| if m { Cell::Solve } else { Cell::Known })
        .collect();
    harmonic_fill(&mut values, &cells, w as usize, h as usize);
    RgbImage::from_fn(w, h, |x, y| ::image::Rgb(values[(y * w + x) as usize]))
}

fn children(cx: usize, cy: usize, w: usize, h: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..2)
        .flat_map(move |dy| (0..2).map(move |dx| (2 * cx + dx, 2 * cy + dy)))
        .filter(move |&(x, y)| x < w && y < h)
}

fn mean_known(values: &[[f32; 3]], cells: &[Cell]) -> [f32; 3] {
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    for (v, c) in values.iter().zip(cells) {
        if *c == Cell::Known {
            n += 1;
            for k in 0..3 {
                sum[k] += v[k] as f64;
            }
        }
    }
    if n == 0 {
        [0.0; 3]
    } else {
        sum.map(|s| (s / n as f64) as f32)
    }
}

/// Gauss–Seidel sweeps, alternating direction so information travels both ways equally fast.
fn sweep(values: &mut [[f32; 3]], cells: &[Cell], w: usize, h: usize, sweeps: usize) {
    let solve: Vec<usize> = (0..w * h).filter(|&i| cells[i] == Cell::Solve).collect();
    for s in 0..sweeps {
        let order: Box<dyn Iterator<Item = &usize>> = if s % 2 == 0 {
            Box::new(solve.iter())
        } else {
            Box::new(solve.iter().rev())
        };
        for &i in order {
            let (x, y) = (i % w, i / w);
            let mut sum = [0.0f32; 3];
            let mut n = 0u32;
            let mut add = |j: usize| {
                if cells[j] != Cell::Ignore {
                    n += 1;
                    for c in 0..3 {
                        sum[c] += values[j][c];
                    }
                }
            };
            if x > 0 {
                add(i - 1);
            }
            if x + 1 < w {
                add(i + 1);
            }
            if y > 0 {
                add(i - w);
            }
            if y + 1 < h {
                add(i + w);
            }
            if n > 0 {
                values[i] = sum.map(|v| v / n as f32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear function is harmonic, so filling a hole in a linear ramp must reproduce it.
    #[test]
    fn reproduces_a_linear_ramp_inside_a_hole() {
        let (w, h) = (64, 48);
        let f = |x: usize, y: usize| {
            [
                x as f32 / 64.0,
                y as f32 / 48.0,
                0.5 + 0.2 * (x as f32 - y as f32) / 64.0,
            ]
        };
        let mut values = vec![[0.0; 3]; w * h];
        let mut cells = vec![Cell::Known; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if (10..50).contains(&x) && (8..40).contains(&y) {
                    cells[i] = Cell::Solve;
                } else {
                    values[i] = f(x, y);
                }
            }
        }
        harmonic_fill(&mut values, &cells, w, h);
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                let want = f(x, y);
                for c in 0..3 {
                    worst = worst.max((values[y * w + x][c] - want[c]).abs());
                }
            }
        }
        assert!(worst < 0.01, "max error {worst}");
    }

    #[test]
    fn disconnected_cells_get_the_known_mean() {
        let (w, h) = (4, 1);
        let mut values = vec![[1.0; 3], [3.0; 3], [0.0; 3], [0.0; 3]];
        let cells = vec![Cell::Known, Cell::Known, Cell::Ignore, Cell::Solve];
        harmonic_fill(&mut values, &cells, w, h);
        assert_eq!(values[3], [2.0; 3]);
    }
}
