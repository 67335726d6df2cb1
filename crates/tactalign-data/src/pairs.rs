//! Pseudo-pairs from hand–object motion (paper Sec. "Pseudo-Pair Extraction", App.
//! "Pseudo-pairs"; SPEC 1.4).
//!
//! Per task, fingertip positions, object positions and object rotation vectors are
//! normalised with the robot data's statistics ([`PoseNorm`]). A transition of
//! fingertip `k` at frame `i` is `O_i = (p_i, o_i, p_{i+1}, o_{i+1})`; two
//! transitions are compared by
//!
//! ```text
//! S = |p^h - p^r| + |o^h - o^r| + lambda |dp^h - dp^r| + lambda |do^h - do^r|
//! ```
//!
//! with `dp = (p_{i+1} - p_i) / |p_{i+1} - p_i|` and `do` likewise (zero when the
//! motion is zero), `|.|` Euclidean. For each human transition the `N` robot
//! transitions of smallest `S` with `S < delta` are taken from demonstrations of
//! the same task, object, reset and goal state and the same fingertip; then only
//! pairs whose contact states agree are kept (contact: post-processed tactile norm
//! at frame `i` at least the sensor's threshold). Only demonstrations whose object
//! pose is known everywhere take part. A pair joins the latents of
//! `(episode, frame i, fingertip k)` on each side.
//!
//! Search: an exact scan of each group's robot transitions. `S` is a sum of
//! four Euclidean norms, so `S >= |f^h - f^r|` over all 18 features `f = (p,
//! lambda dp, o, lambda do)` (a sum of the norms of four blocks is at least the
//! norm of their concatenation): a robot transition with `S <= b` lies within
//! Euclidean distance `b` of the query. Each query keeps its `N` best
//! transitions by `S` so far and the bound `b` they give (`delta` until it has
//! `N`); a transition is a candidate only if it passes two screens against `b`,
//! the Euclidean distance and the sum of the four terms' distances, and only
//! candidates have `S` computed (in `f64`, from the features as given). Neither
//! screen can reject a transition with `S <= b`, so the search never misses a
//! true neighbour, ties included. The scan visits every eighth run of
//! transitions first, so that the bound is tight early.
//!
//! The screens run in `f32` on features centred on the group's mean, eight
//! queries (six with AVX2's fewer registers) against a run of robot
//! transitions (two SIMD vectors) at a time in registers (`pulp`, dispatched
//! at run time: AVX-512 where present), and are widened by a bound on their
//! rounding error (`Screen`).
//!
//! Why not a k-d tree: at 100 fps most frame-to-frame motions are below the pose
//! noise, so their directions are noise, and a group's features spread over
//! about ten dimensions. A k-d tree of 25,000 such transitions visits most of
//! its leaves for every query (README "Pair search": kiddo took 66.6 s on the
//! benchmark this scan does in about 10 s).

use std::collections::BTreeMap;
use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use pulp::{Simd, WithSimd};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::preprocess::{PoseNorm, ProcessedEpisode, WindowIndex};
use crate::recording::Dataset;

/// Pairing parameters (paper values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairConfig {
    /// `lambda`, the weight of the motion terms (paper: 1).
    pub lambda: f64,
    /// `N`, robot transitions kept per human transition (paper: 3).
    pub n_nearest: usize,
    /// `delta`, the largest similarity kept (paper: 2.0).
    pub delta: f64,
}

impl Default for PairConfig {
    fn default() -> Self {
        Self { lambda: 1.0, n_nearest: 3, delta: 2.0 }
    }
}

impl PairConfig {
    /// Refuses values that cannot work.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| Err(DataError::Shape { field: field.into(), reason: reason.into() });
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return bad("pairs.lambda", "must be finite and >= 0");
        }
        if self.n_nearest == 0 {
            return bad("pairs.n_nearest", "must be at least 1");
        }
        if !(self.delta.is_finite() && self.delta > 0.0) {
            return bad("pairs.delta", "must be finite and positive");
        }
        Ok(())
    }
}

