//! Policy training samples from demonstrations (SPEC 1.6).
//!
//! Every frame `t` of a demonstration of the task is one sample:
//! - observation at `t`, for the policy's fingertips `F` (sensor slots):
//!   their tactile latents (windows ending at `t`), their (Savitzky–Golay smoothed)
//!   positions `[F * 3]` and, for wrist tasks, the wrist rotation vector `[3]`
//!   (the light bulb's wrist stays still: positions only); with a history of `H`
//!   frames, the proprioception of `t, t - s, .., t - (H - 1) s` (edge-padded at
//!   the episode's start), newest first; for privileged policies
//!   (`policy.privileged`) then the object pose `[6]` and the fingertips' true
//!   contact forces `[F * 3]` at `t` ([`privileged_dim`]);
//! - actions at `t, t + s, .., t + (C - 1) s`, where `s = fps / control_hz` frames
//!   is one control period (human 3, robot 10 at 10 Hz), so that a chunk spans the
//!   same time for both embodiments; steps past the episode's end repeat its last
//!   action and are marked as padding. With relative actions (`policy.relative_actions`)
//!   each action of the chunk is taken relative to where the hand is at `t`
//!   ([`to_relative`]).
//!
//! Human wrist rotations (observed and commanded) are right-multiplied by
//! [`wrist_shift`], the constant rotation from the average human wrist orientation
//! to the average robot one (SPEC 1.6). With `policy.retime_human`, human samples
//! are also retimed to the robot's pace ([`Retarget::pace`]).

use std::path::Path;

use glam::{Quat, Vec3};
use tactalign_data::preprocess::{SignalConfig, WindowIndex, process_episode};
use tactalign_data::recording::{Dataset, Episode, Finger, SensorLayout};
use tactalign_data::task::{ActionSpace, TaskSpec};

use crate::error::{ModelError, Result};
use crate::latents::Latents;
use crate::policy::PolicyConfig;

/// One embodiment's demonstrations and, for tactile policies, their latents.
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    /// The co-training recording.
    pub dataset: &'a Dataset,
    /// Where it was read from.
    pub path: &'a Path,
    /// Its latents (`tactalign encode`, for the glove possibly `tactalign align`)
    /// and their file, or `None` for a policy without tactile input.
    pub latents: Option<(&'a Latents, &'a Path)>,
}

/// Samples in row-major arrays, unnormalised.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    /// `N`.
    pub len: usize,
    /// `(N, H * P)`: fingertip positions (m) and, for wrist tasks, the wrist
    /// rotation vector (rad), of `H` frames newest first.
    pub proprio: Vec<f32>,
    /// `(N, F * d)` tactile latents, empty without tactile input.
    pub tactile: Vec<f32>,
    /// `(N, C * A)` action chunks.
    pub actions: Vec<f32>,
    /// `(N, C)`, true at padded chunk steps.
    pub pad: Vec<bool>,
}

impl Samples {
    /// Appends `other`'s rows.
    pub fn extend(&mut self, other: Samples) {
        self.len += other.len;
        self.proprio.extend(other.proprio);
        self.tactile.extend(other.tactile);
        self.actions.extend(other.actions);
        self.pad.extend(other.pad);
    }
}

/// Proprioception width of one frame for `fingers` fingertips: `F * 3`, plus the
/// wrist rotation vector's 3 for wrist tasks.
pub fn proprio_dim(task: &TaskSpec, fingers: usize) -> usize {
    fingers * 3 + if task.has_wrist() { 3 } else { 0 }
}

/// Width of the privileged observation for `fingers` fingertips: the object
/// pose `[6]` (m, rad) and their contact forces `[F * 3]` (N, sensor frame).
pub fn privileged_dim(fingers: usize) -> usize {
    6 + 3 * fingers
}

/// The privileged observation ([`privileged_dim`]) of one frame: `object_pose`
/// `[6]` and the forces of the fingertips at sensor `slots` in `force` `[K * 3]`.
pub fn privileged_state(object_pose: &[f32], force: &[f32], slots: &[usize]) -> Vec<f32> {
    let mut out = object_pose[..6].to_vec();
    out.extend(slots.iter().flat_map(|&k| force[3 * k..3 * k + 3].iter().copied()));
    out
}

