//! Optimal assignment (Hungarian / Kuhn–Munkres) for square cost matrices.
//!
//! The shortest-augmenting-path form with row/column potentials: O(n³) time, O(n) extra memory,
//! exact for real costs. Shape context matches about a hundred points per call, well within that.

/// Minimum-cost perfect matching of a square `n × n` cost matrix given row-major.
/// Returns `assignment[row] = column` and the total cost; `None` when `costs.len() != n²` or a
/// cost is not finite.
pub fn solve_assignment(costs: &[f64], n: usize) -> Option<(Vec<usize>, f64)> {
    if costs.len() != n * n || costs.iter().any(|c| !c.is_finite()) {
        return None;
    }
    if n == 0 {
        return Some((Vec::new(), 0.0));
    }
    let cost = |r: usize, c: usize| costs[r * n + c];
    // 1-based indices with 0 as the virtual source column, as in the classic formulation.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; n + 1];
    let mut row_of_col = vec![0usize; n + 1];
    let mut way = vec![0usize; n + 1];
    for row in 1..=n {
        row_of_col[0] = row;
        let mut col0 = 0usize;
        let mut min_to = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[col0] = true;
            let r0 = row_of_col[col0];
            let mut delta = f64::INFINITY;
            let mut col1 = 0usize;
            for c in 1..=n {
                if used[c] {
                    continue;
                }
                let reduced = cost(r0 - 1, c - 1) - u[r0] - v[c];
                if reduced < min_to[c] {
                    min_to[c] = reduced;
                    way[c] = col0;
                }
                if min_to[c] < delta {
                    delta = min_to[c];
                    col1 = c;
                }
            }
            for c in 0..=n {
                if used[c] {
                    u[row_of_col[c]] += delta;
                    v[c] -= delta;
                } else {
                    min_to[c] -= delta;
                }
            }
            col0 = col1;
            if row_of_col[col0] == 0 {
                break;
            }
        }
        // Augment along the alternating path back to the source.
        loop {
            let prev = way[col0];
            row_of_col[col0] = row_of_col[prev];
            col0 = prev;
            if col0 == 0 {
                break;
            }
        }
    }
    let mut assignment = vec![0usize; n];
    for c in 1..=n {
        assignment[row_of_col[c] - 1] = c - 1;
    }
    let total = assignment
        .iter()
        .enumerate()
        .map(|(r, &c)| cost(r, c))
        .sum();
    Some((assignment, total))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn brute_force(costs: &[f64], n: usize) -> f64 {
        fn rec(
            costs: &[f64],
            n: usize,
            row: usize,
            used: &mut Vec<bool>,
            acc: f64,
            best: &mut f64,
        ) {
            if row == n {
                *best = best.min(acc);
                return;
            }
            for c in 0..n {
                if !used[c] {
                    used[c] = true;
                    rec(costs, n, row + 1, used, acc + costs[row * n + c], best);
                    used[c] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        rec(costs, n, 0, &mut vec![false; n], 0.0, &mut best);
        best
    }

    #[test]
    fn matches_brute_force_on_small_matrices() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(42);
        for n in 1..=7 {
            for _ in 0..20 {
                // Integer costs make ties common, which is where bookkeeping bugs show.
                let costs: Vec<f64> = (0..n * n).map(|_| rng.random_range(0..10) as f64).collect();
                let (assignment, total) = solve_assignment(&costs, n).unwrap();
                let mut cols = assignment.clone();
                cols.sort_unstable();
                assert_eq!(cols, (0..n).collect::<Vec<_>>(), "not a permutation");
                assert!(
                    (total - brute_force(&costs, n)).abs() < 1e-9,
                    "n={n}: {costs:?}"
                );
            }
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert!(solve_assignment(&[1.0, 2.0, 3.0], 2).is_none());
        assert!(solve_assignment(&[1.0, f64::NAN, 3.0, 4.0], 2).is_none());
        assert_eq!(solve_assignment(&[], 0), Some((vec![], 0.0)));
    }
}