/// One transition: where it is, its 18 features and its contact state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The latent it pairs (episode, frame `i`, fingertip).
    pub at: WindowIndex,
    /// `(p_i, o_i)`, normalised.
    pub pose: [f64; 9],
    /// `(lambda dp, lambda do)`, unit directions scaled by lambda.
    pub motion: [f64; 9],
    /// Contact at frame `i`.
    pub contact: bool,
}

/// `S` between two transitions.
pub fn similarity(a: &Transition, b: &Transition) -> f64 {
    let norm = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(u, v)| (u - v) * (u - v)).sum::<f64>().sqrt();
    norm(&a.pose[..3], &b.pose[..3])
        + norm(&a.pose[3..], &b.pose[3..])
        + norm(&a.motion[..3], &b.motion[..3])
        + norm(&a.motion[3..], &b.motion[3..])
}

/// `d / |d|`, or zero where `d` is (near) zero: a motion's direction.
pub fn direction<const D: usize>(d: [f64; D]) -> [f64; D] {
    let n = d.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 1e-12 { d.map(|v| v / n) } else { [0.0; D] }
}

/// The transitions of every fingertip of one processed episode, normalised with
/// `norm`; empty when the object pose is unknown anywhere.
pub fn transitions(episode: u32, processed: &ProcessedEpisode, norm: &PoseNorm, lambda: f64) -> Vec<Transition> {
    if processed.object_pose.as_slice().iter().any(|v| !v.is_finite()) {
        return Vec::new();
    }
    let (tips, object) = norm.apply(processed);
    let fingers = tips.width() / 3;
    let mut out = Vec::with_capacity(processed.len().saturating_sub(1) * fingers);
    for i in 0..processed.len().saturating_sub(1) {
        let (Some(t0), Some(t1), Some(o0), Some(o1)) = (tips.row(i), tips.row(i + 1), object.row(i), object.row(i + 1))
        else {
            continue;
        };
        let d_obj = direction([0, 1, 2, 3, 4, 5].map(|a| f64::from(o1[a] - o0[a])));
        for k in 0..fingers {
            let p0 = &t0[3 * k..3 * k + 3];
            let p1 = &t1[3 * k..3 * k + 3];
            let dp = direction([0, 1, 2].map(|a| f64::from(p1[a] - p0[a])));
            let mut pose = [0.0; 9];
            let mut motion = [0.0; 9];
            for a in 0..3 {
                pose[a] = f64::from(p0[a]);
                motion[a] = lambda * dp[a];
            }
            for a in 0..6 {
                pose[3 + a] = f64::from(o0[a]);
                motion[3 + a] = lambda * d_obj[a];
            }
            out.push(Transition {
                at: WindowIndex { episode, frame: i as u32, finger: k as u8 },
                pose,
                motion,
                contact: processed.in_contact(i, k),
            });
        }
    }
    out
}

/// Transitions grouped by what must match: task, object, reset, goal, fingertip.
pub type Groups = BTreeMap<(String, String, u32, u32, u8), Vec<Transition>>;

/// Groups the transitions of every episode of `dataset` whose task has a norm.
pub fn group_transitions(
    dataset: &Dataset,
    processed: &[ProcessedEpisode],
    norms: &BTreeMap<String, PoseNorm>,
    lambda: f64,
) -> Groups {
    let mut groups = Groups::new();
    for (e, (episode, p)) in dataset.episodes().iter().zip(processed).enumerate() {
        let meta = episode.meta();
        let Some(norm) = norms.get(&meta.task) else { continue };
        for t in transitions(e as u32, p, norm, lambda) {
            let key = (meta.task.clone(), meta.object.clone(), meta.reset_id, meta.goal_id, t.at.finger);
            groups.entry(key).or_default().push(t);
        }
    }
    groups
}

/// One pseudo-pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pair {
    /// The human latent's origin.
    pub human: WindowIndex,
    /// The robot latent's origin.
    pub robot: WindowIndex,
    /// Their similarity `S`.
    pub similarity: f64,
}

