//! The real-time step for deployment: one raw robot frame in, the next action out.
//!
//! [`PolicyRunner::observe`] takes every skin frame (100 fps); it post-processes
//! the tactile counts as the training data were (session baseline subtracted,
//! clamped) and keeps the last 0.1 s, and the proprioception of as many frames as
//! the policy's history spans. [`PolicyRunner::next_action`] runs at the control
//! rate: when the chunk queue is empty it encodes the windows of the policy's
//! fingertips, runs the policy and queues the first `actions_per_chunk` actions
//! of the chunk (SPEC 1.6: pivoting 4, insertion 2, lid closing 8, light bulb 12).

use std::collections::VecDeque;

use tactalign_data::preprocess::{Windows, window_frames};
use tactalign_data::recording::{Embodiment, SensorLayout};
use tactalign_sim::env::Frame;

use crate::encoder::Encoder;
use crate::error::{ModelError, Result};
use crate::policy::Policy;
use crate::policy::data::{action_fingers, frame_stride, hand_state, history_frames, slots_of};

/// A policy running on one robot, with its tactile history and chunk queue.
pub struct PolicyRunner<'a> {
    policy: &'a Policy,
    encoder: Option<&'a Encoder>,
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
    queue: VecDeque<Vec<f32>>,
}

impl<'a> PolicyRunner<'a> {
    /// A runner for `policy`, encoding the skin with `encoder` (tactile policies),
    /// with the collection session's recorded skin `baseline` `[K * n * 3]`.
    pub fn new(policy: &'a Policy, encoder: Option<&'a Encoder>, baseline: &[f32]) -> Result<Self> {
        let sensor = policy.spec.robot_sensor.clone().unwrap_or_else(SensorLayout::skin);
        let per_finger = sensor.values_per_finger();
        let expected = sensor.num_fingers() * per_finger;
        if baseline.len() != expected {
            return Err(ModelError::Observation {
                field: "baseline",
                reason: format!("{} values, expected {expected}", baseline.len()),
            });
        }
        match (policy.network().uses_tactile(), encoder) {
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
        let action_slots = slots_of(action_fingers(policy.spec.task))?;
        let fps = Embodiment::Robot.default_fps();
        let stride = frame_stride(fps, policy.spec.task.control_hz());
        Ok(Self {
            policy,
            encoder: encoder.filter(|_| policy.network().uses_tactile()),
            baseline: baseline.to_vec(),
            clamp: sensor.clamp_abs,
            per_finger,
            slots,
            action_slots,
            current: Vec::new(),
            window: window_frames(fps),
            history: VecDeque::new(),
            proprio: VecDeque::new(),
            proprio_frames: (policy.spec.policy.history - 1) * stride + 1,
            stride,
            queue: VecDeque::new(),
        })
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
        let processed: Vec<f32> =
            frame.tactile.iter().zip(&self.baseline).map(|(v, b)| (v - b).clamp(-self.clamp, self.clamp)).collect();
        if self.history.len() == self.window {
            self.history.pop_front();
        }
        self.history.push_back(processed);
        let (task, wrist) = (self.policy.spec.task, &frame.wrist_pose[3..6]);
        let proprio = hand_state(task, &frame.fingertip_pos, &self.slots, wrist);
        self.current = hand_state(task, &frame.fingertip_pos, &self.action_slots, wrist);
        if self.proprio.len() == self.proprio_frames {
            self.proprio.pop_front();
        }
        self.proprio.push_back(proprio);
        Ok(())
    }

    /// The next action `[A]`; runs the encoder and the policy when the queue is empty.
    /// Call [`Self::observe`] at least once first.
    pub fn next_action(&mut self) -> Result<Vec<f32>> {
        if self.history.is_empty() {
            return Err(ModelError::Observation { field: "frame", reason: "no frame observed yet".into() });
        }
        if self.queue.is_empty() {
            let chunk = self.infer();
            let a = self.policy.spec.action_names.len();
            let execute = self.policy.spec.task.actions_per_chunk();
            self.queue.extend(chunk.chunks_exact(a).take(execute).map(<[f32]>::to_vec));
        }
        Ok(self.queue.pop_front().unwrap_or_default())
    }

    /// [`Self::observe`] then [`Self::next_action`].
    pub fn step(&mut self, frame: &Frame) -> Result<Vec<f32>> {
        self.observe(frame)?;
        self.next_action()
    }

    /// Forgets the history and the queued actions (a new episode).
    pub fn reset(&mut self, baseline: &[f32]) {
        self.baseline = baseline.to_vec();
        self.history.clear();
        self.proprio.clear();
        self.queue.clear();
    }

    fn infer(&self) -> Vec<f32> {
        let tactile = self.encoder.map(|encoder| {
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
        let proprio: Vec<f32> = history_frames(newest, policy.history, self.stride as f64)
            .flat_map(|i| self.proprio[i].iter().copied())
            .collect();
        self.policy.act(&proprio, tactile.as_deref(), &self.current)
    }
}
