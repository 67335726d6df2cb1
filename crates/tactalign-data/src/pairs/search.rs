//! The exact search behind [`super::pseudo_pairs`]: for each human transition,
//! the `N` robot transitions of its group with the smallest `S` under `delta`.
//!
//! Search: exact, in a tree of boxes over each group's robot transitions. `S`
//! is a sum of four Euclidean norms, so `S >= |f^h - f^r|` over all 18 features
//! `f = (p, lambda dp, o, lambda do)` (a sum of the norms of four blocks is at
//! least the norm of their concatenation), and for a robot transition inside an
//! axis-aligned box, `S` is at least the sum of the four terms' distances from
//! the query to the box. The robot transitions are ordered as a k-d tree's
//! leaves (split at the median of the axis of largest variance) and cut into
//! runs of consecutive transitions; each run has a box, and every `lanes`
//! consecutive boxes have a box around them, up to one root. Each query keeps
//! its `N` best transitions by `S` so far and the bound `b` they give (`delta`
//! until it has `N`). The queries descend the tree in blocks, nearest box
//! first, and a block skips a box whose bound exceeds each of its queries' `b`;
//! in a run it reaches, a transition is a candidate only if it passes two
//! screens against `b`, the Euclidean distance and the sum of the four terms'
//! distances, and only candidates have `S` computed (in `f64`, from the
//! features as given). None of these tests can reject a transition with `S <=
//! b`, so the search never misses a true neighbour, ties included.
//!
//! The tests run in `f32` on features centred on the group's mean, eight
//! queries (six with AVX2's fewer registers) against a run of robot
//! transitions or a node's boxes (two SIMD vectors) at a time in registers
//! (`pulp`, dispatched at run time: AVX-512 where present), and are widened by
//! a bound on their rounding error (`Screen`). The queries of a block are
//! neighbours too: each group's queries are put in k-d order first, and the
//! blocks of a parallel task descend together, so that a node's boxes and a
//! run's rows are read from memory once for all of them.
//!
//! Why not kiddo's k-d tree: at 100 fps most frame-to-frame motions are below
//! the pose noise, so their directions are noise, and a group's features
//! spread over about ten dimensions. A Euclidean radius query over 25,000 such
//! transitions visits most of the tree's leaves (`docs/notes/pair-search.md`: kiddo
//! took 66.6 s on the benchmark). The boxes here bound `S` itself, term by
//! term, which prunes more than the Euclidean ball that holds `S <= b`; on the
//! 10^6 benchmark a query block screens a fifth of its group's runs.

use pulp::{Simd, WithSimd};
use rayon::prelude::*;

use crate::pairs::{Transition, similarity};

/// `S`: `(p, lambda dp, o, lambda do)`.
fn features(t: &Transition) -> [f64; 18] {
    let mut f = [0.0; 18];
    f[..3].copy_from_slice(&t.pose[..3]);
    f[3..6].copy_from_slice(&t.motion[..3]);
    f[6..12].copy_from_slice(&t.pose[3..]);
    f[12..].copy_from_slice(&t.motion[3..]);
    f
}

/// The axes of the squared norms a run keeps in its first rows: all 18, then
/// the first three terms of `S` (`p`, `lambda dp`, `o`; the fourth, `lambda
/// do`, is the rest).
const NORMED: [std::ops::Range<usize>; 4] = [0..18, 0..3, 3..6, 6..12];

/// The features of each term of `S`, in the order of `features`.
const TERMS: [std::ops::Range<usize>; 4] = [0..3, 3..6, 6..12, 12..18];

/// Rows of a run: the squared norms over `NORMED`, then the 18 features.
const NORM_ROWS: usize = NORMED.len();
const ROWS: usize = NORM_ROWS + 18;

/// Rows of a node of the tree: its children's boxes, their lower corners (18
/// rows) then their upper corners (18 rows), a child per lane.
const BOX_ROWS: usize = 36;

/// A box that holds nothing: its bound is infinite.
const EMPTY_BOX: [f32; BOX_ROWS] = {
    let mut b = [f32::INFINITY; BOX_ROWS];
    let mut a = 18;
    while a < BOX_ROWS {
        b[a] = f32::NEG_INFINITY;
        a += 1;
    }
    b
};

/// Queries per parallel task: a multiple of both query blocks, so that every
/// block of a task is one leaf of the queries' k-d order.
const QUERIES_PER_TASK: usize = 48;

/// The most queries screened together against each run of robot transitions
/// (with AVX-512's 32 vector registers).
const QUERY_BLOCK: usize = 8;

/// Queries screened together with 16 vector registers (AVX2): with 8, the
/// AVX2 build kept some accumulators on the stack, loaded and stored on every
/// axis.
const QUERY_BLOCK_16_REGISTERS: usize = 6;