/// How many candidates survive each filter.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PairCounts {
    /// Human transitions that take part (object pose known, task paired).
    pub human_transitions: usize,
    /// Robot transitions that take part.
    pub robot_transitions: usize,
    /// Human transitions whose group has robot transitions.
    pub human_with_group: usize,
    /// Pairs among the `N` nearest with `S < delta`.
    pub within_delta: usize,
    /// Of those, pairs whose contact states agree: the pseudo-pairs.
    pub contact_consistent: usize,
}

/// The pseudo-pairs and the counts behind them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Pairs {
    /// The pairs, in human-transition order, nearest first.
    pub pairs: Vec<Pair>,
    /// Survivors of each filter.
    pub counts: PairCounts,
}

/// The 18 features a transition is searched by, in the order of the terms of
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

/// Rows of a run: the squared norms over `NORMED`, then the 18 features.
const NORM_ROWS: usize = NORMED.len();
const ROWS: usize = NORM_ROWS + 18;

/// Queries per parallel task (a multiple of AVX-512's block; with a smaller
/// block the last one of a task is partly empty).
const QUERIES_PER_TASK: usize = 64;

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

/// Runs of robot transitions a query's bound is first tightened on: the scan
/// visits every `STRIDE`-th run, then the next, and so on.
const STRIDE: usize = 8;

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

/// The robot transitions of one group laid out for the scan: runs of `lanes`
/// transitions (two SIMD vectors), each run holding `ROWS` rows of `lanes`
/// values in `f32`: their squared norms over `NORMED`, then their centred
/// features.
struct GroupIndex<'a> {
    robot: &'a [Transition],
    /// The robot features' mean, subtracted from both sides.
    centre: [f64; 18],
    /// Transitions per run.
    lanes: usize,
    /// `(runs, ROWS, lanes)`; padding lanes have infinite norms.
    runs: Vec<f32>,
    /// The largest centred robot feature norm.
    robot_radius: f64,
}

/// Transitions per run of the instruction set `pulp` dispatches to here.
struct RunWidth;

impl WithSimd for RunWidth {
    type Output = usize;

    #[inline(always)]
    fn with_simd<S: Simd>(self, _: S) -> usize {
        2 * S::F32_LANES
    }
}

impl<'a> GroupIndex<'a> {
    /// The index of `robot` (non-empty), laid out for the instruction set
    /// `pulp` dispatches to.
    fn new(robot: &'a [Transition]) -> Self {
        Self::with_lanes(robot, pulp::Arch::new().dispatch(RunWidth))
    }

    /// The index of `robot` in runs of `lanes` transitions.
    fn with_lanes(robot: &'a [Transition], lanes: usize) -> Self {
        let features: Vec<[f64; 18]> = robot.iter().map(features).collect();
        // Transitions with a non-finite feature have a non-finite `S` and are
        // never paired; they keep infinite norms here and never pass a screen.
        let finite = |f: &&[f64; 18]| f.iter().all(|v| v.is_finite());
        let mut centre = [0.0; 18];
        for f in features.iter().filter(finite) {
            centre.iter_mut().zip(f).for_each(|(c, v)| *c += v);
        }
        centre.iter_mut().for_each(|c| *c /= features.iter().filter(finite).count().max(1) as f64);
        let mut runs = vec![0.0; robot.len().div_ceil(lanes) * ROWS * lanes];
        for run in runs.chunks_exact_mut(ROWS * lanes) {
            run[..NORM_ROWS * lanes].fill(f32::INFINITY);
        }
        let mut robot_radius: f64 = 0.0;
        for (j, f) in features.iter().enumerate().filter(|(_, f)| finite(f)) {
            let run = &mut runs[j / lanes * ROWS * lanes..][..ROWS * lanes];
            let (norms, values, radius) = centred(f, &centre);
            for (row, v) in norms.into_iter().chain(values).enumerate() {
                run[row * lanes + j % lanes] = v;
            }
            robot_radius = robot_radius.max(radius);
        }
        Self { robot, centre, lanes, runs, robot_radius }
    }

