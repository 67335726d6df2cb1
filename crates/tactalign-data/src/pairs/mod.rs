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
//! at frame `i` at least the sensor's threshold).
//!
//! **Contact levels (optional, not the paper's rule).** The contact filter is
//! binary, so a light touch can pair with a firm one. With
//! [`PairConfig::level_tolerance`] set, a pair in contact is also dropped when the
//! two sides' contact levels differ by more than the tolerance. A transition's
//! level is the rank of its tactile norm among the contact transitions of its own
//! side, task and fingertip, in `[0, 1]`. Ranks need no common unit between a
//! glove and a skin and are unchanged by any monotone sensor response; they assume
//! that both sides' demonstrations of a task press as hard as each other in
//! distribution. A transition takes part where the
//! object pose and the fingertip position are known at both of its frames. A pair
//! joins the latents of `(episode, frame i, fingertip k)` on each side.
//!
//! - `pairs::search`: the exact search of the `N` nearest under `S` (its module docs
//!   say why it cannot miss a neighbour);
//! - `pairs::oracle`: the oracle coupling by ground-truth force ([`force_pairs`]), the
//!   ceiling.

mod oracle;
mod search;

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
pub use crate::pairs::oracle::{ForceSample, force_pairs};
use crate::pairs::search::GroupIndex;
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
    /// The largest difference of contact level, in rank units `[0, 1]`, kept
    /// between the two sides of a pair in contact; `None` keeps every pair whose
    /// contact states agree (the paper's rule, the default).
    #[serde(default)]
    pub level_tolerance: Option<f64>,
}

impl Default for PairConfig {
    fn default() -> Self {
        Self { lambda: 1.0, n_nearest: 3, delta: 2.0, level_tolerance: None }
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
        if self.level_tolerance.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
            return bad("pairs.level_tolerance", "must be finite and >= 0");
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
    /// Contact level at frame `i`: the fingertip's tactile norm from
    /// [`transitions`], its rank in `[0, 1]` among its side's contact transitions
    /// of the same task and fingertip after [`group_transitions`] (0 out of
    /// contact).
    pub level: f64,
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
/// `norm`: one per fingertip and frame `i` whose object pose and fingertip
/// position are known at `i` and `i + 1` (a pose tracker loses the object on some
/// frames; those transitions cannot be formed and are left out).
pub fn transitions(episode: u32, processed: &ProcessedEpisode, norm: &PoseNorm, lambda: f64) -> Vec<Transition> {
    let (tips, object) = norm.apply(processed);
    let known = |row: &[f32]| row.iter().all(|v| v.is_finite());
    // Known in the recording: a skipped part normalises to zero whatever it was.
    let object_known: Vec<bool> = processed.object_pose.rows().map(known).collect();
    let fingers = tips.width() / 3;
    let mut out = Vec::with_capacity(processed.len().saturating_sub(1) * fingers);
    for i in 0..processed.len().saturating_sub(1) {
        let (Some(t0), Some(t1), Some(o0), Some(o1)) = (tips.row(i), tips.row(i + 1), object.row(i), object.row(i + 1))
        else {
            continue;
        };
        if !(object_known[i] && object_known[i + 1]) {
            continue;
        }
        let d_obj = direction([0, 1, 2, 3, 4, 5].map(|a| f64::from(o1[a] - o0[a])));
        for k in 0..fingers {
            let p0 = &t0[3 * k..3 * k + 3];
            let p1 = &t1[3 * k..3 * k + 3];
            let raw = |row: Option<&[f32]>| row.is_some_and(|r| known(&r[3 * k..3 * k + 3]));
            if !(raw(processed.fingertip_pos.row(i)) && raw(processed.fingertip_pos.row(i + 1))) {
                continue;
            }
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
                level: processed.tactile_norm.row(i).map_or(0.0, |r| f64::from(r[k])),
            });
        }
    }
    out
}

/// Transitions grouped by what must match: task, object, reset, goal, fingertip.
pub type Groups = BTreeMap<(String, String, u32, u32, u8), Vec<Transition>>;

/// Groups the transitions of every episode of `dataset` whose task has a norm,
/// with their contact levels ranked ([`rank_levels`]), and counts the
/// transitions of those episodes that could not be formed (object pose or
/// fingertip position unknown at either frame).
pub fn group_transitions(
    dataset: &Dataset,
    processed: &[ProcessedEpisode],
    norms: &BTreeMap<String, PoseNorm>,
    lambda: f64,
) -> (Groups, usize) {
    let (mut groups, mut unknown) = (Groups::new(), 0);
    for (e, (episode, p)) in dataset.episodes().iter().zip(processed).enumerate() {
        let meta = episode.meta();
        let Some(norm) = norms.get(&meta.task) else { continue };
        let formed = transitions(e as u32, p, norm, lambda);
        unknown += p.len().saturating_sub(1) * (p.fingertip_pos.width() / 3) - formed.len();
        for t in formed {
            let key = (meta.task.clone(), meta.object.clone(), meta.reset_id, meta.goal_id, t.at.finger);
            groups.entry(key).or_default().push(t);
        }
    }
    rank_levels(&mut groups);
    (groups, unknown)
}

