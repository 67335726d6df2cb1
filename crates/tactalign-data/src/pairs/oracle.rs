//! The oracle coupling by ground-truth force: not the method, the ceiling it is
//! measured against.

use std::collections::BTreeMap;
use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::error::{DataError, Result};
use crate::pairs::{Pair, Pairs};
use crate::preprocess::WindowIndex;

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
    use super::*;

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
}