    /// For each of `queries`, the `n` robot transitions nearest under `S` with
    /// `S < delta`, nearest first (ties by index).
    fn nearest(&self, queries: &[Transition], n: usize, delta: f64) -> Vec<Vec<(f64, usize)>> {
        pulp::Arch::new().dispatch(Scan { index: self, queries, n, delta })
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

    /// The limits for a bound `b`: on `D~`, on the terms' root sum, and the
    /// amounts taken off the first three terms' `D~_k` and off the last's
    /// before their roots.
    fn limits(&self, b: f64) -> [f32; 4] {
        let t = b + self.feature_slack;
        let euclidean = (t * t + self.product_slack) * (1.0 + 4.0 * U);
        let roots = t * (1.0 + 8.0 * U);
        let rest = 5.0 * self.product_slack + 4.0 * U * euclidean;
        let up = |x: f64| (x as f32).next_up();
        [up(euclidean), up(roots), up(self.product_slack), up(rest)]
    }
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
        _ => bytes.chunks_exact(4).enumerate().fold(0, |bits, (l, lane)| bits | u32::from(lane[0] != 0) << l),
    }
}

/// One group's scan over blocks of queries (see the module docs).
struct Scan<'a, 'b> {
    index: &'b GroupIndex<'a>,
    queries: &'b [Transition],
    n: usize,
    delta: f64,
}

/// A block of up to `block_len` queries as the scan holds them.
struct Block<'q> {
    queries: &'q [Transition],
    /// `-2 q` per query (exact in `f32` once `q` is).
    scaled: [[f32; 18]; QUERY_BLOCK],
    /// Squared norms per query, as in a run's first rows; unused slots have
    /// infinite norms and never pass.
    norms: [[f32; NORM_ROWS]; QUERY_BLOCK],
    screens: Vec<Screen>,
    /// `Screen::limits` of each query's bound so far.
    limits: Vec<[f32; 4]>,
    /// The `n` best so far per query, by `(S, index)`.
    best: Vec<Vec<(f64, usize)>>,
}

impl<'q> Block<'q> {
    fn new(queries: &'q [Transition], index: &GroupIndex, n: usize, delta: f64) -> Self {
        let mut scaled = [[0.0f32; 18]; QUERY_BLOCK];
        let mut norms = [[f32::INFINITY; NORM_ROWS]; QUERY_BLOCK];
        let mut screens = Vec::with_capacity(queries.len());
        for (i, q) in queries.iter().enumerate() {
            let (part_norms, values, radius) = centred(&features(q), &index.centre);
            scaled[i] = values.map(|v| -2.0 * v);
            norms[i] = part_norms;
            screens.push(Screen::new(radius, index.robot_radius));
        }
        let limits = screens.iter().map(|s| s.limits(delta)).collect();
        Self { queries, scaled, norms, screens, limits, best: vec![Vec::with_capacity(n + 1); queries.len()] }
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
        let [euclidean, roots, slack, slack_rest] = self.limits[i].map(|l| simd.splat_f32s(l));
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
            let j = r * index.lanes + v * S::F32_LANES + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if let Some(robot) = index.robot.get(j) {
                self.offer(i, j, similarity(&self.queries[i], robot), n, delta);
            }
        }
    }
}

impl WithSimd for Scan<'_, '_> {
    type Output = Vec<Vec<(f64, usize)>>;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output {
        let Self { index, queries, n, delta } = self;
        let lanes = index.lanes;
        debug_assert_eq!(lanes, 2 * S::F32_LANES, "the runs are laid out for this instruction set");
        let n_runs = index.runs.len() / (ROWS * lanes);
        let q = block_len::<S>();
        let mut blocks: Vec<Block> = queries.chunks(q).map(|block| Block::new(block, index, n, delta)).collect();
        // One stride class of runs (an eighth of the group's) at a time, for
        // every block of the task, so that it stays in cache across the blocks.
        for class in 0..STRIDE.min(n_runs) {
            for block in &mut blocks {
                for r in (class..n_runs).step_by(STRIDE) {
                    let run = &index.runs[r * ROWS * lanes..][..ROWS * lanes];
                    let acc = distances(simd, run, lanes, &block.scaled, &block.norms);
                    for (i, d) in acc.iter().take(block.queries.len()).enumerate() {
                        let euclidean = simd.splat_f32s(block.limits[i][0]);
                        let near = simd.or_m32s(
                            simd.less_than_or_equal_f32s(d[0], euclidean),
                            simd.less_than_or_equal_f32s(d[1], euclidean),
                        );
                        if lane_bits::<S>(near) != 0 {
                            for (v, &d) in d.iter().enumerate() {
                                block.refine(simd, index, run, (i, r, v), d, n, delta);
                            }
                        }
                    }
                }
            }
        }
        blocks.into_iter().flat_map(|b| b.best).collect()
    }
}