/// Queries screened together with instruction set `S`: a block's `2 q`
/// accumulators, the run's two vectors and a broadcast query value must fit in
/// the vector registers.
#[inline(always)]
fn block_len<S: Simd>() -> usize {
    if S::F32_LANES >= 16 { QUERY_BLOCK } else { QUERY_BLOCK_16_REGISTERS }
}

/// Unit roundoff of `f32`.
const U: f64 = f32::EPSILON as f64 / 2.0;

/// `f` centred on `centre`: the squared norms over `NORMED` in `f32`, the
/// features in `f32`, and the norm in `f64`.
fn centred(f: &[f64; 18], centre: &[f64; 18]) -> ([f32; NORM_ROWS], [f32; 18], f64) {
    let c: [f32; 18] = std::array::from_fn(|a| (f[a] - centre[a]) as f32);
    let norms = NORMED.map(|axes| c[axes].iter().map(|v| v * v).sum());
    let radius = f.iter().zip(centre).map(|(v, m)| (v - m) * (v - m)).sum::<f64>().sqrt();
    (norms, c, radius)
}

/// `ids` (indices into `points`) in the order of a k-d tree's leaves of `leaf`
/// points: split along the axis of largest variance at the multiple of `leaf`
/// nearest above the middle, then each half alike (on every core). Consecutive
/// `leaf`s of the result (all full but the last) lie close together. Points
/// with a non-finite feature go last.
fn kd_order(points: &[[f64; 18]], ids: Vec<usize>, leaf: usize) -> Vec<usize> {
    fn split(points: &[[f64; 18]], ids: &mut [usize], leaf: usize) {
        if ids.len() <= leaf {
            return;
        }
        // The axis of largest variance (the widest range let a few outlying
        // points choose, and the boxes pruned less).
        let (mut sum, mut squares) = ([0.0f64; 18], [0.0f64; 18]);
        for &i in ids.iter() {
            for a in 0..18 {
                sum[a] += points[i][a];
                squares[a] += points[i][a] * points[i][a];
            }
        }
        let count = ids.len() as f64;
        let variance = |a: usize| squares[a] / count - (sum[a] / count).powi(2);
        let axis = (0..18).map(|a| (variance(a), a)).max_by(|x, y| x.0.total_cmp(&y.0)).map_or(0, |(_, a)| a);
        // Above half and below the length, since the length exceeds `leaf`.
        let middle = (ids.len() / 2).div_ceil(leaf) * leaf;
        ids.select_nth_unstable_by(middle, |&i, &j| points[i][axis].total_cmp(&points[j][axis]));
        let parallel = ids.len() > 4096;
        let (low, high) = ids.split_at_mut(middle);
        if parallel {
            rayon::join(|| split(points, low, leaf), || split(points, high, leaf));
        } else {
            split(points, low, leaf);
            split(points, high, leaf);
        }
    }
    let (mut finite, rest): (Vec<usize>, Vec<usize>) =
        ids.into_iter().partition(|&i| points[i].iter().all(|v| v.is_finite()));
    split(points, &mut finite, leaf.max(1));
    finite.extend(rest);
    finite
}

/// The robot transitions of one group laid out for the search: runs of `lanes`
/// transitions (two SIMD vectors) in k-d order, each run holding `ROWS` rows of
/// `lanes` values in `f32` (their squared norms over `NORMED`, then their
/// centred features), and the tree of boxes over the runs.
pub(super) struct GroupIndex<'a> {
    robot: &'a [Transition],
    /// The robot features' mean, subtracted from both sides.
    centre: [f64; 18],
    /// Transitions per run, and children per node of the tree.
    lanes: usize,
    /// The robot transition in each lane of the runs, run after run; the
    /// transitions with a non-finite feature (never paired) are left out.
    order: Vec<usize>,
    /// `(runs, ROWS, lanes)`; padding lanes have infinite norms.
    runs: Vec<f32>,
    /// The tree: `nodes[k]` is level `k + 1`, `(nodes, BOX_ROWS, lanes)`, a
    /// node's lanes the boxes of its children on level `k` (level 0: the runs).
    /// The last level has one node, the root; none when there is one run.
    nodes: Vec<Vec<f32>>,
    /// The largest centred robot feature norm.
    robot_radius: f64,
}

/// The widths of the instruction set `pulp` dispatches to here: transitions per
/// run, and queries per block.
struct Widths;

impl WithSimd for Widths {
    type Output = (usize, usize);

    #[inline(always)]
    fn with_simd<S: Simd>(self, _: S) -> (usize, usize) {
        (2 * S::F32_LANES, block_len::<S>())
    }
}

impl<'a> GroupIndex<'a> {
    /// The index of `robot`, laid out for the instruction set `pulp`
    /// dispatches to.
    pub(super) fn new(robot: &'a [Transition]) -> Self {
        Self::with_lanes(robot, pulp::Arch::new().dispatch(Widths).0)
    }

