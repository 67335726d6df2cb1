//! Exact earth mover's distance (W1) between two point sets with uniform weights
//! and Euclidean ground cost (SPEC 1.7).
//!
//! W1 is the optimum of the transportation problem: `n` sources of supply `1/n`,
//! `m` sinks of demand `1/m`, and an arc of cost `|a_i - b_j|` from every source
//! to every sink. It is solved exactly by the primal network simplex (the
//! algorithm of LEMON, which POT's `ot.emd2` wraps), with integer supplies
//! (`m / g` per source, `n / g` per sink, `g = gcd(n, m)`) so that degenerate
//! pivots cannot drift:
//!
//! - a spanning tree of `n + m` arcs holds the basis; it starts from artificial
//!   arcs through an extra root node, priced high enough to leave;
//! - node potentials make every tree arc's reduced cost
//!   `c_uv + pi_u - pi_v` zero; an arc of negative reduced cost enters, chosen by
//!   block search (the best of the first block of `sqrt(n m)` arcs that holds a
//!   negative one);
//! - the tree arc that leaves is the last blocking one met around the cycle from
//!   the cycle's apex, which keeps the tree strongly feasible (every zero-flow tree
//!   arc points away from the root), so degenerate pivots cannot cycle.
//!
//! Checked against POT's `ot.emd2` in `tests/emd.rs`.

use crate::error::{ModelError, Result};

/// W1 between `a` (`(n, dim)`, row-major) and `b` (`(m, dim)`), each point
/// weighted uniformly.
pub fn emd(a: &[f32], b: &[f32], dim: usize) -> Result<f64> {
    if dim == 0 || a.is_empty() || b.is_empty() || !a.len().is_multiple_of(dim) || !b.len().is_multiple_of(dim) {
        return Err(ModelError::config(
            "emd",
            format!("{} and {} values of dimension {dim}", a.len(), b.len()),
            "needs two non-empty sets of points of that dimension",
        ));
    }
    let (n, m) = (a.len() / dim, b.len() / dim);
    let mut cost = Vec::with_capacity(n * m);
    for p in a.chunks_exact(dim) {
        cost.extend(
            b.chunks_exact(dim).map(|q| p.iter().zip(q).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>().sqrt()),
        );
    }
    Transport::new(n, m, cost).solve()
}

/// `pred` of a node whose arc to its parent is artificial.
const ARTIFICIAL: usize = usize::MAX;
/// "No node" in the child lists.
const NONE: usize = usize::MAX;

/// The transportation problem and its spanning-tree basis. Nodes: sources
/// `0..n`, sinks `n..n + m`, the root `n + m`.
struct Transport {
    n: usize,
    m: usize,
    /// `(n, m)`, row-major: the arc from source `i` to sink `j` is `i * m + j`.
    cost: Vec<f64>,
    /// The cost of every artificial arc (source -> root, root -> sink).
    artificial_cost: f64,
    /// Per node: its parent in the tree (the root: none).
    parent: Vec<usize>,
    /// The arc joining a node to its parent.
    pred: Vec<usize>,
    /// Whether that arc points from the node to its parent.
    up: Vec<bool>,
    /// The flow on that arc.
    flow: Vec<u64>,
    depth: Vec<usize>,
    potential: Vec<f64>,
    first_child: Vec<usize>,
    next_sibling: Vec<usize>,
    prev_sibling: Vec<usize>,
    /// Scratch: the tree path a pivot reverses, the subtree a pivot refreshes.
    path: Vec<usize>,
    stack: Vec<usize>,
}

impl Transport {
    fn new(n: usize, m: usize, cost: Vec<f64>) -> Self {
        let root = n + m;
        let g = gcd(n, m);
        let (supply, demand) = ((m / g) as u64, (n / g) as u64);
        let max_cost = cost.iter().copied().fold(0.0, f64::max);
        let artificial_cost = (max_cost + 1.0) * (n + m) as f64;
        let nodes = n + m + 1;
        let mut t = Self {
            n,
            m,
            cost,
            artificial_cost,
            parent: vec![NONE; nodes],
            pred: vec![ARTIFICIAL; nodes],
            up: vec![false; nodes],
            flow: vec![0; nodes],
            depth: vec![1; nodes],
            potential: vec![0.0; nodes],
            first_child: vec![NONE; nodes],
            next_sibling: vec![NONE; nodes],
            prev_sibling: vec![NONE; nodes],
            path: Vec::new(),
            stack: Vec::new(),
        };
        t.depth[root] = 0;
        // Every source sends its supply to the root, the root every sink its
        // demand: positive flows, so the tree is strongly feasible.
        for w in 0..root {
            let source = w < n;
            t.up[w] = source;
            t.flow[w] = if source { supply } else { demand };
            t.potential[w] = if source { -artificial_cost } else { artificial_cost };
            t.link(w, root);
        }
        t
    }