/// Pseudo-pairs between the human and robot transition groups.
pub fn pseudo_pairs(human: &Groups, robot: &Groups, cfg: &PairConfig) -> Result<Pairs> {
    cfg.validate()?;
    let mut out = Pairs::default();
    out.counts.human_transitions = human.values().map(Vec::len).sum();
    out.counts.robot_transitions = robot.values().map(Vec::len).sum();
    for (key, queries) in human {
        let Some(targets) = robot.get(key).filter(|t| !t.is_empty()) else { continue };
        out.counts.human_with_group += queries.len();
        let index = GroupIndex::new(targets);
        // On every core, in order.
        let found: Vec<Vec<(f64, usize)>> = queries
            .par_chunks(QUERIES_PER_TASK)
            .flat_map_iter(|block| index.nearest(block, cfg.n_nearest, cfg.delta))
            .collect();
        for (q, best) in queries.iter().zip(found) {
            for (s, j) in best {
                out.counts.within_delta += 1;
                if targets[j].contact == q.contact {
                    out.pairs.push(Pair { human: q.at, robot: targets[j].at, similarity: s });
                }
            }
        }
    }
    out.counts.contact_consistent = out.pairs.len();
    Ok(out)
}

/// One fingertip at one frame with its ground-truth contact force, newtons (the
/// oracle coupling's input).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSample {
    /// Where it is.
    pub at: WindowIndex,
    /// `(Fx, Fy, Fz)` in the fingertip's sensor frame.
    pub force: [f64; 3],
}

/// Below this force magnitude (newtons) a sample counts as force-free.
const NO_FORCE_N: f64 = 1e-6;