    /// The index of `robot` in runs of `lanes` transitions.
    fn with_lanes(robot: &'a [Transition], lanes: usize) -> Self {
        let features: Vec<[f64; 18]> = robot.iter().map(features).collect();
        // Transitions with a non-finite feature have a non-finite `S` and are
        // never paired.
        let finite: Vec<usize> = (0..robot.len()).filter(|&j| features[j].iter().all(|v| v.is_finite())).collect();
        let mut centre = [0.0; 18];
        for &j in &finite {
            centre.iter_mut().zip(&features[j]).for_each(|(c, v)| *c += v);
        }
        centre.iter_mut().for_each(|c| *c /= finite.len().max(1) as f64);
        let order = kd_order(&features, finite, lanes);
        let mut runs = vec![0.0; order.len().div_ceil(lanes) * ROWS * lanes];
        let mut boxes = vec![EMPTY_BOX; order.len().div_ceil(lanes)];
        let mut robot_radius: f64 = 0.0;
        for ((run, bounds), ids) in runs.chunks_exact_mut(ROWS * lanes).zip(&mut boxes).zip(order.chunks(lanes)) {
            run[..NORM_ROWS * lanes].fill(f32::INFINITY);
            for (lane, &j) in ids.iter().enumerate() {
                let (norms, values, radius) = centred(&features[j], &centre);
                for (row, v) in norms.into_iter().chain(values).enumerate() {
                    run[row * lanes + lane] = v;
                }
                for (a, &v) in values.iter().enumerate() {
                    bounds[a] = bounds[a].min(v);
                    bounds[18 + a] = bounds[18 + a].max(v);
                }
                robot_radius = robot_radius.max(radius);
            }
        }
        let mut nodes = Vec::new();
        while boxes.len() > 1 {
            let mut level = vec![0.0; boxes.len().div_ceil(lanes) * BOX_ROWS * lanes];
            let mut parents = vec![EMPTY_BOX; boxes.len().div_ceil(lanes)];
            for ((node, parent), children) in
                level.chunks_exact_mut(BOX_ROWS * lanes).zip(&mut parents).zip(boxes.chunks(lanes))
            {
                for (row, corner) in node.chunks_exact_mut(lanes).enumerate() {
                    corner.fill(EMPTY_BOX[row]);
                }
                for (lane, child) in children.iter().enumerate() {
                    for (row, &v) in child.iter().enumerate() {
                        node[row * lanes + lane] = v;
                        parent[row] = if row < 18 { parent[row].min(v) } else { parent[row].max(v) };
                    }
                }
            }
            nodes.push(level);
            boxes = parents;
        }
        Self { robot, centre, lanes, order, runs, nodes, robot_radius }
    }

    /// For each of `queries`, the `n` robot transitions nearest under `S` with
    /// `S < delta`, nearest first (ties by index); on every core.
    pub(super) fn nearest(&self, queries: &[Transition], n: usize, delta: f64) -> Vec<Vec<(f64, usize)>> {
        let block = pulp::Arch::new().dispatch(Widths).1;
        let order = kd_order(&queries.iter().map(features).collect::<Vec<_>>(), (0..queries.len()).collect(), block);
        let ordered: Vec<Transition> = order.iter().map(|&i| queries[i]).collect();
        let found: Vec<Vec<(f64, usize)>> = ordered
            .par_chunks(QUERIES_PER_TASK)
            .flat_map_iter(|task| pulp::Arch::new().dispatch(Scan { index: self, queries: task, n, delta }))
            .collect();
        let mut out = vec![Vec::new(); queries.len()];
        for (&i, best) in order.iter().zip(found) {
            out[i] = best;
        }
        out
    }
}

/// The `f32` screens of one query: which distances, as the scan computes them,
/// may belong to a robot transition with `S <= b`.
///
/// The scan computes squared distances `D~` (all 18 axes, or one term's) from
/// the `f32` features as `|q|^2 + |r|^2 - 2 q.r`. With `M` the sum of the two
/// centred feature norms and `u` the unit roundoff of `f32`:
///
/// - rounding the features to `f32` moves the distance, and the sum of the four
///   terms' distances, by at most `2 u M` (Cauchy-Schwarz over the terms);
/// - the norms and the dot product (at most 18 products, fused or not) put each
///   `D~` within `eps = 64 u M^2` of the rounded features' squared distance
///   (Higham's `gamma_n` gives `40 u M^2`; the rest is room, for the `f64`
///   centring too).
///
/// So with `T = b + 2 u M` a transition with `S <= b` has `D~ <= T^2 + eps`
/// (the Euclidean screen), and its terms' roots `sqrt(max(D~_k - slack_k, 0))`
/// sum to at most `T` (the root-sum screen; three terms computed, `slack =
/// eps`, the last found as `D~` minus the three, `slack = 5 eps + 4 u E` with
/// `E` the Euclidean limit, for its three roundings). Each limit is widened by
/// a few `u` for the rounding of the test itself and rounded up to `f32`, so
/// the screens only let more transitions through, never fewer.
///
/// A box holds the rounded features of its transitions, so one that holds a
/// transition with `S <= b` has its four terms' distances from the rounded
/// query summing to at most `T` too. The computed sum (a rounded difference
/// per axis, at most six squares per term, four roots, three additions) is
/// within `16 u` of that, relatively: a box is skipped only above `T (1 + 32
/// u)`.
struct Screen {
    /// `2 u M`.
    feature_slack: f64,
    /// `eps = 64 u M^2`.
    product_slack: f64,
}