    /// Pivots until no arc has a negative reduced cost; the mean cost of the flow.
    fn solve(mut self) -> Result<f64> {
        let arcs = self.n * self.m;
        let block = ((arcs as f64).sqrt() as usize).max(10).min(arcs);
        // Reduced costs above this count as zero: rounding in the potentials.
        let tolerance = 1e-12 * self.artificial_cost;
        let mut next = 0;
        while let Some(arc) = self.entering(&mut next, block, tolerance) {
            self.pivot(arc);
        }
        let root = self.n + self.m;
        let (mut total, mut shipped) = (0.0, 0u64);
        for w in 0..root {
            if self.pred[w] == ARTIFICIAL {
                if self.flow[w] > 0 {
                    return Err(ModelError::config(
                        "emd",
                        self.flow[w],
                        "the network simplex left flow on an artificial arc",
                    ));
                }
            } else {
                total += self.flow[w] as f64 * self.cost[self.pred[w]];
                shipped += self.flow[w];
            }
        }
        Ok(total / shipped.max(1) as f64)
    }

    /// The endpoints of real arc `arc`: (source, sink node).
    fn ends(&self, arc: usize) -> (usize, usize) {
        (arc / self.m, self.n + arc % self.m)
    }

    /// Block search from arc `next`: the arc of most negative reduced cost
    /// `c_ij + pi_i - pi_j` in the first block that holds one below `-tolerance`;
    /// `None` after a whole round without.
    fn entering(&self, next: &mut usize, block: usize, tolerance: f64) -> Option<usize> {
        let (n, m) = (self.n, self.m);
        let (mut i, mut j) = (*next / m, *next % m);
        let (mut best, mut best_rc) = (NONE, -tolerance);
        let mut seen = 0;
        while seen < n * m {
            let end = (seen + block).min(n * m);
            for _ in seen..end {
                let rc = self.cost[i * m + j] + self.potential[i] - self.potential[n + j];
                if rc < best_rc {
                    (best, best_rc) = (i * m + j, rc);
                }
                j += 1;
                if j == m {
                    j = 0;
                    i = if i + 1 == n { 0 } else { i + 1 };
                }
            }
            seen = end;
            if best != NONE {
                *next = i * m + j;
                return Some(best);
            }
        }
        None
    }

    /// Pushes flow round the cycle that `arc` closes, swaps it for the leaving
    /// arc and re-hangs the cut-off subtree.
    fn pivot(&mut self, arc: usize) {
        let (u, v) = self.ends(arc);
        let apex = self.apex(u, v);
        // Flow goes apex -> ... -> u -> v -> ... -> apex. On u's side it runs
        // down the tree, so arcs pointing up block; on v's side the reverse.
        // Of the arcs that block first, the last one round the cycle leaves.
        let (mut delta, mut leaving, mut on_u_side) = (u64::MAX, NONE, true);
        let mut w = u;
        while w != apex {
            if self.up[w] && self.flow[w] < delta {
                (delta, leaving) = (self.flow[w], w);
            }
            w = self.parent[w];
        }
        let mut w = v;
        while w != apex {
            if !self.up[w] && self.flow[w] <= delta {
                (delta, leaving, on_u_side) = (self.flow[w], w, false);
            }
            w = self.parent[w];
        }
        debug_assert!(leaving != NONE, "the cycle has no blocking arc");
        for (start, down) in [(u, true), (v, false)] {
            let mut w = start;
            while w != apex {
                if self.up[w] == down {
                    self.flow[w] -= delta;
                } else {
                    self.flow[w] += delta;
                }
                w = self.parent[w];
            }
        }
        // Re-hang the subtree below the leaving arc from the entering arc's end in
        // it, reversing the tree path between the two.
        let (start, other) = if on_u_side { (u, v) } else { (v, u) };
        let mut path = std::mem::take(&mut self.path);
        path.clear();
        path.push(start);
        let mut w = start;
        while w != leaving {
            w = self.parent[w];
            path.push(w);
        }
        for &w in &path {
            self.unlink(w);
        }
        for k in (1..path.len()).rev() {
            let (w, below) = (path[k], path[k - 1]);
            (self.pred[w], self.up[w], self.flow[w]) = (self.pred[below], !self.up[below], self.flow[below]);
        }
        (self.pred[start], self.up[start], self.flow[start]) = (arc, on_u_side, delta);
        self.link(start, other);
        for k in 1..path.len() {
            self.link(path[k], path[k - 1]);
        }
        self.path = path;
        self.refresh(start);
    }

