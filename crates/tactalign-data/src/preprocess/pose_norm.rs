//! Per-task pose normalisation for pseudo-pairing (paper App. "Pose Normalization",
//! SPEC 1.4).
//!
//! For each task, the robot's alignment demonstrations give a mean and a single
//! scale, the largest per-axis standard deviation (population, ddof = 0), computed
//! separately for fingertip positions (all fingertips pooled), object positions and
//! object rotation vectors. The same statistics normalise both embodiments:
//! `p~ = (p - mean) / max_axis_std`.
//!
//! A part that never moves in the robot's demonstrations (an object that is pushed
//! but never turns: a plug into a socket) carries nothing about the transition, and
//! dividing by its zero spread is undefined: such a part is *skipped*, normalised
//! to zero on both sides, so that it drops out of the similarity `S`, and
//! [`PoseNorm::skipped`] names it for the stage's output.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::preprocess::ProcessedEpisode;
use crate::recording::FrameArray;

/// The spread below which a part counts as not varying (its units: metres or
/// radians).
pub const MIN_SCALE: f64 = 1e-9;

/// Mean and scale of a set of 3-D points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisNorm {
    /// Per-axis mean.
    pub mean: [f32; 3],
    /// Largest per-axis standard deviation; zero for a part that does not vary in
    /// the robot data, which is then skipped.
    pub scale: f32,
}

impl AxisNorm {
    /// Normalises one point; a skipped part normalises to zero, finite or not.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        if self.is_skipped() {
            return [0.0; 3];
        }
        [0, 1, 2].map(|i| (p[i] - self.mean[i]) / self.scale)
    }

    /// Whether the robot values did not vary, so the part takes no part in `S`.
    pub fn is_skipped(&self) -> bool {
        self.scale == 0.0
    }
}

/// Accumulates points in f64 for [`AxisNorm`].
#[derive(Debug, Clone, Default)]
struct Moments {
    n: u64,
    sum: [f64; 3],
    sum_sq: [f64; 3],
}

impl Moments {
    fn push(&mut self, p: &[f32]) {
        if p.len() < 3 || p.iter().take(3).any(|v| !v.is_finite()) {
            return;
        }
        self.n += 1;
        for (i, &v) in p.iter().take(3).enumerate() {
            let v = f64::from(v);
            self.sum[i] += v;
            self.sum_sq[i] += v * v;
        }
    }

    fn finish(&self, field: &str) -> Result<AxisNorm> {
        if self.n == 0 {
            return Err(DataError::Shape {
                field: field.into(),
                reason: "no robot frame of this task has a known object pose and finite values to normalise by".into(),
            });
        }
        let n = self.n as f64;
        let mean = self.sum.map(|s| s / n);
        let std = [0, 1, 2].map(|i| (self.sum_sq[i] / n - mean[i] * mean[i]).max(0.0).sqrt());
        let scale = std.into_iter().fold(0.0, f64::max);
        let scale = if scale < MIN_SCALE { 0.0 } else { scale as f32 };
        Ok(AxisNorm { mean: mean.map(|m| m as f32), scale })
    }
}

/// The three normalisations of one task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseNorm {
    /// Fingertip positions, all fingertips pooled.
    pub fingertip_pos: AxisNorm,
    /// Object position (`object_pose[0..3]`).
    pub object_pos: AxisNorm,
    /// Object rotation vector (`object_pose[3..6]`).
    pub object_rot: AxisNorm,
}

impl PoseNorm {
    /// Fits the statistics on robot episodes of one task, on the frames whose
    /// object pose is known (only those take part in pairing); a fingertip
    /// position that is not finite is left out too.
    pub fn fit<'a>(robot: impl IntoIterator<Item = &'a ProcessedEpisode>) -> Result<Self> {
        let (mut tip, mut pos, mut rot) = (Moments::default(), Moments::default(), Moments::default());
        for ep in robot {
            for (tips, pose) in ep.fingertip_pos.rows().zip(ep.object_pose.rows()) {
                if pose.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                tips.chunks_exact(3).for_each(|p| tip.push(p));
                pos.push(&pose[0..3]);
                rot.push(&pose[3..6]);
            }
        }
        Ok(Self {
            fingertip_pos: tip.finish("fingertip_pos")?,
            object_pos: pos.finish("object_pose.position")?,
            object_rot: rot.finish("object_pose.rotation")?,
        })
    }
}