impl Screen {
    /// The screen of a query with centred feature norm `query_radius` against
    /// robot transitions of centred norms up to `robot_radius`.
    fn new(query_radius: f64, robot_radius: f64) -> Self {
        let m = query_radius + robot_radius;
        Self { feature_slack: 2.0 * U * m, product_slack: 64.0 * U * m * m }
    }

    /// The limits for a bound `b`: on `D~`, on the terms' root sum, the
    /// amounts taken off the first three terms' `D~_k` and off the last's
    /// before their roots, and on a box's bound.
    fn limits(&self, b: f64) -> Limits {
        let t = b + self.feature_slack;
        let euclidean = (t * t + self.product_slack) * (1.0 + 4.0 * U);
        let rest = 5.0 * self.product_slack + 4.0 * U * euclidean;
        let up = |x: f64| (x as f32).next_up();
        Limits {
            euclidean: up(euclidean),
            roots: up(t * (1.0 + 8.0 * U)),
            slack: up(self.product_slack),
            slack_rest: up(rest),
            boxes: up(t * (1.0 + 32.0 * U)),
        }
    }
}

/// `Screen::limits` for one bound, in `f32`.
#[derive(Debug, Clone, Copy)]
struct Limits {
    /// On `D~`.
    euclidean: f32,
    /// On the terms' root sum.
    roots: f32,
    /// Taken off each of the first three terms' `D~_k` before its root.
    slack: f32,
    /// Taken off the last term's `D~_k`.
    slack_rest: f32,
    /// On a box's bound.
    boxes: f32,
}

impl Limits {
    /// Limits nothing passes: for a query with a non-finite feature.
    const NONE: Self = Self {
        euclidean: f32::NEG_INFINITY,
        roots: f32::NEG_INFINITY,
        slack: 0.0,
        slack_rest: 0.0,
        boxes: f32::NEG_INFINITY,
    };
}

/// `|q_i|^2 + |r|^2 - 2 q_i . r` of each query `i` of a block (`scaled` its
/// `-2 q`, `norms` its squared norms) against the run's two vectors of lanes,
/// in the first `block_len` entries (the rest hold the run's norms only).
///
/// The loops index the accumulators explicitly: written with iterators, the
/// compiler kept them on the stack and this pass ran much slower.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn distances<S: Simd>(
    simd: S,
    run: &[f32],
    lanes: usize,
    scaled: &[[f32; 18]; QUERY_BLOCK],
    norms: &[[f32; NORM_ROWS]; QUERY_BLOCK],
) -> [[S::f32s; 2]; QUERY_BLOCK] {
    let robot_norms = row::<S>(run, lanes, 0);
    let (r0, r1) = (robot_norms[0], robot_norms[1]);
    let mut acc = [[r0, r1]; QUERY_BLOCK];
    for i in 0..block_len::<S>() {
        let norm = simd.splat_f32s(norms[i][0]);
        acc[i][0] = simd.add_f32s(r0, norm);
        acc[i][1] = simd.add_f32s(r1, norm);
    }
    for axis in 0..18 {
        let values = row::<S>(run, lanes, NORM_ROWS + axis);
        let (v0, v1) = (values[0], values[1]);
        for i in 0..block_len::<S>() {
            let q = simd.splat_f32s(scaled[i][axis]);
            acc[i][0] = simd.mul_add_e_f32s(q, v0, acc[i][0]);
            acc[i][1] = simd.mul_add_e_f32s(q, v1, acc[i][1]);
        }
    }
    acc
}

/// Row `k` of a run of `lanes` transitions, as SIMD vectors.
#[inline(always)]
fn row<S: Simd>(run: &[f32], lanes: usize, k: usize) -> &[S::f32s] {
    S::as_simd_f32s(&run[k * lanes..][..lanes]).0
}

/// `D~` over the axes `NORMED[k]` for vector `v` of a run: the squared distance
/// from a query with squared norm `query_norm` there and features times -2
/// `scaled`.
#[inline(always)]
fn term_distance<S: Simd>(
    simd: S,
    run: &[f32],
    lanes: usize,
    v: usize,
    k: usize,
    query_norm: f32,
    scaled: &[f32; 18],
) -> S::f32s {
    let mut d = simd.add_f32s(row::<S>(run, lanes, k)[v], simd.splat_f32s(query_norm));
    for axis in NORMED[k].clone() {
        d = simd.mul_add_e_f32s(simd.splat_f32s(scaled[axis]), row::<S>(run, lanes, NORM_ROWS + axis)[v], d);
    }
    d
}