/// How one embodiment's demonstrations are carried onto the robot's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Retarget {
    /// Right-multiplied onto wrist rotations ([`wrist_shift`]).
    pub shift: Quat,
    /// The factor on this embodiment's frames per control period: one period spans
    /// `pace x` [`frame_stride`] frames, to the nearest frame. 1 keeps the
    /// recording's own time; a demonstrator faster than the robot gets a [`pace`]
    /// below 1, so that its chunks cover as much of the task as the robot's.
    pub pace: f64,
}

impl Retarget {
    /// The robot's own demonstrations.
    pub const IDENTITY: Retarget = Retarget { shift: Quat::IDENTITY, pace: 1.0 };
}

/// The mean duration (s) of `source`'s demonstrations of `task`.
pub fn mean_duration(source: &Source<'_>, task: &TaskSpec) -> Result<f64> {
    let episodes = task_episodes(source, task)?;
    let frames: usize = episodes.iter().map(|(_, e)| e.len()).sum();
    Ok(frames as f64 / episodes.len() as f64 / f64::from(source.dataset.spec().fps))
}

/// `human`'s pace against `robot`'s ([`Retarget::pace`]): the ratio of their mean
/// demonstration durations of `task`.
pub fn pace(human: &Source<'_>, robot: &Source<'_>, task: &TaskSpec) -> Result<f64> {
    Ok(mean_duration(human, task)? / mean_duration(robot, task)?)
}

/// Frames per control period at `fps` (at least 1).
pub fn frame_stride(fps: u32, control_hz: u32) -> usize {
    ((f64::from(fps) / f64::from(control_hz.max(1))).round() as usize).max(1)
}

fn quat(rotvec: &[f32]) -> Quat {
    Quat::from_scaled_axis(Vec3::new(rotvec[0], rotvec[1], rotvec[2]))
}

fn rotvec(q: Quat) -> [f32; 3] {
    q.to_scaled_axis().to_array()
}

/// `rotvec` right-multiplied by `shift`, as a rotation vector.
pub fn shift_rotation(rotvec_in: &[f32], shift: Quat) -> [f32; 3] {
    rotvec(quat(rotvec_in) * shift)
}

/// The positions (m) of the fingertips at sensor `slots` in `fingertip_pos`
/// `[K * 3]` and, for wrist tasks, the wrist rotation vector (rad): the policy's
/// proprioception of one frame for its fingertips, and, for the
/// action fingers ([`ActionSpace::fingers`]), where the hand is in the task's action space `[A]`, what
/// relative actions are measured from.
pub fn hand_state(task: &TaskSpec, fingertip_pos: &[f32], slots: &[usize], wrist_rotvec: &[f32]) -> Vec<f32> {
    let mut out: Vec<f32> = slots.iter().flat_map(|&k| fingertip_pos[3 * k..3 * k + 3].to_vec()).collect();
    if task.has_wrist() {
        out.extend_from_slice(&wrist_rotvec[..3]);
    }
    out
}

/// The rotation `q` as a rotation vector of angle at most pi.
fn short_rotvec(q: Quat) -> [f32; 3] {
    rotvec(if q.w < 0.0 { -q } else { q })
}

/// Turns one absolute `action` `[A]` (robot base frame) into one relative to
/// `current`, the [`hand_state`] of the action fingers ([`ActionSpace::fingers`]): positions minus the
/// current ones, and the wrist rotation as the rotation from the current one,
/// `current^-1 * target`.
pub fn to_relative(task: &TaskSpec, current: &[f32], action: &mut [f32]) {
    let positions = if task.has_wrist() { 3 } else { action.len() };
    for (a, c) in action[..positions].iter_mut().zip(current) {
        *a -= c;
    }
    if task.has_wrist() {
        let delta = quat(&current[3..6]).inverse() * quat(&action[3..6]);
        action[3..6].copy_from_slice(&short_rotvec(delta));
    }
}

