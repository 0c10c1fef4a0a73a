//! Boykov–Kolmogorov max-flow / min-cut for the graph cuts of the built-in segmenter.
//!
//! BK keeps two search trees (from the source and from the sink) alive between augmentations and
//! repairs them by adopting orphans, which on image grids — short paths, many of them — is several
//! times faster than augmenting-path methods that restart their search (Boykov & Kolmogorov 2004,
//! "An experimental comparison of min-cut/max-flow algorithms"). Capacities are integers so that
//! "saturated" is an exact test and the algorithm cannot loop on rounding residue; callers scale
//! their energies before building the graph.

use std::collections::VecDeque;

const NO_ARC: u32 = u32::MAX;
/// Parent marker: the node hangs directly off its terminal.
const TERMINAL: u32 = u32::MAX - 1;
/// Parent marker: the node lost its parent during the last augmentation.
const ORPHAN: u32 = u32::MAX - 2;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Tree {
    Free,
    Source,
    Sink,
}

/// A directed graph with source/sink terminal capacities per node and paired arcs between nodes.
pub struct Graph {
    /// Residual capacity to the terminals: positive = from the source, negative = to the sink.
    terminal: Vec<i64>,
    first_arc: Vec<u32>,
    arc_head: Vec<u32>,
    arc_next: Vec<u32>,
    arc_cap: Vec<i32>,
    tree: Vec<Tree>,
    parent: Vec<u32>,
    timestamp: Vec<u32>,
    dist: Vec<u32>,
    flow: i64,
}

impl Graph {
    pub fn new(nodes: usize) -> Self {
        Self {
            terminal: vec![0; nodes],
            first_arc: vec![NO_ARC; nodes],
            arc_head: Vec::with_capacity(nodes * 8),
            arc_next: Vec::with_capacity(nodes * 8),
            arc_cap: Vec::with_capacity(nodes * 8),
            tree: vec![Tree::Free; nodes],
            parent: vec![NO_ARC; nodes],
            timestamp: vec![0; nodes],
            dist: vec![0; nodes],
            flow: 0,
        }
    }

    pub fn num_nodes(&self) -> usize {
        self.terminal.len()
    }

    /// Adds capacity `source` from the source and `sink` to the sink. Only the difference matters
    /// for the cut; the common part is flow that is pushed straight away.
    pub fn add_terminal(&mut self, node: usize, source: i64, sink: i64) {
        let common = source.min(sink).max(0);
        self.flow += common;
        self.terminal[node] += source - sink;
    }

    /// Adds the arc pair `a → b` (capacity `forward`) and `b → a` (capacity `backward`).
    pub fn add_edge(&mut self, a: usize, b: usize, forward: i32, backward: i32) {
        let i = self.arc_head.len() as u32;
        self.arc_head.push(b as u32);
        self.arc_next.push(self.first_arc[a]);
        self.arc_cap.push(forward);
        self.first_arc[a] = i;
        self.arc_head.push(a as u32);
        self.arc_next.push(self.first_arc[b]);
        self.arc_cap.push(backward);
        self.first_arc[b] = i + 1;
    }

    /// After [`Graph::max_flow`]: whether `node` ends on the source side of the minimum cut.
    pub fn is_source_side(&self, node: usize) -> bool {
        self.tree[node] == Tree::Source
    }

    fn sister(a: u32) -> u32 {
        a ^ 1
    }

