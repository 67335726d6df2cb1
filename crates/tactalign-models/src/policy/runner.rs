//! The real-time step for deployment: one raw robot frame in, the next action out.
//!
//! [`PolicyRunner::observe`] takes every skin frame (100 fps); it post-processes
//! the tactile counts as the training data were (session baseline subtracted,
//! clamped) and keeps the last 0.1 s, and the proprioception of as many frames as
//! the policy's history spans. [`PolicyRunner::next_action`] runs at the control
//! rate: when the chunk queue is empty it encodes the windows of the policy's
//! fingertips, runs the policy and queues the first `actions_per_chunk` actions
//! of the chunk (SPEC 1.6: pivoting 4, insertion 2, lid closing 8, light bulb 12).
//! A privileged policy (`policy.privileged`) also reads the frame's object pose
//! and contact forces, which only the simulator provides.
//!
//! With temporal ensembling ([`PolicyRunner::with_temporal_ensemble`], ACT's
//! remedy for jerky chunk boundaries) the policy runs at every control step
//! instead, and the action is the weighted mean of what every chunk still in
//! reach predicted for this step, `exp(-m * i)` for the `i`-th oldest.

use std::collections::VecDeque;
use std::ops::Deref;

use tactalign_data::preprocess::{Windows, process_frame_in_place, window_frames};
use tactalign_data::recording::{Embodiment, SensorLayout};
use tactalign_data::recording::{Episode, Frame};

use crate::encoder::Encoder;
use crate::error::{ModelError, Result};
use crate::policy::Policy;
use crate::policy::data::{frame_stride, hand_state, history_frames, privileged_state, slots_of};

/// A policy running on one robot, with its tactile history and chunk queue. It
/// holds the policy and the encoder through any pointer: borrowed (`&Policy`, in
/// rollouts) or shared (`Arc<Policy>`, in the Python package).
pub struct PolicyRunner<P: Deref<Target = Policy>, E: Deref<Target = Encoder>> {
    policy: P,
    encoder: Option<E>,
    baseline: Vec<f32>,
    clamp: f32,
    per_finger: usize,
    /// Sensor slots of the policy's fingertips.
    slots: Vec<usize>,
    /// Sensor slots of the fingertips the actions command.
    action_slots: Vec<usize>,
    /// Where the hand is in action space at the newest frame `[A]`.
    current: Vec<f32>,
    window: usize,
    /// Post-processed tactile frames `[K * n * 3]`, newest last, at most `window`.
    history: VecDeque<Vec<f32>>,
    /// Proprioception of one frame `[P / H]`, newest last, at most `proprio_frames`.
    proprio: VecDeque<Vec<f32>>,
    /// Frames the policy's proprioception history spans.
    proprio_frames: usize,
    /// Frames per control period.
    stride: usize,
    /// The newest frame's privileged observation, for a privileged policy.
    privileged: Vec<f32>,
    queue: VecDeque<Vec<f32>>,
    /// Temporal ensembling's weight decay `m`, if on.
    ensemble: Option<f32>,
    /// With ensembling: each chunk's actions for the steps still ahead, oldest
    /// chunk first, each `[A]`.
    predictions: VecDeque<VecDeque<Vec<f32>>>,
}