/// Undoes [`to_relative`]: the absolute action `current` plus `action`.
pub fn to_absolute(task: &TaskSpec, current: &[f32], action: &mut [f32]) {
    let positions = if task.has_wrist() { 3 } else { action.len() };
    for (a, c) in action[..positions].iter_mut().zip(current) {
        *a += c;
    }
    if task.has_wrist() {
        let target = quat(&current[3..6]) * quat(&action[3..6]);
        action[3..6].copy_from_slice(&short_rotvec(target));
    }
}

fn task_episodes<'a>(source: &Source<'a>, task: &TaskSpec) -> Result<Vec<(usize, &'a Episode)>> {
    let episodes: Vec<_> =
        source.dataset.episodes().iter().enumerate().filter(|(_, e)| e.meta().task == task.name).collect();
    if episodes.is_empty() {
        return Err(ModelError::Input {
            reason: format!("meta/episodes: no episode of task {task}"),
            path: source.path.into(),
        });
    }
    Ok(episodes)
}

/// The average wrist orientation of `source`'s demonstrations of `task`: the
/// normalised sum of their wrist quaternions, each on the first one's hemisphere.
pub fn mean_wrist_rotation(source: &Source<'_>, task: &TaskSpec) -> Result<Quat> {
    let mut sum = glam::Vec4::ZERO;
    let mut reference: Option<Quat> = None;
    for (_, episode) in task_episodes(source, task)? {
        for row in episode.columns().wrist_pose.rows() {
            let q = quat(&row[3..6]);
            let r = *reference.get_or_insert(q);
            let v = glam::Vec4::from(q);
            sum += if q.dot(r) < 0.0 { -v } else { v };
        }
    }
    Ok(Quat::from_vec4(sum).normalize())
}

/// The rotation that carries the average human wrist orientation onto the
/// average robot one: `human * shift = robot`.
pub fn wrist_shift(human: Quat, robot: Quat) -> Quat {
    (human.inverse() * robot).normalize()
}

/// Row of fingertip `k` at frame `t` of episode `e` in latents encoded from the
/// whole dataset (`tactalign encode` writes every frame of every episode, frame
/// by frame, fingertips in order).
struct LatentRows<'a> {
    latents: &'a Latents,
    path: &'a Path,
    episode_start: Vec<usize>,
    fingers: usize,
}

impl<'a> LatentRows<'a> {
    fn new(source: &Source<'_>, latents: &'a Latents, path: &'a Path) -> Result<Self> {
        let spec = source.dataset.spec();
        let fingers = spec.sensor.num_fingers();
        let mut episode_start = Vec::with_capacity(source.dataset.episodes().len());
        let mut rows = 0;
        for episode in source.dataset.episodes() {
            episode_start.push(rows);
            rows += episode.len() * fingers;
        }
        let embodiment = latents.metadata.get("embodiment").map(String::as_str);
        if embodiment.is_some_and(|e| e != spec.embodiment.name()) || latents.len() != rows {
            return Err(ModelError::Input {
                reason: format!(
                    "latents: {} rows of {} latents, expected {rows} ({} frames x {fingers} fingertips of the {} dataset {}); \
                     encode that dataset with `tactalign encode`",
                    latents.len(),
                    embodiment.unwrap_or("unknown"),
                    source.dataset.num_frames(),
                    spec.embodiment.name(),
                    source.path.display()
                ),
                path: path.into(),
            });
        }
        Ok(Self { latents, path, episode_start, fingers })
    }

    fn push(&self, e: usize, t: usize, slots: &[usize], out: &mut Vec<f32>) -> Result<()> {
        for &k in slots {
            let row = self.episode_start[e] + t * self.fingers + k;
            let expected = WindowIndex { episode: e as u32, frame: t as u32, finger: k as u8 };
            match (self.latents.index.get(row), self.latents.row(row)) {
                (Some(found), Some(values)) if *found == expected => out.extend_from_slice(values),
                (found, _) => {
                    return Err(ModelError::Input {
                        reason: format!("latents: row {row} is {found:?}, expected {expected:?}"),
                        path: self.path.into(),
                    });
                }
            }
        }
        Ok(())
    }
}