/// `sqrt(max(x - slack, 0))`.
#[inline(always)]
fn root<S: Simd>(simd: S, x: S::f32s, slack: S::f32s) -> S::f32s {
    simd.sqrt_f32s(simd.max_f32s(simd.sub_f32s(x, slack), simd.splat_f32s(0.0)))
}

/// The lanes a mask sets, as bits (lane 0 lowest): `pulp`'s masks are bits on
/// AVX-512 and all-ones lanes elsewhere.
#[inline(always)]
fn lane_bits<S: Simd>(mask: S::m32s) -> u32 {
    let bytes: &[u8] = pulp::bytemuck::bytes_of(&mask);
    match bytes.len() {
        1 => u32::from(bytes[0]),
        2 => u32::from(u16::from_le_bytes([bytes[0], bytes[1]])),
        // Each lane's top bit, shifted to its place.
        _ => pulp::bytemuck::cast_slice::<S::m32s, u32>(std::slice::from_ref(&mask))
            .iter()
            .enumerate()
            .fold(0, |bits, (l, lane)| bits | (lane >> 31) << l),
    }
}

/// The sum over the four terms of the distance from a query (centred features
/// `q`) to each box of a node (two vectors of lanes): at most `S` for every
/// transition inside the box.
#[inline(always)]
fn box_bounds<S: Simd>(simd: S, node: &[f32], lanes: usize, q: &[f32; 18]) -> [S::f32s; 2] {
    let zero = simd.splat_f32s(0.0);
    let mut sum = [zero; 2];
    for axes in TERMS {
        let mut squares = [zero; 2];
        for a in axes {
            let x = simd.splat_f32s(q[a]);
            let (lo, hi) = (row::<S>(node, lanes, a), row::<S>(node, lanes, 18 + a));
            for v in 0..2 {
                let gap = simd.max_f32s(simd.max_f32s(simd.sub_f32s(lo[v], x), simd.sub_f32s(x, hi[v])), zero);
                squares[v] = simd.mul_add_e_f32s(gap, gap, squares[v]);
            }
        }
        for v in 0..2 {
            sum[v] = simd.add_f32s(sum[v], simd.sqrt_f32s(squares[v]));
        }
    }
    sum
}

/// One group's search for blocks of queries (see the module docs).
struct Scan<'a, 'b> {
    index: &'b GroupIndex<'a>,
    queries: &'b [Transition],
    n: usize,
    delta: f64,
}

/// A block of up to `block_len` queries as the search holds them.
struct Block<'q> {
    queries: &'q [Transition],
    /// Centred features per query.
    values: [[f32; 18]; QUERY_BLOCK],
    /// `-2 q` per query (exact in `f32` once `q` is).
    scaled: [[f32; 18]; QUERY_BLOCK],
    /// Squared norms per query, as in a run's first rows; unused slots have
    /// infinite norms and never pass.
    norms: [[f32; NORM_ROWS]; QUERY_BLOCK],
    screens: Vec<Screen>,
    /// `Screen::limits` of each query's bound so far.
    limits: Vec<Limits>,
    /// Their limits on a box's bound; unused slots admit nothing.
    box_limits: [f32; QUERY_BLOCK],
    /// The `n` best so far per query, by `(S, index)`.
    best: Vec<Vec<(f64, usize)>>,
}

impl<'q> Block<'q> {
    fn new(queries: &'q [Transition], index: &GroupIndex, n: usize, delta: f64) -> Self {
        let mut values = [[0.0f32; 18]; QUERY_BLOCK];
        let mut scaled = [[0.0f32; 18]; QUERY_BLOCK];
        let mut norms = [[f32::INFINITY; NORM_ROWS]; QUERY_BLOCK];
        let mut screens = Vec::with_capacity(queries.len());
        let mut limits = Vec::with_capacity(queries.len());
        for (i, q) in queries.iter().enumerate() {
            let f = features(q);
            let (part_norms, centred_values, radius) = centred(&f, &index.centre);
            values[i] = centred_values;
            scaled[i] = centred_values.map(|v| -2.0 * v);
            norms[i] = part_norms;
            screens.push(Screen::new(radius, index.robot_radius));
            // A non-finite feature makes `S` non-finite: such a query is never paired.
            let finite = f.iter().all(|v| v.is_finite());
            limits.push(if finite { screens[i].limits(delta) } else { Limits::NONE });
        }
        let box_limits = std::array::from_fn(|i| limits.get(i).map_or(f32::NEG_INFINITY, |l: &Limits| l.boxes));
        let best = vec![Vec::with_capacity(n + 1); queries.len()];
        Self { queries, values, scaled, norms, screens, limits, box_limits, best }
    }

    /// Whether a query's bound so far admits its bound on `S` in a node.
    fn needs(&self, bounds: &[f32; QUERY_BLOCK]) -> bool {
        bounds.iter().zip(&self.box_limits).fold(false, |any, (b, l)| any | (b <= l))
    }