    fn arcs(&self, node: usize) -> impl Iterator<Item = u32> + '_ {
        let mut a = self.first_arc[node];
        std::iter::from_fn(move || {
            (a != NO_ARC).then(|| {
                let cur = a;
                a = self.arc_next[a as usize];
                cur
            })
        })
    }

    /// Runs max-flow and returns the flow value (= the minimum cut's capacity).
    pub fn max_flow(&mut self) -> i64 {
        let n = self.num_nodes();
        let mut active: VecDeque<u32> = VecDeque::new();
        let mut queued = vec![false; n];
        for i in 0..n {
            if self.terminal[i] != 0 {
                self.tree[i] = if self.terminal[i] > 0 {
                    Tree::Source
                } else {
                    Tree::Sink
                };
                self.parent[i] = TERMINAL;
                self.dist[i] = 1;
                active.push_back(i as u32);
                queued[i] = true;
            }
        }
        let mut time = 0u32;
        let mut orphans: VecDeque<u32> = VecDeque::new();
        let mut current: Option<usize> = None;
        loop {
            let i = match current.take() {
                Some(i) => i,
                None => match active.pop_front() {
                    Some(i) => {
                        queued[i as usize] = false;
                        i as usize
                    }
                    None => break,
                },
            };
            if self.parent[i] == NO_ARC {
                continue;
            }
            let Some(middle) = self.grow(i, &mut active, &mut queued) else {
                continue;
            };
            time += 1;
            self.augment(middle, &mut orphans);
            self.adopt(&mut orphans, &mut active, &mut queued, time);
            // The node that found a path probably finds more; keep it instead of requeueing.
            if self.parent[i] != NO_ARC {
                current = Some(i);
            }
        }
        self.flow
    }

    /// Grows the tree of `i` by one layer; returns the arc from the source tree into the sink tree
    /// when the trees touch.
    fn grow(&mut self, i: usize, active: &mut VecDeque<u32>, queued: &mut [bool]) -> Option<u32> {
        let from_source = self.tree[i] == Tree::Source;
        let mut a = self.first_arc[i];
        while a != NO_ARC {
            let au = a as usize;
            let cap = if from_source {
                self.arc_cap[au]
            } else {
                self.arc_cap[Self::sister(a) as usize]
            };
            if cap > 0 {
                let j = self.arc_head[au] as usize;
                match self.tree[j] {
                    Tree::Free => {
                        self.tree[j] = self.tree[i];
                        self.parent[j] = Self::sister(a);
                        self.timestamp[j] = self.timestamp[i];
                        self.dist[j] = self.dist[i] + 1;
                        if !queued[j] {
                            queued[j] = true;
                            active.push_back(j as u32);
                        }
                    }
                    t if t != self.tree[i] => {
                        return Some(if from_source { a } else { Self::sister(a) });
                    }
                    _ => {}
                }
            }
            a = self.arc_next[au];
        }
        None
    }

    fn augment(&mut self, middle: u32, orphans: &mut VecDeque<u32>) {
        let s_start = self.arc_head[Self::sister(middle) as usize] as usize;
        let t_start = self.arc_head[middle as usize] as usize;
        let mut bottleneck = self.arc_cap[middle as usize] as i64;
        let mut k = s_start;
        while self.parent[k] != TERMINAL {
            let a = self.parent[k];
            bottleneck = bottleneck.min(self.arc_cap[Self::sister(a) as usize] as i64);
            k = self.arc_head[a as usize] as usize;
        }
        bottleneck = bottleneck.min(self.terminal[k]);
        let mut k = t_start;
        while self.parent[k] != TERMINAL {
            let a = self.parent[k];
            bottleneck = bottleneck.min(self.arc_cap[a as usize] as i64);
            k = self.arc_head[a as usize] as usize;
        }
        bottleneck = bottleneck.min(-self.terminal[k]);
        let b = bottleneck as i32;

        self.arc_cap[Self::sister(middle) as usize] += b;
        self.arc_cap[middle as usize] -= b;
        let mut k = s_start;
        while self.parent[k] != TERMINAL {
            let a = self.parent[k];
            self.arc_cap[a as usize] += b;
            self.arc_cap[Self::sister(a) as usize] -= b;
            let next = self.arc_head[a as usize] as usize;
            if self.arc_cap[Self::sister(a) as usize] == 0 {
                self.parent[k] = ORPHAN;
                orphans.push_front(k as u32);
            }
            k = next;
        }
        self.terminal[k] -= bottleneck;
        if self.terminal[k] == 0 {
            self.parent[k] = ORPHAN;
            orphans.push_front(k as u32);
        }
        let mut k = t_start;
        while self.parent[k] != TERMINAL {
            let a = self.parent[k];
            self.arc_cap[Self::sister(a) as usize] += b;
            self.arc_cap[a as usize] -= b;
            let next = self.arc_head[a as usize] as usize;
            if self.arc_cap[a as usize] == 0 {
                self.parent[k] = ORPHAN;
                orphans.push_front(k as u32);
            }
            k = next;
        }
        self.terminal[k] += bottleneck;
        if self.terminal[k] == 0 {
            self.parent[k] = ORPHAN;
            orphans.push_front(k as u32);
        }
        self.flow += bottleneck;
    }

    /// Finds each orphan a new parent in its own tree that still reaches the terminal, or frees it.
    fn adopt(
        &mut self,
        orphans: &mut VecDeque<u32>,
        active: &mut VecDeque<u32>,
        queued: &mut [bool],
        time: u32,
    ) {
        while let Some(i) = orphans.pop_front() {
            let i = i as usize;
            let from_source = self.tree[i] == Tree::Source;
            let mut best: Option<(u32, u32)> = None;
            let arcs: Vec<u32> = self.arcs(i).collect();
            for &a0 in &arcs {
                let cap = if from_source {
                    self.arc_cap[Self::sister(a0) as usize]
                } else {
                    self.arc_cap[a0 as usize]
                };
                let j = self.arc_head[a0 as usize] as usize;
                if cap == 0 || self.tree[j] != self.tree[i] || self.parent[j] == NO_ARC {
                    continue;
                }
                // Walk up to the root; the timestamps cache distances of nodes verified this round.
                let mut d = 0u32;
                let mut k = j;
                let valid = loop {
                    if self.timestamp[k] == time {
                        d += self.dist[k];
                        break true;
                    }
                    let a = self.parent[k];
                    d += 1;
                    if a == TERMINAL {
                        self.timestamp[k] = time;
                        self.dist[k] = 1;
                        break true;
                    }
                    if a == ORPHAN || a == NO_ARC {
                        break false;
                    }
                    k = self.arc_head[a as usize] as usize;
                };
                if !valid {
                    continue;
                }
                if best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((a0, d));
                }
                let mut k = j;
                let mut dk = d;
                while self.timestamp[k] != time {
                    self.timestamp[k] = time;
                    self.dist[k] = dk;
                    dk -= 1;
                    k = self.arc_head[self.parent[k] as usize] as usize;
                }
            }
            if let Some((a0, d)) = best {
                self.parent[i] = a0;
                self.timestamp[i] = time;
                self.dist[i] = d + 1;
                continue;
            }
            for &a0 in &arcs {
                let j = self.arc_head[a0 as usize] as usize;
                if self.tree[j] != self.tree[i] || self.parent[j] == NO_ARC {
                    continue;
                }
                let cap = if from_source {
                    self.arc_cap[Self::sister(a0) as usize]
                } else {
                    self.arc_cap[a0 as usize]
                };
                if cap > 0 && !queued[j] {
                    queued[j] = true;
                    active.push_back(j as u32);
                }
                let pj = self.parent[j];
                if pj != TERMINAL && pj != ORPHAN && self.arc_head[pj as usize] as usize == i {
                    self.parent[j] = ORPHAN;
                    orphans.push_back(j as u32);
                }
            }
            self.tree[i] = Tree::Free;
            self.parent[i] = NO_ARC;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Minimum cut by enumerating every labelling: the reference for small graphs.
    fn brute_force_cut(
        n: usize,
        terminals: &[(i64, i64)],
        edges: &[(usize, usize, i32, i32)],
    ) -> i64 {
        (0..1u32 << n)
            .map(|labels| {
                let src = |i: usize| labels >> i & 1 == 1;
                let mut cost = 0i64;
                for (i, &(s, t)) in terminals.iter().enumerate() {
                    cost += if src(i) { t } else { s };
                }
                for &(a, b, f, r) in edges {
                    if src(a) && !src(b) {
                        cost += f as i64;
                    }
                    if src(b) && !src(a) {
                        cost += r as i64;
                    }
                }
                cost
            })
            .min()
            .unwrap()
    }

    #[test]
    fn matches_brute_force_on_random_graphs() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for _ in 0..300 {
            let n = rng.random_range(2..11);
            let terminals: Vec<(i64, i64)> = (0..n)
                .map(|_| (rng.random_range(0..20), rng.random_range(0..20)))
                .collect();
            let m = rng.random_range(0..n * 3);
            let edges: Vec<(usize, usize, i32, i32)> = (0..m)
                .map(|_| {
                    let a = rng.random_range(0..n);
                    let b = (a + rng.random_range(1..n)) % n;
                    (a, b, rng.random_range(0..15), rng.random_range(0..15))
                })
                .collect();
            let mut g = Graph::new(n);
            for (i, &(s, t)) in terminals.iter().enumerate() {
                g.add_terminal(i, s, t);
            }
            for &(a, b, f, r) in &edges {
                g.add_edge(a, b, f, r);
            }
            let flow = g.max_flow();
            let expected = brute_force_cut(n, &terminals, &edges);
            assert_eq!(flow, expected);
            // The labelling read back must realise the cut it reports.
            let labels: u32 = (0..n).map(|i| (g.is_source_side(i) as u32) << i).sum();
            let mut cost = 0i64;
            let src = |i: usize| labels >> i & 1 == 1;
            for (i, &(s, t)) in terminals.iter().enumerate() {
                cost += if src(i) { t } else { s };
            }
            for &(a, b, f, r) in &edges {
                cost += if src(a) && !src(b) { f as i64 } else { 0 };
                cost += if src(b) && !src(a) { r as i64 } else { 0 };
            }
            assert_eq!(cost, expected);
        }
    }

    #[test]
    fn grid_cut_separates_two_seeded_halves() {
        // A 20×20 grid with uniform smoothness: the left column tied to the source, the right to
        // the sink; the cheapest cut is one vertical line of 20 edges.
        let (w, h) = (20usize, 20usize);
        let mut g = Graph::new(w * h);
        for y in 0..h {
            g.add_terminal(y * w, 1000, 0);
            g.add_terminal(y * w + w - 1, 0, 1000);
            for x in 0..w {
                if x + 1 < w {
                    g.add_edge(y * w + x, y * w + x + 1, 3, 3);
                }
                if y + 1 < h {
                    g.add_edge(y * w + x, (y + 1) * w + x, 3, 3);
                }
            }
        }
        assert_eq!(g.max_flow(), 60);
        assert!(g.is_source_side(0) && !g.is_source_side(w - 1));
    }
}