/// The sensor slots of `fingers` in `source`'s recording.
pub fn finger_slots(source: &Source<'_>, fingers: &[Finger]) -> Result<Vec<usize>> {
    let sensor = &source.dataset.spec().sensor;
    slots_of(sensor, fingers).map_err(|f| ModelError::Input {
        reason: format!("meta/info.json: tactalign sensor has no {} fingertip (has {:?})", f.name(), sensor.fingers),
        path: source.path.into(),
    })
}

/// The slots of `fingers` in `sensor`'s order, or the first finger it lacks.
pub fn slots_of(sensor: &SensorLayout, fingers: &[Finger]) -> std::result::Result<Vec<usize>, Finger> {
    fingers.iter().map(|f| sensor.fingers.iter().position(|h| h == f).ok_or(*f)).collect()
}

/// Frames from one frame to the `j`-th control period after it, `stride` frames
/// per period, to the nearest frame.
pub fn periods(j: usize, stride: f64) -> usize {
    (j as f64 * stride).round() as usize
}

/// The frames of a history of `history` frames `stride` apart, newest first,
/// for frame `t`: `t, t - stride, ..`, the episode's first frame where they
/// would fall before it.
pub fn history_frames(t: usize, history: usize, stride: f64) -> impl Iterator<Item = usize> {
    (0..history).map(move |h| t.saturating_sub(periods(h, stride)))
}