/// The oracle coupling, the ceiling pseudo-pairs are measured against (SPEC 3,
/// `oracle`): each human sample with the `n` robot samples of the same fingertip
/// whose ground-truth force vectors are nearest (Euclidean, a k-d tree per
/// fingertip). Force-free samples all tie, so a force-free human sample gets `n`
/// force-free robot samples of that fingertip drawn at random (seeded). A pair's
/// `similarity` is the force distance; every pair counts as within `delta` and
/// contact-consistent.
pub fn force_pairs(human: &[ForceSample], robot: &[ForceSample], n: usize, seed: u64) -> Result<Pairs> {
    use rand::{RngExt, SeedableRng};
    if n == 0 {
        return Err(DataError::Shape { field: "pairs.n_nearest".into(), reason: "must be at least 1".into() });
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut by_finger: BTreeMap<u8, Vec<&ForceSample>> = BTreeMap::new();
    for r in robot {
        by_finger.entry(r.at.finger).or_default().push(r);
    }
    let norm = |f: &[f64; 3]| f.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut out = Pairs::default();
    out.counts.human_transitions = human.len();
    out.counts.robot_transitions = robot.len();
    let mut trees = BTreeMap::new();
    for (&finger, samples) in &by_finger {
        let points: Vec<[f64; 3]> = samples.iter().map(|s| s.force).collect();
        let tree = ImmutableKdTree::<f64, 3>::new_from_slice(&points).map_err(|e| DataError::Shape {
            field: "pairs".into(),
            reason: format!("cannot build the k-d tree: {e:?}"),
        })?;
        let free: Vec<&ForceSample> = samples.iter().copied().filter(|s| norm(&s.force) < NO_FORCE_N).collect();
        trees.insert(finger, (tree, free));
    }
    for h in human {
        let (Some((tree, free)), Some(samples)) = (trees.get(&h.at.finger), by_finger.get(&h.at.finger)) else {
            continue;
        };
        out.counts.human_with_group += 1;
        if norm(&h.force) < NO_FORCE_N && !free.is_empty() {
            for _ in 0..n {
                let r = free[rng.random_range(0..free.len())];
                out.pairs.push(Pair { human: h.at, robot: r.at, similarity: norm(&r.force) });
            }
            continue;
        }
        let Some(k) = NonZero::new(n.min(samples.len())) else { continue };
        for found in tree.query(&h.force).nearest_n::<SquaredEuclidean<f64>>(k).execute() {
            let r = samples[found.item as usize];
            out.pairs.push(Pair { human: h.at, robot: r.at, similarity: found.distance.sqrt() });
        }
    }
    out.counts.within_delta = out.pairs.len();
    out.counts.contact_consistent = out.pairs.len();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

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
        }
    }

    #[test]
    fn search_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Spread 0: every transition at one pose (a fingertip held still), so only
        // the motion terms rank them. Offset: poses far from the origin, where
        // f32 keeps fewer digits of their differences.
        for (spread, offset) in [(0.0, 0.0), (0.3, 0.0), (1.0, 0.0), (3.0, 0.0), (0.3, 1e3)] {
            let mut robot: Vec<Transition> = (0..4000).map(|i| random(&mut rng, i, spread)).collect();
            // Exact duplicates, held still with no motion: ties at every rank.
            let still = Transition { motion: [0.0; 9], ..robot[0] };
            robot.extend((0..8).map(|i| Transition { at: WindowIndex { frame: 4000 + i, ..still.at }, ..still }));
            // A transition with a non-finite feature is never paired.
            robot.push(Transition { pose: [f64::NAN; 9], ..robot[1] });
            let mut human: Vec<Transition> = (0..100).map(|i| random(&mut rng, i, spread)).collect();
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
            assert_eq!(got.counts.within_delta, within, "spread {spread}, offset {offset}");
            assert_eq!(got.pairs, want, "spread {spread}, offset {offset}");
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
    fn oracle_pairs_match_force_on_the_same_fingertip() {
        let at = |frame: u32, finger: u8| WindowIndex { episode: 0, frame, finger };
        let sample = |frame, finger, force| ForceSample { at: at(frame, finger), force };
        let robot = [
            sample(0, 0, [0.0, 0.0, 0.0]),
            sample(1, 0, [0.0, 0.0, -1.0]),
            sample(2, 0, [0.0, 0.0, -2.0]),
            sample(3, 1, [0.0, 0.0, -1.1]),
            sample(4, 0, [0.0, 0.0, 0.0]),
        ];
        let human = [sample(0, 0, [0.1, 0.0, -1.2]), sample(1, 0, [0.0; 3]), sample(2, 2, [0.0, 0.0, -1.0])];
        let pairs = force_pairs(&human, &robot, 1, 0).unwrap();
        // Nearest force on fingertip 0 (not the closer one on fingertip 1); a
        // force-free sample gets a force-free one; fingertip 2 has no robot samples.
        let got: Vec<(u32, u32)> = pairs.pairs.iter().map(|p| (p.human.frame, p.robot.frame)).collect();
        assert_eq!(got[0], (0, 1));
        assert!(got[1] == (1, 0) || got[1] == (1, 4), "{got:?}");
        assert_eq!(got.len(), 2);
        assert_eq!(pairs.counts.human_with_group, 2);
        assert!((pairs.pairs[0].similarity - (0.01f64 + 0.04).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn similarity_is_the_sum_of_four_norms() {
        let a = Transition {
            at: WindowIndex { episode: 0, frame: 0, finger: 0 },
            pose: [0.0; 9],
            motion: [0.0; 9],
            contact: false,
        };
        let mut b = a;
        b.pose[0] = 3.0;
        b.pose[1] = 4.0; // |dp| = 5
        b.pose[8] = 2.0; // |do| = 2
        b.motion[2] = 1.0; // motion p
        b.motion[3] = -1.0; // motion o
        assert!((similarity(&a, &b) - 9.0).abs() < 1e-12);
    }
}