    /// Query `i`'s candidate `j` at similarity `s`, kept if among the `n` best.
    fn offer(&mut self, i: usize, j: usize, s: f64, n: usize, delta: f64) {
        let kept = &mut self.best[i];
        let at = kept.partition_point(|&(t, k)| (t, k) < (s, j));
        if s < delta && at < n {
            kept.insert(at, (s, j));
            kept.truncate(n);
            if kept.len() == n {
                self.limits[i] = self.screens[i].limits(kept[n - 1].0);
                self.box_limits[i] = self.limits[i].boxes;
            }
        }
    }

    /// Each query's bounds on `S` in the children of a node (`boxes`), and
    /// their smallest that the query's bound admits, infinite where none
    /// does (and past the node's last child, whose empty box has an infinite
    /// bound).
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn child_bounds<S: Simd>(
        &self,
        simd: S,
        boxes: &[f32],
        lanes: usize,
    ) -> ([[S::f32s; 2]; QUERY_BLOCK], [S::f32s; 2]) {
        let infinite = simd.splat_f32s(f32::INFINITY);
        let mut lower = [[infinite; 2]; QUERY_BLOCK];
        let mut nearest = [infinite; 2];
        for i in 0..self.queries.len() {
            let limit = simd.splat_f32s(self.box_limits[i]);
            lower[i] = box_bounds(simd, boxes, lanes, &self.values[i]);
            for (v, &b) in lower[i].iter().enumerate() {
                let admitted = simd.less_than_or_equal_f32s(b, limit);
                nearest[v] = simd.select_f32s(admitted, simd.min_f32s(nearest[v], b), nearest[v]);
            }
        }
        (lower, nearest)
    }

    /// Screens run `r` against every query of the block.
    #[inline(always)]
    fn scan<S: Simd>(&mut self, simd: S, index: &GroupIndex, r: usize, n: usize, delta: f64) {
        let lanes = index.lanes;
        let run = &index.runs[r * ROWS * lanes..][..ROWS * lanes];
        let acc = distances(simd, run, lanes, &self.scaled, &self.norms);
        for (i, d) in acc.iter().take(self.queries.len()).enumerate() {
            let euclidean = simd.splat_f32s(self.limits[i].euclidean);
            let near = simd
                .or_m32s(simd.less_than_or_equal_f32s(d[0], euclidean), simd.less_than_or_equal_f32s(d[1], euclidean));
            if lane_bits::<S>(near) != 0 {
                for (v, &d) in d.iter().enumerate() {
                    self.refine(simd, index, run, (i, r, v), d, n, delta);
                }
            }
        }
    }

    /// Query `i`'s candidates among vector `v` of run `r` (`run`), whose
    /// computed squared distances are `d`: the lanes that pass both screens,
    /// offered with their exact `S`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn refine<S: Simd>(
        &mut self,
        simd: S,
        index: &GroupIndex,
        run: &[f32],
        (i, r, v): (usize, usize, usize),
        d: S::f32s,
        n: usize,
        delta: f64,
    ) {
        let limits = self.limits[i];
        let [euclidean, roots, slack, slack_rest] =
            [limits.euclidean, limits.roots, limits.slack, limits.slack_rest].map(|l| simd.splat_f32s(l));
        // The terms' root sum: the first three terms computed, the last the
        // rest of `d`.
        let (lanes, norms, scaled) = (index.lanes, &self.norms[i], &self.scaled[i]);
        let p = term_distance(simd, run, lanes, v, 1, norms[1], scaled);
        let dp = term_distance(simd, run, lanes, v, 2, norms[2], scaled);
        let o = term_distance(simd, run, lanes, v, 3, norms[3], scaled);
        let rest = simd.sub_f32s(simd.sub_f32s(simd.sub_f32s(d, p), dp), o);
        let sum = simd.add_f32s(
            simd.add_f32s(root(simd, p, slack), root(simd, dp, slack)),
            simd.add_f32s(root(simd, o, slack), root(simd, rest, slack_rest)),
        );
        let pass = simd.and_m32s(simd.less_than_or_equal_f32s(d, euclidean), simd.less_than_or_equal_f32s(sum, roots));
        let mut bits = lane_bits::<S>(pass);
        while bits != 0 {
            let slot = r * index.lanes + v * S::F32_LANES + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if let Some(&j) = index.order.get(slot) {
                self.offer(i, j, similarity(&self.queries[i], &index.robot[j]), n, delta);
            }
        }
    }
}

/// The most blocks searched together: the blocks of one parallel task.
const MAX_BLOCKS: usize = QUERIES_PER_TASK / QUERY_BLOCK_16_REGISTERS;

/// Each query's bound on `S` in a node, block by block.
type Bounds = [[f32; QUERY_BLOCK]; MAX_BLOCKS];