/// The samples of `source`'s demonstrations of `task` (see the module docs) for the
/// fingertips in sensor `slots`, with `cfg`'s chunk, history and action frame,
/// carried onto the robot's by `retarget` ([`Retarget::IDENTITY`] for the robot).
pub fn samples(
    source: &Source<'_>,
    task: &TaskSpec,
    slots: &[usize],
    cfg: &PolicyConfig,
    retarget: Retarget,
) -> Result<Samples> {
    let (chunk, history, shift) = (cfg.chunk, cfg.history, retarget.shift);
    let action_slots = finger_slots(source, task.action.fingers())?;
    let spec = source.dataset.spec();
    let stride = frame_stride(spec.fps, task.control_hz) as f64 * retarget.pace;
    let wrist_task = task.has_wrist();
    if ActionSpace::of(&spec.action_names) != task.action {
        return Err(ModelError::Input {
            reason: format!(
                "meta/info.json: action names {:?} are not the {task} task's action space ({:?})",
                spec.action_names, task.action
            ),
            path: source.path.into(),
        });
    }
    let rows = match source.latents {
        Some((latents, path)) => Some(LatentRows::new(source, latents, path)?),
        None => None,
    };
    let signal = SignalConfig::default();
    let mut out = Samples::default();
    for (e, episode) in task_episodes(source, task)? {
        let processed = process_episode(spec, episode, &signal);
        let actions = &episode.columns().action;
        let frames = episode.len();
        // Per frame: the policy's proprioception and where the hand is in action space.
        let (proprio, current): (Vec<Vec<f32>>, Vec<Vec<f32>>) = (0..frames)
            .map(|t| {
                let positions = processed.fingertip_pos.row(t).unwrap_or_default();
                let wrist = if wrist_task {
                    shift_rotation(&processed.wrist_pose.row(t).unwrap_or_default()[3..6], shift)
                } else {
                    [0.0; 3]
                };
                (hand_state(task, positions, slots, &wrist), hand_state(task, positions, &action_slots, &wrist))
            })
            .unzip();
        let columns = episode.columns();
        for (t, hand) in current.iter().enumerate() {
            for past in history_frames(t, history, stride) {
                out.proprio.extend_from_slice(&proprio[past]);
            }
            if cfg.privileged {
                let state = privileged_state(
                    columns.object_pose.row(t).unwrap_or_default(),
                    columns.force.row(t).unwrap_or_default(),
                    slots,
                );
                if state.iter().any(|v| !v.is_finite()) {
                    return Err(ModelError::Input {
                        reason: format!(
                            "episode {e} frame {t}: observation.object_pose or observation.force is unknown (NaN); \
                             a privileged policy needs both on every frame (`tactalign synth --object-pose-everywhere`)"
                        ),
                        path: source.path.into(),
                    });
                }
                out.proprio.extend(state);
            }
            if let Some(rows) = &rows {
                rows.push(e, t, slots, &mut out.tactile)?;
            }
            for j in 0..chunk {
                let at = t + periods(j, stride);
                let row = actions.row(at.min(frames - 1)).unwrap_or_default();
                let mut action = row.to_vec();
                if wrist_task {
                    action[3..6].copy_from_slice(&shift_rotation(&row[3..6], shift));
                }
                if cfg.relative_actions {
                    to_relative(task, hand, &mut action);
                }
                out.actions.extend(action);
                out.pad.push(at >= frames);
            }
            out.len += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use tactalign_data::task::Task;

    use super::*;

    #[test]
    fn history_runs_back_one_stride_at_a_time_and_stops_at_the_start() {
        assert_eq!(history_frames(25, 3, 10.0).collect::<Vec<_>>(), [25, 15, 5]);
        assert_eq!(history_frames(12, 3, 10.0).collect::<Vec<_>>(), [12, 2, 0]);
        assert_eq!(history_frames(4, 1, 10.0).collect::<Vec<_>>(), [4]);
        // A retimed stride lands on the nearest frame.
        assert_eq!(history_frames(20, 4, 3.0 * 0.6).collect::<Vec<_>>(), [20, 18, 16, 15]);
    }

    #[test]
    fn relative_actions_round_trip_and_measure_from_the_hand() {
        let current = [0.10, -0.02, 0.30, 0.3, -0.1, 2.9];
        let target = [0.12, -0.02, 0.25, 0.2, 0.1, -2.9];
        let mut action = target;
        to_relative(&Task::Insertion.spec(), &current, &mut action);
        // Positions: differences; the rotation: from the current one, short way round.
        for (a, e) in action[..3].iter().zip([0.02, 0.0, -0.05]) {
            assert!((a - e).abs() < 1e-6, "{action:?}");
        }
        let delta = Vec3::from_slice(&action[3..6]).length();
        let angle = quat(&current[3..6]).angle_between(quat(&target[3..6]));
        assert!((delta - angle).abs() < 1e-4 && delta < std::f32::consts::PI, "{delta} vs {angle}");
        to_absolute(&Task::Insertion.spec(), &current, &mut action);
        let same_rotation = quat(&action[3..6]).angle_between(quat(&target[3..6]));
        assert!(action[..3].iter().zip(&target).all(|(a, b)| (a - b).abs() < 1e-6) && same_rotation < 1e-3);
        // The light bulb's actions are the four fingertips' positions only.
        let current: Vec<f32> = (0..12).map(|i| i as f32 * 0.01).collect();
        let mut action = vec![0.5; 12];
        to_relative(&Task::LightBulb.spec(), &current, &mut action);
        assert!(action.iter().zip(&current).all(|(a, c)| (a - (0.5 - c)).abs() < 1e-6));
        to_absolute(&Task::LightBulb.spec(), &current, &mut action);
        assert!(action.iter().all(|a| (a - 0.5).abs() < 1e-6));
    }

    #[test]
    fn strides_are_one_control_period() {
        assert_eq!(frame_stride(30, 10), 3);
        assert_eq!(frame_stride(100, 10), 10);
        assert_eq!(frame_stride(100, 30), 3);
        assert_eq!(frame_stride(30, 30), 1);
    }

    #[test]
    fn the_shift_carries_the_mean_human_wrist_onto_the_robots() {
        let human = Quat::from_rotation_z(0.35) * Quat::from_rotation_x(-0.2);
        let robot = Quat::from_rotation_y(0.1);
        let shift = wrist_shift(human, robot);
        let shifted = shift_rotation(&human.to_scaled_axis().to_array(), shift);
        let expected = robot.to_scaled_axis().to_array();
        for (a, b) in shifted.iter().zip(expected) {
            assert!((a - b).abs() < 1e-5, "{shifted:?} vs {expected:?}");
        }
    }
}