impl PoseNorm {
    /// The parts skipped because the robot's values do not vary, by field name.
    pub fn skipped(&self) -> Vec<&'static str> {
        let parts = [
            ("fingertip_pos", &self.fingertip_pos),
            ("object_pose.position", &self.object_pos),
            ("object_pose.rotation", &self.object_rot),
        ];
        parts.into_iter().filter(|(_, n)| n.is_skipped()).map(|(name, _)| name).collect()
    }

    /// Normalised fingertip positions `(T, K * 3)` and object poses `(T, 6)` of one
    /// episode of either embodiment (NaN stays NaN).
    pub fn apply(&self, episode: &ProcessedEpisode) -> (FrameArray, FrameArray) {
        let mut tips = episode.fingertip_pos.clone();
        for p in tips.as_mut_slice().chunks_exact_mut(3) {
            p.copy_from_slice(&self.fingertip_pos.apply([p[0], p[1], p[2]]));
        }
        let mut object = episode.object_pose.clone();
        for row in object.as_mut_slice().chunks_exact_mut(6) {
            let pos = self.object_pos.apply([row[0], row[1], row[2]]);
            let rot = self.object_rot.apply([row[3], row[4], row[5]]);
            row[..3].copy_from_slice(&pos);
            row[3..].copy_from_slice(&rot);
        }
        (tips, object)
    }
}

/// Pose normalisation per task name, sorted by task.
pub type TaskPoseNorms = BTreeMap<String, PoseNorm>;