/// Descends the tree from its root for up to `MAX_BLOCKS` blocks together,
/// nearest box first, and screens each run it reaches against the blocks that
/// need it: a node's boxes and a run's rows are read from memory once for all
/// the blocks.
#[inline(always)]
fn search<S: Simd>(simd: S, index: &GroupIndex, blocks: &mut [Block], n: usize, delta: f64) {
    let lanes = index.lanes;
    let infinite = simd.splat_f32s(f32::INFINITY);
    let mut stack: Vec<(usize, usize, Bounds)> = vec![(index.nodes.len(), 0, [[0.0; QUERY_BLOCK]; MAX_BLOCKS])];
    let mut children: Vec<u64> = Vec::with_capacity(lanes);
    let mut lower = [[[infinite; 2]; QUERY_BLOCK]; MAX_BLOCKS];
    while let Some((level, node, bounds)) = stack.pop() {
        // The bounds may have tightened since the node was put on the stack.
        let need: [bool; MAX_BLOCKS] =
            std::array::from_fn(|b| blocks.get(b).is_some_and(|block| block.needs(&bounds[b])));
        if level == 0 {
            for (block, _) in blocks.iter_mut().zip(need).filter(|(_, need)| *need) {
                block.scan(simd, index, node, n, delta);
            }
            continue;
        }
        let boxes = &index.nodes[level - 1][node * BOX_ROWS * lanes..][..BOX_ROWS * lanes];
        let mut nearest = [infinite; 2];
        for ((block, lower), _) in blocks.iter().zip(&mut lower).zip(need).filter(|(_, need)| *need) {
            let (block_lower, block_nearest) = block.child_bounds(simd, boxes, lanes);
            *lower = block_lower;
            for v in 0..2 {
                nearest[v] = simd.min_f32s(nearest[v], block_nearest[v]);
            }
        }
        // `(MAX_BLOCKS, QUERY_BLOCK, lanes)`.
        let lower: &[f32] = pulp::bytemuck::cast_slice(&lower);
        let nearest: &[f32] = pulp::bytemuck::cast_slice(&nearest);
        // By bound then lane, as one integer (a finite `f32` bound is at least
        // zero, so its bits order as it does).
        children.clear();
        children.extend(
            nearest
                .iter()
                .enumerate()
                .filter(|(_, b)| b.is_finite())
                .map(|(c, b)| u64::from(b.to_bits()) << 32 | c as u64),
        );
        children.sort_unstable();
        let lane = |key: u64| (key & u64::from(u32::MAX)) as usize;
        // Child `c`'s bounds of block `b`'s query `i`, infinite where the block
        // did not need the node.
        let child = |b: usize, i: usize, c: usize| {
            if need[b] { lower[(b * QUERY_BLOCK + i) * lanes + c] } else { f32::INFINITY }
        };
        if level == 1 {
            // The children are runs: screened here, nearest first, against
            // each block whose bounds, tightened by the runs before, admit it.
            for c in children.iter().map(|&key| lane(key)) {
                for (b, block) in blocks.iter_mut().enumerate() {
                    if block.needs(&std::array::from_fn(|i| child(b, i, c))) {
                        block.scan(simd, index, node * lanes + c, n, delta);
                    }
                }
            }
            continue;
        }
        // Farthest first onto the stack, so the nearest is visited next.
        for c in children.iter().rev().map(|&key| lane(key)) {
            stack.push((level - 1, node * lanes + c, std::array::from_fn(|b| std::array::from_fn(|i| child(b, i, c)))));
        }
    }
}