    /// The deepest common ancestor of `u` and `v`.
    fn apex(&self, mut u: usize, mut v: usize) -> usize {
        while u != v {
            if self.depth[u] >= self.depth[v] {
                u = self.parent[u];
            } else {
                v = self.parent[v];
            }
        }
        u
    }

    /// Recomputes depth and potential over the subtree of `top` from its parent.
    fn refresh(&mut self, top: usize) {
        let mut stack = std::mem::take(&mut self.stack);
        stack.push(top);
        while let Some(w) = stack.pop() {
            let p = self.parent[w];
            let c = if self.pred[w] == ARTIFICIAL { self.artificial_cost } else { self.cost[self.pred[w]] };
            self.depth[w] = self.depth[p] + 1;
            self.potential[w] = if self.up[w] { self.potential[p] - c } else { self.potential[p] + c };
            let mut child = self.first_child[w];
            while child != NONE {
                stack.push(child);
                child = self.next_sibling[child];
            }
        }
        self.stack = stack;
    }

    /// Makes `w` a child of `p`.
    fn link(&mut self, w: usize, p: usize) {
        self.parent[w] = p;
        self.prev_sibling[w] = NONE;
        self.next_sibling[w] = self.first_child[p];
        if self.first_child[p] != NONE {
            self.prev_sibling[self.first_child[p]] = w;
        }
        self.first_child[p] = w;
    }

    /// Takes `w` off its parent's children.
    fn unlink(&mut self, w: usize) {
        let (prev, next) = (self.prev_sibling[w], self.next_sibling[w]);
        if prev == NONE {
            self.first_child[self.parent[w]] = next;
        } else {
            self.next_sibling[prev] = next;
        }
        if next != NONE {
            self.prev_sibling[next] = prev;
        }
    }
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every permutation of `0..n`.
    fn permutations(n: usize) -> Vec<Vec<usize>> {
        if n == 0 {
            return vec![vec![]];
        }
        let mut out = Vec::new();
        for p in permutations(n - 1) {
            for i in 0..n {
                let mut q = p.clone();
                q.insert(i, n - 1);
                out.push(q);
            }
        }
        out
    }

    #[test]
    fn matches_the_best_permutation() {
        let a: [f32; 12] = [0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 3.0, 1.0, -1.0, 0.5, 2.0, 2.0];
        let b: [f32; 12] = [0.5, 0.5, 2.0, 0.0, 0.0, -1.0, 1.0, 1.0, 4.0, 4.0, -2.0, 0.0];
        let dist = |i: usize, j: usize| {
            f64::from((a[2 * i] - b[2 * j]).powi(2) + (a[2 * i + 1] - b[2 * j + 1]).powi(2)).sqrt()
        };
        let best = permutations(6)
            .iter()
            .map(|p| p.iter().enumerate().map(|(i, &j)| dist(i, j)).sum::<f64>() / 6.0)
            .fold(f64::INFINITY, f64::min);
        assert!((emd(&a, &b, 2).unwrap() - best).abs() < 1e-12);
        assert!(emd(&a, &a, 2).unwrap().abs() < 1e-12);
        assert!(emd(&a, &b[..11], 2).is_err());
        assert!(emd(&a, &[], 2).is_err());
    }

    #[test]
    fn unequal_sets_split_their_mass() {
        // One point against two: half the mass to each.
        assert!((emd(&[0.0, 0.0], &[3.0, 4.0, 0.0, 1.0], 2).unwrap() - 3.0).abs() < 1e-12);
        // Three points on a line against two: 1/3 each against 1/2 each.
        let got = emd(&[0.0, 1.0, 2.0], &[0.0, 2.0], 1).unwrap();
        // 0 -> 0 (1/3), 1 -> 0 (1/6) and 2 (1/6), 2 -> 2 (1/3): cost 1/3.
        assert!((got - 1.0 / 3.0).abs() < 1e-12, "{got}");
    }
}
