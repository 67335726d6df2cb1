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
//! Search: a k-d tree (kiddo) over all 18 features `f = (p, o, lambda dp, lambda
//! do)` of every robot transition finds candidates by Euclidean distance, and
//! candidates are re-ranked exactly by `S`. Because `S >= |f^h - f^r|` (a sum of
//! the norms of four blocks is at least the norm of their concatenation), a robot
//! transition with `S <= b` lies within Euclidean distance `b` of the query. So
//! the search takes the `N` Euclidean-nearest transitions; if all `N` have
//! `S < delta`, the `N`-th best of them is such a bound `b` (else `b = delta`),
//! and it re-ranks every transition within distance `b`: none outside can beat
//! them, so it never misses a true neighbour. (Over the 9-D pose alone the bound
//! is much looser: where a fingertip is held still, thousands of transitions
//! share its pose and differ only in motion.)
//!
//! kiddo splits the tree's levels on the axes in turn, and a group's tree has
//! about `log2(n / 32)` levels, fewer than 18, so only the first axes are ever
//! split. Each group's tree therefore takes the axes in order of their spread
//! over that group's robot transitions (`SplitOrder`): where the motion
//! directions are noise (a fingertip or the object held still) they vary most
//! and are split first. A permutation of the axes leaves every Euclidean
//! distance, and so the argument above, unchanged.

use std::collections::BTreeMap;
use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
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

/// The 18 features a transition is searched by: `(p, o, lambda dp, lambda do)`.
fn features(t: &Transition) -> [f64; 18] {
    let mut f = [0.0; 18];
    f[..9].copy_from_slice(&t.pose);
    f[9..].copy_from_slice(&t.motion);
    f
}

/// The feature axes of one group in order of decreasing variance: the order in
/// which its k-d tree splits them (see the module docs).
struct SplitOrder([usize; 18]);

impl SplitOrder {
    /// The order for the features `points` (`(n, 18)`, `n >= 1`).
    fn of(points: &[[f64; 18]]) -> Self {
        let n = points.len() as f64;
        let variance = |a: usize| {
            let mean = points.iter().map(|p| p[a]).sum::<f64>() / n;
            points.iter().map(|p| (p[a] - mean).powi(2)).sum::<f64>() / n
        };
        let spread: [f64; 18] = std::array::from_fn(variance);
        let mut order: [usize; 18] = std::array::from_fn(|a| a);
        // Stable, so equal spreads keep their axis order.
        order.sort_by(|&a, &b| spread[b].total_cmp(&spread[a]));
        Self(order)
    }

    /// `f` with its axes in this order.
    fn apply(&self, f: &[f64; 18]) -> [f64; 18] {
        self.0.map(|a| f[a])
    }
}

/// The robot transitions of one group with their k-d tree, whose axes are in
/// the group's `SplitOrder`.
struct GroupIndex<'a> {
    robot: &'a [Transition],
    order: SplitOrder,
    tree: ImmutableKdTree<f64, 18>,
}

impl<'a> GroupIndex<'a> {
    /// The index of `robot` (non-empty).
    fn new(robot: &'a [Transition]) -> Result<Self> {
        let mut points: Vec<[f64; 18]> = robot.iter().map(features).collect();
        let order = SplitOrder::of(&points);
        points.iter_mut().for_each(|f| *f = order.apply(f));
        let tree = ImmutableKdTree::new_from_slice(&points).map_err(|e| DataError::Shape {
            field: "pairs".into(),
            reason: format!("cannot build the k-d tree: {e:?}"),
        })?;
        Ok(Self { robot, order, tree })
    }

    /// The `n` robot transitions nearest to `query` under `S` with `S < delta`,
    /// nearest first (see the module docs for why the search is exact).
    fn nearest(&self, query: &Transition, n: usize, delta: f64) -> Vec<(f64, usize)> {
        let Some(k) = NonZero::new(n.min(self.robot.len())) else { return Vec::new() };
        let f = self.order.apply(&features(query));
        let ranked = |items: &mut dyn Iterator<Item = usize>| {
            let mut best: Vec<(f64, usize)> =
                items.map(|j| (similarity(query, &self.robot[j]), j)).filter(|(s, _)| *s < delta).collect();
            best.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            best.truncate(n);
            best
        };
        let seed = self.tree.query(&f).nearest_n::<SquaredEuclidean<f64>>(k).execute();
        let seed = ranked(&mut seed.iter().map(|r| r.item as usize));
        let bound = if seed.len() == n { seed[n - 1].0 } else { delta };
        // A hair wider than `bound` so that rounding cannot drop a tie at `S = bound`.
        let radius = bound * bound * (1.0 + 1e-9) + 1e-12;
        let within = self.tree.query(&f).within::<SquaredEuclidean<f64>>(radius).unsorted().execute();
        ranked(&mut within.iter().map(|r| r.item as usize))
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
        let index = GroupIndex::new(targets)?;
        // On every core, in order (rayon's work stealing spreads the slow queries
        // of held-still fingertips).
        let found: Vec<Vec<(f64, usize)>> =
            queries.par_iter().map(|q| index.nearest(q, cfg.n_nearest, cfg.delta)).collect();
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
        // the motion terms rank them.
        for spread in [0.0, 0.3, 1.0, 3.0] {
            let mut robot: Vec<Transition> = (0..400).map(|i| random(&mut rng, i, spread)).collect();
            // Exact duplicates, held still with no motion: ties at every rank.
            let still = Transition { motion: [0.0; 9], ..robot[0] };
            robot.extend((0..8).map(|i| Transition { at: WindowIndex { frame: 400 + i, ..still.at }, ..still }));
            let mut human: Vec<Transition> = (0..100).map(|i| random(&mut rng, i, spread)).collect();
            human.push(Transition { contact: true, ..still });
            human.push(Transition { contact: false, ..still });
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
            assert_eq!(got.counts.within_delta, within, "spread {spread}");
            assert_eq!(got.pairs, want, "spread {spread}");
        }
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