/// Fits one [`PoseNorm`] per task on robot episodes given as `(task, episode)`.
pub fn fit_task_norms<'a>(robot: impl IntoIterator<Item = (&'a str, &'a ProcessedEpisode)>) -> Result<TaskPoseNorms> {
    let mut by_task: BTreeMap<&str, Vec<&ProcessedEpisode>> = BTreeMap::new();
    for (task, episode) in robot {
        by_task.entry(task).or_default().push(episode);
    }
    by_task
        .into_iter()
        .map(|(task, episodes)| {
            PoseNorm::fit(episodes).map(|n| (task.to_string(), n)).map_err(|err| match err {
                DataError::Shape { field, reason } => DataError::Shape { field: format!("{task}: {field}"), reason },
                other => other,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(tips: Vec<f32>, object: Vec<f32>) -> ProcessedEpisode {
        let t = object.len() / 6;
        ProcessedEpisode {
            tactile: FrameArray::new(3, vec![0.0; 3 * t]).unwrap(),
            tactile_norm: FrameArray::new(1, vec![0.0; t]).unwrap(),
            contact: vec![false; t],
            fingertip_pos: FrameArray::new(tips.len() / t, tips).unwrap(),
            wrist_pose: FrameArray::new(6, vec![0.0; 6 * t]).unwrap(),
            object_pose: FrameArray::new(6, object).unwrap(),
        }
    }

    #[test]
    fn scale_is_the_largest_axis_std() {
        // Two frames, one fingertip: x in {0, 2} (std 1), y in {0, 6} (std 3), z = 5.
        let ep = episode(
            vec![0.0, 0.0, 5.0, 2.0, 6.0, 5.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        );
        let norm = PoseNorm::fit([&ep]).unwrap();
        assert_eq!(norm.fingertip_pos.mean, [1.0, 3.0, 5.0]);
        assert!((norm.fingertip_pos.scale - 3.0).abs() < 1e-6);
        assert_eq!(norm.fingertip_pos.apply([4.0, 3.0, 5.0]), [1.0, 0.0, 0.0]);
        assert!((norm.object_pos.scale - 2.0).abs() < 1e-6);
        assert!((norm.object_rot.scale - 0.5).abs() < 1e-6);
    }

    #[test]
    fn episodes_with_unknown_object_pose_are_skipped() {
        let known = episode(
            vec![0.0, 0.0, 0.0, 2.0, 2.0, 2.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0],
        );
        let unknown = episode(vec![100.0; 6], vec![f32::NAN; 12]);
        let norm = PoseNorm::fit([&known, &unknown]).unwrap();
        assert_eq!(norm.fingertip_pos.mean, [1.0, 1.0, 1.0]);
    }

    #[test]
    fn norms_are_per_task_and_apply_to_any_episode() {
        let a = episode(
            vec![0.0, 0.0, 0.0, 2.0, 2.0, 2.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0],
        );
        let b = episode(
            vec![10.0, 0.0, 0.0, 14.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0],
        );
        let norms = fit_task_norms([("pivoting", &a), ("insertion", &b)]).unwrap();
        assert_eq!(norms.keys().collect::<Vec<_>>(), ["insertion", "pivoting"]);
        let (tips, object) = norms["insertion"].apply(&a);
        // Insertion: mean (12, 0, 0), scale 2.
        assert_eq!(tips.row(0).unwrap(), &[-6.0, 0.0, 0.0]);
        assert_eq!(object.row(1).unwrap(), &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
    }

    /// Two frames of one fingertip and the object, every part moving.
    fn moving() -> (Vec<f32>, Vec<f32>) {
        (vec![0.0, 0.0, 0.0, 2.0, 2.0, 2.0], vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0])
    }

    /// `(tips, object)` with part `part` (0 fingertips, 1 object position, 2 object
    /// rotation) held at a constant.
    fn with_constant(part: usize) -> (Vec<f32>, Vec<f32>) {
        let (mut tips, mut object) = moving();
        match part {
            0 => tips.iter_mut().for_each(|v| *v = 0.5),
            _ => object.chunks_exact_mut(3).skip(part - 1).step_by(2).flatten().for_each(|v| *v = 0.5),
        }
        (tips, object)
    }

    #[test]
    fn a_part_constant_on_the_robot_side_is_skipped() {
        let names = ["fingertip_pos", "object_pose.position", "object_pose.rotation"];
        for (part, name) in names.iter().enumerate() {
            let (tips, object) = with_constant(part);
            let norm = PoseNorm::fit([&episode(tips, object)]).unwrap();
            assert_eq!(norm.skipped(), [*name]);
            // Both sides normalise that part to zero, the others as before.
            let (tips, object) = moving();
            let (t, o) = norm.apply(&episode(tips, object));
            let values: Vec<f32> = t.as_slice().iter().chain(o.as_slice()).copied().collect();
            assert!(values.iter().all(|v| v.is_finite()), "{name}: {values:?}");
            let skipped = |row: &[f32], at: usize| row[at..at + 3].iter().all(|&v| v == 0.0);
            assert!(match part {
                0 => t.rows().all(|r| skipped(r, 0)),
                _ => o.rows().all(|r| skipped(r, 3 * (part - 1))),
            });
            assert!(o.row(1).unwrap().iter().chain(t.row(1).unwrap()).any(|&v| v != 0.0), "{name}");
        }
    }

    #[test]
    fn a_part_constant_on_the_glove_side_normalises_to_a_constant() {
        let (tips, object) = moving();
        let norm = PoseNorm::fit([&episode(tips, object)]).unwrap();
        assert!(norm.skipped().is_empty());
        for part in 0..3 {
            let (tips, object) = with_constant(part);
            let (t, o) = norm.apply(&episode(tips, object));
            assert!(t.as_slice().iter().chain(o.as_slice()).all(|v| v.is_finite()), "part {part}");
            let rows: Vec<&[f32]> = if part == 0 { t.rows().collect() } else { o.rows().collect() };
            let at = if part == 0 { 0 } else { 3 * (part - 1) };
            assert_eq!(rows[0][at..at + 3], rows[1][at..at + 3], "part {part}");
        }
    }

    #[test]
    fn similarity_is_defined_with_any_part_constant_on_either_side() {
        for part in 0..3 {
            for robot_constant in [true, false] {
                let (constant, moving) = (with_constant(part), moving());
                let (robot, human) = if robot_constant { (constant, moving) } else { (moving, constant) };
                let (robot, human) = (episode(robot.0, robot.1), episode(human.0, human.1));
                let norm = PoseNorm::fit([&robot]).unwrap();
                let [r, h] = [&robot, &human].map(|e| crate::pairs::transitions(0, e, &norm, 1.0));
                assert!(!r.is_empty() && !h.is_empty());
                for (a, b) in h.iter().flat_map(|a| r.iter().map(move |b| (a, b))) {
                    let s = crate::pairs::similarity(a, b);
                    assert!(s.is_finite(), "part {part}, robot constant {robot_constant}: S = {s}");
                }
            }
        }
    }

    #[test]
    fn frames_without_a_pose_are_left_out_and_the_rest_kept() {
        // Four frames, one fingertip; the tracker lost the object on frame 1.
        let tips = vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 4.0, 4.0, 4.0];
        let mut object: Vec<f32> = (0..24).map(|i| (i / 6) as f32).collect();
        object[6..12].fill(f32::NAN);
        let ep = episode(tips, object);
        let norm = PoseNorm::fit([&ep]).unwrap();
        // Frames 0, 2 and 3: fingertip x in {0, 2, 4}, object in {0, 2, 3}.
        assert_eq!(norm.fingertip_pos.mean, [2.0, 2.0, 2.0]);
        assert!((norm.object_pos.mean[0] - 5.0 / 3.0).abs() < 1e-6);
        // Only the transition from frame 2 to 3 has a pose at both ends.
        let formed = crate::pairs::transitions(0, &ep, &norm, 1.0);
        assert_eq!(formed.iter().map(|t| t.at.frame).collect::<Vec<_>>(), [2]);
        assert!(formed[0].pose.iter().chain(&formed[0].motion).all(|v| v.is_finite()));
    }

    #[test]
    fn robot_data_that_never_moves_skips_every_part() {
        let ep = episode(vec![1.0; 6], vec![1.0; 12]);
        assert_eq!(PoseNorm::fit([&ep]).unwrap().skipped().len(), 3);
    }
}