/// Replaces each contact transition's tactile norm by its rank among the contact
/// transitions of the same task and fingertip (over objects, resets and goals):
/// its rank from 0 divided by their count less one, ties at their mean rank, so
/// the lightest touch is 0 and the firmest 1. Transitions out of contact get 0.
pub fn rank_levels(groups: &mut Groups) {
    let mut norms: BTreeMap<(String, u8), Vec<f64>> = BTreeMap::new();
    for ((task, _, _, _, finger), list) in groups.iter() {
        let entry = norms.entry((task.clone(), *finger)).or_default();
        entry.extend(list.iter().filter(|t| t.contact).map(|t| t.level));
    }
    norms.values_mut().for_each(|v| v.sort_by(f64::total_cmp));
    for ((task, _, _, _, finger), list) in groups.iter_mut() {
        let sorted = &norms[&(task.clone(), *finger)];
        let last = sorted.len().saturating_sub(1).max(1) as f64;
        for t in list {
            t.level = if t.contact {
                let below = sorted.partition_point(|v| *v < t.level);
                let upto = sorted.partition_point(|v| *v <= t.level);
                (below + upto.saturating_sub(1)) as f64 / 2.0 / last
            } else {
                0.0
            };
        }
    }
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
    /// Human transitions of paired tasks left out because the object pose or the
    /// fingertip position is unknown at either frame.
    #[serde(default)]
    pub human_unknown_pose: usize,
    /// The same on the robot side.
    #[serde(default)]
    pub robot_unknown_pose: usize,
    /// Human transitions that take part (object pose known, task paired).
    pub human_transitions: usize,
    /// Robot transitions that take part.
    pub robot_transitions: usize,
    /// Human transitions whose group has robot transitions.
    pub human_with_group: usize,
    /// Pairs among the `N` nearest with `S < delta`.
    pub within_delta: usize,
    /// Of those, pairs whose contact states agree: the pseudo-pairs, less
    /// `level_rejected`.
    pub contact_consistent: usize,
    /// Of those, pairs in contact dropped because their contact levels differ by
    /// more than [`PairConfig::level_tolerance`] (0 without one).
    #[serde(default)]
    pub level_rejected: usize,
}

impl PairCounts {
    /// Why no pair survived, naming the first filter that removed everything;
    /// `None` while pairs remain.
    pub fn why_empty(&self) -> Option<String> {
        let side = |name: &str, unknown: usize| match unknown {
            0 => format!("the {name} recording has no transition of a task both recordings hold"),
            n => format!(
                "the {name} recording has no transition with a known object pose and fingertip position at both \
                 frames ({n} left out for an unknown pose)"
            ),
        };
        Some(match self {
            c if c.contact_consistent > c.level_rejected => return None,
            c if c.human_transitions == 0 => side("human", c.human_unknown_pose),
            c if c.robot_transitions == 0 => side("robot", c.robot_unknown_pose),
            c if c.human_with_group == 0 => "no human transition has robot transitions of the same task, object, \
                                             reset, goal and fingertip"
                .into(),
            c if c.within_delta == 0 => "no robot transition lies within S < delta of a human one".into(),
            c if c.contact_consistent == 0 => "no pair within delta agrees in contact state".into(),
            _ => "no pair agrees in contact level within the tolerance".into(),
        })
    }
}

/// The pseudo-pairs and the counts behind them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Pairs {
    /// The pairs, in human-transition order, nearest first.
    pub pairs: Vec<Pair>,
    /// Survivors of each filter.
    pub counts: PairCounts,
    /// Pose parts left out of `S` because the robot's values do not vary, as
    /// `task: field` ([`PoseNorm::skipped`]).
    #[serde(default)]
    pub skipped_terms: Vec<String>,
}