impl<P: Deref<Target = Policy>, E: Deref<Target = Encoder>> PolicyRunner<P, E> {
    /// A runner for `policy`, encoding the skin with `encoder` (tactile policies),
    /// with the collection session's recorded skin `baseline` `[K * n * 3]`.
    pub fn new(policy: P, encoder: Option<E>, baseline: &[f32]) -> Result<Self> {
        let sensor = policy.spec.robot_sensor.clone().unwrap_or_else(SensorLayout::skin);
        let per_finger = sensor.values_per_finger();
        let expected = sensor.num_fingers() * per_finger;
        if baseline.len() != expected {
            return Err(ModelError::Observation {
                field: "baseline",
                reason: format!("{} values, expected {expected}", baseline.len()),
            });
        }
        let uses_tactile = policy.network().uses_tactile();
        match (uses_tactile, &encoder) {
            (true, None) => {
                return Err(ModelError::Observation {
                    field: "tactile",
                    reason: "this policy reads tactile latents; give it the robot encoder".into(),
                });
            }
            (true, Some(e)) if e.spec.embodiment != Embodiment::Robot || e.latent_dim() != policy.spec.latent_dim => {
                return Err(ModelError::Observation {
                    field: "tactile",
                    reason: format!(
                        "the {} encoder's latents are {}-d, the policy reads {}-d robot latents",
                        e.spec.embodiment,
                        e.latent_dim(),
                        policy.spec.latent_dim
                    ),
                });
            }
            _ => {}
        }
        let slots_of = |fingers| {
            slots_of(&sensor, fingers).map_err(|f| ModelError::Observation {
                field: "tactile",
                reason: format!("the robot sensor has no {} fingertip", f.name()),
            })
        };
        let slots = slots_of(&policy.spec.fingers)?;
        let action_slots = slots_of(policy.spec.task.action.fingers())?;
        let fps = policy.spec.robot_fps;
        let stride = frame_stride(fps, policy.spec.task.control_hz);
        let proprio_frames = (policy.spec.policy.history - 1) * stride + 1;
        Ok(Self {
            policy,
            encoder: encoder.filter(|_| uses_tactile),
            baseline: baseline.to_vec(),
            clamp: sensor.clamp_abs,
            per_finger,
            slots,
            action_slots,
            current: Vec::new(),
            window: window_frames(fps),
            history: VecDeque::new(),
            proprio: VecDeque::new(),
            proprio_frames,
            stride,
            privileged: Vec::new(),
            queue: VecDeque::new(),
            ensemble: None,
            predictions: VecDeque::new(),
        })
    }

    /// Temporal ensembling with weight decay `m` (ACT's 0.01; larger trusts the
    /// newest chunk more): the policy runs at every control step and the action is
    /// the mean of every overlapping chunk's prediction for the step, weighted
    /// `exp(-m * i)` with `i = 0` the oldest. Wrist rotation vectors are averaged as
    /// vectors (the chunks' rotations for one step lie close together). `m` must
    /// be finite and non-negative.
    pub fn with_temporal_ensemble(mut self, m: f32) -> Result<Self> {
        if !(m.is_finite() && m >= 0.0) {
            return Err(ModelError::config("temporal_ensemble", m, "must be finite and non-negative"));
        }
        self.ensemble = Some(m);
        Ok(self)
    }