impl WithSimd for Scan<'_, '_> {
    type Output = Vec<Vec<(f64, usize)>>;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output {
        let Self { index, queries, n, delta } = self;
        debug_assert_eq!(index.lanes, 2 * S::F32_LANES, "the runs are laid out for this instruction set");
        let mut blocks: Vec<Block> =
            queries.chunks(block_len::<S>()).map(|block| Block::new(block, index, n, delta)).collect();
        if !index.order.is_empty() {
            for task in blocks.chunks_mut(MAX_BLOCKS) {
                search(simd, index, task, n, delta);
            }
        }
        blocks.into_iter().flat_map(|b| b.best).collect()
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::pairs::{Groups, Pair, PairConfig, pseudo_pairs};
    use crate::preprocess::WindowIndex;

    fn random(rng: &mut ChaCha8Rng, i: usize, spread: f64) -> Transition {
        let mut pose = [0.0; 9];
        let mut motion = [0.0; 9];
        pose.iter_mut().for_each(|v| *v = spread * rng.random_range(-1.0..1.0));
        motion.iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
        Transition {
            at: WindowIndex { episode: 0, frame: i as u32, finger: 0 },
            pose,
            motion,
            contact: rng.random_bool(0.5),
            level: 0.0,
        }
    }

    #[test]
    fn search_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Spread 0: every transition at one pose (a fingertip held still), so only
        // the motion terms rank them. Offset: poses far from the origin, where
        // f32 keeps fewer digits of their differences. Clusters: transitions
        // close to one of a few, so that the tree's boxes prune most of it.
        // Copies: each robot transition 16 times, so that a run's box can be a
        // point, where a box's bound is `S` itself.
        let cases = [(0.0, 0.0, 0, 1), (0.3, 0.0, 0, 1), (1.0, 0.0, 0, 1), (3.0, 0.0, 0, 1), (0.3, 1e3, 0, 1)];
        for (spread, offset, clusters, copies) in cases.into_iter().chain([(1.0, 0.0, 20, 1), (0.3, 0.0, 0, 16)]) {
            let centres: Vec<Transition> = (0..clusters).map(|i| random(&mut rng, i, spread)).collect();
            let draw = |rng: &mut ChaCha8Rng, i: usize| {
                let t = random(rng, i, spread);
                if centres.is_empty() {
                    return t;
                }
                let c = &centres[rng.random_range(0..centres.len())];
                let near = |a: [f64; 9], b: [f64; 9]| std::array::from_fn(|k| a[k] + 0.02 * b[k]);
                Transition { pose: near(c.pose, t.pose), motion: near(c.motion, t.motion), ..t }
            };
            let distinct: Vec<Transition> = (0..5000 / copies).map(|i| draw(&mut rng, i)).collect();
            let mut robot: Vec<Transition> = (0..distinct.len() * copies)
                .map(|i| Transition { at: WindowIndex { frame: i as u32, ..distinct[0].at }, ..distinct[i / copies] })
                .collect();
            // Exact duplicates, held still with no motion: ties at every rank.
            let still = Transition { motion: [0.0; 9], ..robot[0] };
            robot.extend((0..8).map(|i| Transition { at: WindowIndex { frame: 5000 + i, ..still.at }, ..still }));
            // A transition with a non-finite feature is never paired.
            robot.push(Transition { pose: [f64::NAN; 9], ..robot[1] });
            let mut human: Vec<Transition> = (0..100).map(|i| draw(&mut rng, i)).collect();
            human.push(Transition { contact: true, ..still });
            human.push(Transition { contact: false, ..still });
            human.push(Transition { motion: [f64::INFINITY; 9], ..human[0] });
            for t in robot.iter_mut().chain(&mut human) {
                t.pose.iter_mut().for_each(|v| *v += offset);
            }
            let key = ("t".to_string(), "o".to_string(), 0, 0, 0);
            let cfg = PairConfig::default();
            let got = pseudo_pairs(
                &Groups::from([(key.clone(), human.clone())]),
                &Groups::from([(key, robot.clone())]),
                &cfg,
            )
            .unwrap();
            let mut want = Vec::new();
            let mut within = 0;
            for q in &human {
                let mut all: Vec<(f64, usize)> = robot
                    .iter()
                    .enumerate()
                    .map(|(j, r)| (similarity(q, r), j))
                    .filter(|(s, _)| *s < cfg.delta)
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                for &(s, j) in all.iter().take(cfg.n_nearest) {
                    within += 1;
                    if robot[j].contact == q.contact {
                        want.push(Pair { human: q.at, robot: robot[j].at, similarity: s });
                    }
                }
            }
            assert!(within > 0, "spread {spread}: too few pairs to test the search");
            let case = format!("spread {spread}, offset {offset}, clusters {clusters}, copies {copies}");
            assert_eq!(got.counts.within_delta, within, "{case}");
            assert_eq!(got.pairs, want, "{case}");
        }
    }

    #[test]
    fn scalar_fallback_finds_what_the_dispatched_scan_finds() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let robot: Vec<Transition> = (0..1000).map(|i| random(&mut rng, i, 0.3)).collect();
        let human: Vec<Transition> = (0..50).map(|i| random(&mut rng, i, 0.3)).collect();
        let (n, delta) = (3, 2.0);
        let dispatched = GroupIndex::new(&robot).nearest(&human, n, delta);
        let index = GroupIndex::with_lanes(&robot, 2);
        let scalar = pulp::Scalar::new().vectorize(Scan { index: &index, queries: &human, n, delta });
        assert!(dispatched.iter().map(Vec::len).sum::<usize>() > 0);
        assert_eq!(dispatched, scalar);
    }

    #[test]
    fn kd_order_puts_close_points_together_and_non_finite_ones_last() {
        // Two far clusters of 64 points, shuffled, and one point with a NaN.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut points: Vec<[f64; 18]> =
            (0..128).map(|i| std::array::from_fn(|_| 100.0 * (i % 2) as f64 + rng.random_range(0.0..1.0))).collect();
        points.insert(5, [f64::NAN; 18]);
        let order = kd_order(&points, (0..points.len()).collect(), 16);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..points.len()).collect::<Vec<_>>(), "a permutation");
        assert_eq!(order.last(), Some(&5));
        // Every leaf of 16 lies in one cluster.
        for leaf in order[..128].chunks(16) {
            let cluster = |i: &usize| points[*i][0] > 50.0;
            assert!(leaf.iter().all(|i| cluster(i) == cluster(&leaf[0])), "{leaf:?}");
        }
    }
}