/// Pseudo-pairs between the human and robot transition groups.
pub fn pseudo_pairs(human: &Groups, robot: &Groups, cfg: &PairConfig) -> Result<Pairs> {
    cfg.validate()?;
    let mut out = Pairs::default();
    out.counts.human_transitions = human.values().map(Vec::len).sum();
    out.counts.robot_transitions = robot.values().map(Vec::len).sum();
    let paired: Vec<(&Vec<Transition>, &Vec<Transition>)> =
        human.iter().filter_map(|(key, queries)| Some((queries, robot.get(key).filter(|t| !t.is_empty())?))).collect();
    // Every group at once, on every core, so that no core waits at the end of
    // a group.
    let found: Vec<Vec<Vec<(f64, usize)>>> = paired
        .par_iter()
        .map(|(queries, targets)| GroupIndex::new(targets).nearest(queries, cfg.n_nearest, cfg.delta))
        .collect();
    for ((queries, targets), found) in paired.into_iter().zip(found) {
        out.counts.human_with_group += queries.len();
        for (q, best) in queries.iter().zip(found) {
            for (s, j) in best {
                out.counts.within_delta += 1;
                let r = &targets[j];
                if r.contact != q.contact {
                    continue;
                }
                out.counts.contact_consistent += 1;
                if q.contact && cfg.level_tolerance.is_some_and(|tol| (q.level - r.level).abs() > tol) {
                    out.counts.level_rejected += 1;
                    continue;
                }
                out.pairs.push(Pair { human: q.at, robot: r.at, similarity: s });
            }
        }
    }
    Ok(out)
}

/// One fingertip at one frame with its ground-truth contact force, newtons (the
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_result_names_the_filter_that_removed_everything() {
        let full = PairCounts {
            human_unknown_pose: 0,
            robot_unknown_pose: 0,
            human_transitions: 10,
            robot_transitions: 10,
            human_with_group: 10,
            within_delta: 5,
            contact_consistent: 4,
            level_rejected: 0,
        };
        assert_eq!(full.why_empty(), None);
        // Each filter in turn removes everything, and every later count is zero.
        let none = PairCounts { within_delta: 0, contact_consistent: 0, ..full };
        let cases = [
            (
                PairCounts { human_transitions: 0, human_unknown_pose: 7, human_with_group: 0, ..none },
                "human recording has no transition with a known",
            ),
            (
                PairCounts { robot_transitions: 0, human_with_group: 0, ..none },
                "robot recording has no transition of a task",
            ),
            (PairCounts { human_with_group: 0, ..none }, "same task, object"),
            (none, "within S < delta"),
            (PairCounts { contact_consistent: 0, ..full }, "contact state"),
            (PairCounts { level_rejected: 4, ..full }, "contact level"),
        ];
        for (counts, says) in cases {
            let why = counts.why_empty().unwrap();
            assert!(why.contains(says), "{why}");
        }
    }

    #[test]
    fn contact_levels_are_ranks_per_side_and_the_tolerance_drops_mismatched_touches() {
        let at = |frame: u32| WindowIndex { episode: 0, frame, finger: 0 };
        let t = |frame: u32, contact: bool, level: f64| Transition {
            at: at(frame),
            pose: [0.0; 9],
            motion: [0.0; 9],
            contact,
            level,
        };
        let key = |object: &str| ("t".to_string(), object.to_string(), 0, 0, 0u8);
        // Two objects of one task share a ranking; a tie takes its mean rank.
        let mut robot = Groups::from([
            (key("a"), vec![t(0, true, 10.0), t(1, true, 30.0), t(2, false, 99.0)]),
            (key("b"), vec![t(3, true, 20.0), t(4, true, 20.0), t(5, true, 40.0)]),
        ]);
        rank_levels(&mut robot);
        let levels: Vec<f64> = robot.values().flatten().map(|t| t.level).collect();
        assert_eq!(levels, [0.0, 0.75, 0.0, 0.375, 0.375, 1.0]);

        // A glove touch in another unit: only its rank on its own side counts.
        let mut human = Groups::from([(key("a"), vec![t(0, true, 0.1), t(1, true, 0.9)])]);
        rank_levels(&mut human);
        let cfg = PairConfig { n_nearest: 3, level_tolerance: Some(0.3), ..PairConfig::default() };
        let got = pseudo_pairs(&human, &robot, &cfg).unwrap();
        // Light glove touch (0) keeps the light robot touch (0); firm (1) keeps 0.75.
        let pairs: Vec<(u32, u32)> = got.pairs.iter().map(|p| (p.human.frame, p.robot.frame)).collect();
        assert_eq!(pairs, [(0, 0), (1, 1)]);
        assert_eq!((got.counts.contact_consistent, got.counts.level_rejected), (4, 2));
        let off = pseudo_pairs(&human, &robot, &PairConfig { n_nearest: 3, ..PairConfig::default() }).unwrap();
        assert_eq!((off.pairs.len(), off.counts.level_rejected), (4, 0));
    }

    #[test]
    fn similarity_is_the_sum_of_four_norms() {
        let a = Transition {
            at: WindowIndex { episode: 0, frame: 0, finger: 0 },
            pose: [0.0; 9],
            motion: [0.0; 9],
            contact: false,
            level: 0.0,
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