    /// Takes one raw frame (every frame the skin reports).
    pub fn observe(&mut self, frame: &Frame) -> Result<()> {
        let check = |field, found: usize, expected: usize| {
            if found == expected {
                Ok(())
            } else {
                Err(ModelError::Observation { field, reason: format!("{found} values, expected {expected}") })
            }
        };
        check("tactile", frame.tactile.len(), self.baseline.len())?;
        check("fingertip_pos", frame.fingertip_pos.len(), self.baseline.len() / self.per_finger * 3)?;
        if frame.tactile.iter().chain(&frame.fingertip_pos).chain(&frame.wrist_pose).any(|v| !v.is_finite()) {
            return Err(ModelError::Observation { field: "frame", reason: "NaN or infinite value".into() });
        }
        let mut processed = frame.tactile.clone();
        process_frame_in_place(Embodiment::Robot, self.clamp, &mut processed, &self.baseline);
        if self.history.len() == self.window {
            self.history.pop_front();
        }
        self.history.push_back(processed);
        let (task, wrist) = (&self.policy.spec.task, &frame.wrist_pose[3..6]);
        let proprio = hand_state(task, &frame.fingertip_pos, &self.slots, wrist);
        self.current = hand_state(task, &frame.fingertip_pos, &self.action_slots, wrist);
        if self.proprio.len() == self.proprio_frames {
            self.proprio.pop_front();
        }
        self.proprio.push_back(proprio);
        if self.policy.spec.policy.privileged {
            check("force", frame.force.len(), frame.fingertip_pos.len())?;
            self.privileged = privileged_state(&frame.object_pose, &frame.force, &self.slots);
            if self.privileged.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::Observation {
                    field: "object_pose",
                    reason: "a privileged policy needs the object pose and the contact forces (NaN given)".into(),
                });
            }
        }
        Ok(())
    }

    /// The next action `[A]`; runs the encoder and the policy when the queue is empty.
    /// Call [`Self::observe`] at least once first.
    pub fn next_action(&mut self) -> Result<Vec<f32>> {
        if let Some(m) = self.ensemble {
            return self.ensembled(m);
        }
        if self.queue.is_empty() {
            let chunk = self.chunk()?;
            let a = self.policy.spec.action_names.len();
            let execute = self.policy.spec.task.actions_per_chunk;
            self.queue.extend(chunk.chunks_exact(a).take(execute).map(<[f32]>::to_vec));
        }
        Ok(self.queue.pop_front().unwrap_or_default())
    }

    fn ensembled(&mut self, m: f32) -> Result<Vec<f32>> {
        let a = self.policy.spec.action_names.len();
        let chunk = self.chunk()?;
        self.predictions.push_back(chunk.chunks_exact(a).map(<[f32]>::to_vec).collect());
        let (mut sum, mut total) = (vec![0.0f32; a], 0.0f32);
        for (i, actions) in self.predictions.iter_mut().enumerate() {
            if let Some(action) = actions.pop_front() {
                let w = (-m * i as f32).exp();
                sum.iter_mut().zip(&action).for_each(|(s, v)| *s += w * v);
                total += w;
            }
        }
        self.predictions.retain(|p| !p.is_empty());
        Ok(sum.into_iter().map(|s| s / total.max(f32::MIN_POSITIVE)).collect())
    }

    /// [`Self::observe`] then [`Self::next_action`].
    pub fn step(&mut self, frame: &Frame) -> Result<Vec<f32>> {
        self.observe(frame)?;
        self.next_action()
    }

    /// `A`, the width of an action.
    pub fn action_dim(&self) -> usize {
        self.policy.spec.action_names.len()
    }

    /// `K * n * 3`, the width of a frame's raw tactile values and of the baseline.
    pub fn tactile_dim(&self) -> usize {
        self.baseline.len()
    }

    /// Frames per control period: [`Self::next_action`] is called once every
    /// `stride` frames.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Runs the policy on a recorded robot episode as on the robot: every frame
    /// observed, an action taken at every control step (frames `0, stride, 2 *
    /// stride, ...`). Returns those actions `[A]` in order (`tactalign replay`, and
    /// the reference a runner in another process must match).
    pub fn replay(&mut self, episode: &Episode) -> Result<Vec<Vec<f32>>> {
        let mut actions = Vec::with_capacity(episode.len().div_ceil(self.stride));
        for t in 0..episode.len() {
            let Some(frame) = episode.frame(t) else { break };
            self.observe(&frame)?;
            if t.is_multiple_of(self.stride) {
                actions.push(self.next_action()?);
            }
        }
        Ok(actions)
    }

    /// Forgets the history and the queued actions (a new episode).
    pub fn reset(&mut self, baseline: &[f32]) {
        self.baseline = baseline.to_vec();
        self.history.clear();
        self.proprio.clear();
        self.queue.clear();
        self.predictions.clear();
        self.privileged.clear();
    }

    /// The whole chunk of `C` absolute actions `(C, A)` row-major that the policy
    /// predicts from the frames observed so far, leaving the queue alone (what
    /// [`Self::next_action`] queues the first actions of; open-loop evaluation).
    pub fn chunk(&self) -> Result<Vec<f32>> {
        if self.history.is_empty() {
            return Err(ModelError::Observation { field: "frame", reason: "no frame observed yet".into() });
        }
        let tactile = self.encoder.as_ref().map(|encoder| {
            let mut windows = Windows::new(self.window, self.per_finger);
            // Edge padding at the start of an episode, as in training.
            let missing = self.window - self.history.len();
            for &k in &self.slots {
                let frames = std::iter::repeat_n(&self.history[0], missing).chain(&self.history);
                for frame in frames {
                    windows.values.extend_from_slice(&frame[k * self.per_finger..(k + 1) * self.per_finger]);
                }
            }
            encoder.encode_windows(&windows)
        });
        // Newest first, one control period apart; the oldest frame seen where the
        // history reaches back before the episode (edge padding, as in training).
        let newest = self.proprio.len() - 1;
        let policy = &self.policy.spec.policy;
        let mut proprio: Vec<f32> = history_frames(newest, policy.history, self.stride as f64)
            .flat_map(|i| self.proprio[i].iter().copied())
            .collect();
        proprio.extend_from_slice(&self.privileged);
        let actions = self.policy.act(&proprio, tactile.as_deref(), &self.current);
        if actions.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Observation {
                field: "frame",
                reason: "the policy's actions for it are not finite".into(),
            });
        }
        Ok(actions)
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::Device;
    use tactalign_data::Preset;
    use tactalign_data::recording::Finger;
    use tactalign_data::task::Task;

    use super::*;
    use crate::norm::Standardizer;
    use crate::policy::{PolicyConfig, PolicyNorm, PolicySpec, Variant};

    fn identity(width: usize) -> Standardizer {
        Standardizer { mean: vec![0.0; width], std: vec![1.0; width] }
    }

    /// An untrained proprioception-only insertion policy reading all four fingertips.
    fn policy() -> Policy {
        let task = Task::Insertion;
        let actions = task.action_names();
        let spec = PolicySpec {
            task: task.spec(),
            variant: Variant::RobotOnly,
            action_names: actions.clone(),
            fingers: Finger::ALL.to_vec(),
            latent_dim: 0,
            proprio_dim: 15,
            wrist_shift: [0.0, 0.0, 0.0, 1.0],
            human_pace: 1.0,
            robot_encoder: None,
            robot_sensor: Some(SensorLayout::skin()),
            robot_fps: 100,
            inputs: Vec::new(),
            samples: Default::default(),
            policy: PolicyConfig { tactile: false, ..PolicyConfig::preset(Preset::Tiny) },
        };
        let norm = PolicyNorm { proprio: identity(15), tactile: None, action: identity(actions.len()) };
        Policy::init(spec, norm, &Device::flex())
    }

    fn frame() -> Frame {
        Frame {
            tactile: vec![100.0; 4 * 30 * 3],
            fingertip_pos: (0..12).map(|i| 0.01 * i as f32).collect(),
            wrist_pose: [0.0, 0.0, 0.2, 0.0, 0.1, 0.0],
            object_pose: [f32::NAN; 6],
            force: vec![f32::NAN; 12],
        }
    }

    #[test]
    fn the_queue_executes_the_first_actions_of_one_chunk() {
        let policy = policy();
        let mut runner = PolicyRunner::new(&policy, None::<&Encoder>, &[100.0; 360]).unwrap();
        runner.observe(&frame()).unwrap();
        let chunk = runner.chunk().unwrap();
        let a = policy.spec.action_names.len();
        for j in 0..Task::Insertion.actions_per_chunk() {
            assert_eq!(runner.next_action().unwrap(), chunk[j * a..(j + 1) * a]);
        }
    }

    #[test]
    fn temporal_ensembling_weights_the_oldest_chunk_first() {
        // The same frame every step, so every chunk is the same: the ensembled
        // action at step k is sum_i w_i chunk[k - i] / sum_i w_i, w_i = exp(-m i),
        // with i = 0 the chunk predicted k steps ago.
        let (policy, m) = (policy(), 0.5f32);
        let mut runner =
            PolicyRunner::new(&policy, None::<&Encoder>, &[100.0; 360]).unwrap().with_temporal_ensemble(m).unwrap();
        runner.observe(&frame()).unwrap();
        let chunk = runner.chunk().unwrap();
        let a = policy.spec.action_names.len();
        for k in 0..5 {
            let action = runner.next_action().unwrap();
            let weights: Vec<f32> = (0..=k).map(|i| (-m * i as f32).exp()).collect();
            for (d, value) in action.iter().enumerate() {
                let expected: f32 = weights.iter().enumerate().map(|(i, w)| w * chunk[(k - i) * a + d]).sum::<f32>()
                    / weights.iter().sum::<f32>();
                assert!((value - expected).abs() < 1e-5, "step {k}: {action:?}");
            }
        }
        let bad = PolicyRunner::new(&policy, None::<&Encoder>, &[100.0; 360]).unwrap().with_temporal_ensemble(f32::NAN);
        assert!(bad.is_err());
    }

    #[test]
    fn a_privileged_policy_refuses_frames_without_ground_truth() {
        let mut policy = policy();
        policy.spec.policy.privileged = true;
        let mut runner = PolicyRunner::new(&policy, None::<&Encoder>, &[100.0; 360]).unwrap();
        let err = runner.observe(&frame()).unwrap_err().to_string();
        assert!(err.contains("object_pose"), "{err}");
    }
}
