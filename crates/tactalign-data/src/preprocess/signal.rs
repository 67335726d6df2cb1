//! Tactile signal post-processing and contact flags (paper App. "Signal Post
//! Processing", SPEC 1.1).
//!
//! - Glove: the baseline is the per-channel median of the episode's first and last
//!   `glove_edge_secs` of frames (the hand is not touching anything then); it is
//!   subtracted and the absolute value taken, because the glove's sign flips with
//!   the magnetic quadrant under the same force.
//! - Robot: the session's recorded baseline (stored with each episode) is
//!   subtracted; the skin drifts, so each session records its own.
//! - Both: values are clamped to `±sensor.clamp_abs`; poses are Savitzky–Golay
//!   smoothed per channel.
//!
//! Contact on fingertip k at frame t: the L2 norm of its `n * 3` processed values
//! is at least `sensor.contact_threshold` (1200 glove, 30 robot).

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::preprocess::SavgolConfig;
use crate::recording::{DatasetSpec, Embodiment, Episode, FrameArray};

/// Post-processing parameters shared by both embodiments.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SignalConfig {
    /// Glove baseline: seconds at each end of an episode taken as non-contact.
    pub glove_edge_secs: f32,
    /// Smoothing of fingertip, wrist and object poses.
    pub savgol: SavgolConfig,
}

impl Default for SignalConfig {
    fn default() -> Self {
        Self { glove_edge_secs: 0.2, savgol: SavgolConfig::default() }
    }
}

impl SignalConfig {
    /// Refuses values that cannot work.
    pub fn validate(&self) -> Result<()> {
        if !(self.glove_edge_secs.is_finite() && self.glove_edge_secs > 0.0) {
            return Err(DataError::Shape {
                field: "signal.glove_edge_secs".into(),
                reason: format!("{} must be finite and positive", self.glove_edge_secs),
            });
        }
        self.savgol.validate()
    }
}

/// One episode after post-processing; every array has the episode's `T` rows.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessedEpisode {
    /// Baseline-removed, clamped tactile values, `(T, K * n * 3)`.
    pub tactile: FrameArray,
    /// L2 norm of each fingertip's processed values, `(T, K)`.
    pub tactile_norm: FrameArray,
    /// `tactile_norm >= contact_threshold`, `(T, K)` row-major.
    pub contact: Vec<bool>,
    /// Smoothed fingertip positions, metres, `(T, K * 3)`.
    pub fingertip_pos: FrameArray,
    /// Smoothed wrist pose, `(T, 6)`.
    pub wrist_pose: FrameArray,
    /// Smoothed object pose, `(T, 6)`; NaN where unknown.
    pub object_pose: FrameArray,
}

impl ProcessedEpisode {
    /// `T`, the number of frames.
    pub fn len(&self) -> usize {
        self.tactile.len()
    }

    /// Always false: episodes have at least one frame.
    pub fn is_empty(&self) -> bool {
        self.tactile.is_empty()
    }

    /// Whether fingertip slot `k` is in contact at frame `t`.
    pub fn in_contact(&self, t: usize, k: usize) -> bool {
        let fingers = self.tactile_norm.width();
        self.contact.get(t * fingers + k).copied().unwrap_or(false)
    }
}

/// The tactile baseline of an episode, `[K * n * 3]`.
pub fn baseline(spec: &DatasetSpec, episode: &Episode, cfg: &SignalConfig) -> Vec<f32> {
    match (spec.embodiment, &episode.meta().session_baseline) {
        (Embodiment::Robot, Some(b)) => b.clone(),
        // A glove episode, or (never for a validated robot episode) a missing one.
        _ => glove_baseline(&episode.columns().tactile, spec.fps, cfg.glove_edge_secs),
    }
}

/// Per-channel median over the first and last `edge_secs` of frames (all frames
/// when the episode is shorter than both edges together).
pub fn glove_baseline(tactile: &FrameArray, fps: u32, edge_secs: f32) -> Vec<f32> {
    let frames = tactile.len();
    let edge = ((edge_secs * fps as f32).round() as usize).max(1);
    let rows: Vec<usize> =
        if frames <= 2 * edge { (0..frames).collect() } else { (0..edge).chain(frames - edge..frames).collect() };
    let mut column = Vec::with_capacity(rows.len());
    (0..tactile.width())
        .map(|c| {
            column.clear();
            column.extend(rows.iter().map(|&t| tactile.as_slice()[t * tactile.width() + c]));
            median(&mut column)
        })
        .collect()
}

fn median(values: &mut [f32]) -> f32 {
    values.sort_by(f32::total_cmp);
    let n = values.len();
    match n {
        0 => 0.0,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

/// Post-processes one episode (see the module docs).
pub fn process_episode(spec: &DatasetSpec, episode: &Episode, cfg: &SignalConfig) -> ProcessedEpisode {
    let sensor = &spec.sensor;
    let base = baseline(spec, episode, cfg);
    let columns = episode.columns();
    let mut tactile = columns.tactile.clone();
    for row in tactile.as_mut_slice().chunks_exact_mut(base.len()) {
        process_frame_in_place(spec.embodiment, sensor.clamp_abs, row, &base);
    }
    let (tactile_norm, contact) = contact_flags(&tactile, sensor.values_per_finger(), sensor.contact_threshold);
    let smooth = |array: &FrameArray| {
        let mut out = array.clone();
        cfg.savgol.smooth_columns(out.as_mut_slice(), array.width());
        out
    };
    ProcessedEpisode {
        tactile,
        tactile_norm,
        contact,
        fingertip_pos: smooth(&columns.fingertip_pos),
        wrist_pose: smooth(&columns.wrist_pose),
        object_pose: smooth(&columns.object_pose),
    }
}

/// One frame's raw tactile values `[K * n * 3]` post-processed in place as
/// [`process_episode`] does, against `baseline` `[K * n * 3]`: minus the baseline
/// (the glove's taken absolute), clamped to `±clamp`. What a policy reads at run
/// time, frame by frame.
pub fn process_frame_in_place(embodiment: Embodiment, clamp: f32, values: &mut [f32], baseline: &[f32]) {
    for (v, b) in values.iter_mut().zip(baseline) {
        let d = *v - b;
        let d = if embodiment == Embodiment::Human { d.abs() } else { d };
        *v = d.clamp(-clamp, clamp);
    }
}

/// One fingertip's touch magnitude: the L2 norm of its `n * 3` post-processed
/// values, in contact at the sensor's `contact_threshold` or more.
pub fn touch_norm(values: &[f32]) -> f32 {
    values.iter().map(|v| v * v).sum::<f32>().sqrt()
}

/// Per-fingertip L2 norms `(T, K)` of `(T, K * per_finger)` values.
pub fn fingertip_norms(tactile: &FrameArray, per_finger: usize) -> FrameArray {
    let per_finger = per_finger.max(1);
    let norms: Vec<f32> = tactile.as_slice().chunks_exact(per_finger).map(touch_norm).collect();
    let fingers = (tactile.width() / per_finger).max(1);
    FrameArray::new(fingers, norms).unwrap_or_default()
}

/// Per-fingertip L2 norms `(T, K)` and the contact flags `norm >= threshold`.
pub fn contact_flags(tactile: &FrameArray, per_finger: usize, threshold: f32) -> (FrameArray, Vec<bool>) {
    let norms = fingertip_norms(tactile, per_finger);
    let contact = norms.as_slice().iter().map(|&n| n >= threshold).collect();
    (norms, contact)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{EpisodeColumns, EpisodeMeta, Finger, ObjectCategory, SensorLayout};

    fn spec(embodiment: Embodiment, fps: u32) -> DatasetSpec {
        let mut sensor = SensorLayout::glove();
        sensor.fingers = vec![Finger::Index];
        sensor.contact_threshold = 5.0;
        sensor.clamp_abs = 100.0;
        DatasetSpec { embodiment, fps, sensor, action_names: vec!["a".into()] }
    }

    fn episode(spec: &DatasetSpec, tactile: Vec<f32>, baseline: Option<Vec<f32>>) -> Episode {
        let t = tactile.len() / 3;
        let columns = EpisodeColumns {
            tactile: FrameArray::new(3, tactile).unwrap(),
            fingertip_pos: FrameArray::new(3, vec![0.0; 3 * t]).unwrap(),
            wrist_pose: FrameArray::new(6, vec![0.0; 6 * t]).unwrap(),
            object_pose: FrameArray::unknown(6, t),
            force: FrameArray::unknown(3, t),
            action: FrameArray::new(1, vec![0.0; t]).unwrap(),
        };
        let meta = EpisodeMeta {
            task: "t".into(),
            object: "o".into(),
            category: ObjectCategory::SeenByBoth,
            session_id: "s".into(),
            reset_id: 0,
            goal_id: 0,
            session_baseline: baseline,
        };
        Episode::new(spec, meta, columns).unwrap()
    }

    #[test]
    fn glove_baseline_is_the_median_of_both_edges() {
        // 10 frames at 10 fps, edges of 0.2 s = 2 frames: rows 0, 1, 8, 9.
        let mut tactile = Vec::new();
        for t in 0..10 {
            let v = match t {
                0 => 1.0,
                1 => 3.0,
                8 => 5.0,
                9 => 100.0,
                _ => 50.0,
            };
            tactile.extend([v, -v, 0.0]);
        }
        let b = glove_baseline(&FrameArray::new(3, tactile).unwrap(), 10, 0.2);
        // median(1, 3, 5, 100) = 4.
        assert_eq!(b, vec![4.0, -4.0, 0.0]);
    }

    #[test]
    fn glove_takes_absolute_value_and_clamps() {
        let s = spec(Embodiment::Human, 10);
        // Edges (rows 0, 1, 4, 5) are [10, 10, 10]; middle rows swing both ways.
        let rows =
            [[10.0, 10.0, 10.0], [10.0, 10.0, 10.0], [4.0, 13.0, 500.0], [16.0, 7.0, 10.0], [10.0; 3], [10.0; 3]];
        let ep = episode(&s, rows.concat(), None);
        let p = process_episode(&s, &ep, &SignalConfig::default());
        assert_eq!(p.tactile.row(2).unwrap(), &[6.0, 3.0, 100.0]);
        assert_eq!(p.tactile.row(3).unwrap(), &[6.0, 3.0, 0.0]);
        // |(6, 3, 0)| = 6.708 >= 5: contact; rows of zeros are not.
        assert!(p.in_contact(3, 0));
        assert!(!p.in_contact(0, 0));
        assert!((p.tactile_norm.row(3).unwrap()[0] - 45.0_f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn robot_subtracts_the_session_baseline_and_keeps_sign() {
        let s = spec(Embodiment::Robot, 100);
        let ep = episode(&s, vec![100.0, 98.0, 103.0, 101.0, 101.0, 101.0], Some(vec![100.0, 100.0, 100.0]));
        let p = process_episode(&s, &ep, &SignalConfig::default());
        assert_eq!(p.tactile.as_slice(), &[0.0, -2.0, 3.0, 1.0, 1.0, 1.0]);
        assert!(!p.in_contact(0, 0), "|(0, -2, 3)| = 3.6 < 5");
    }

    #[test]
    fn contact_threshold_is_inclusive() {
        let t = FrameArray::new(3, vec![3.0, 4.0, 0.0, 3.0, 3.9, 0.0]).unwrap();
        let (norms, contact) = contact_flags(&t, 3, 5.0);
        assert_eq!(norms.as_slice()[0], 5.0);
        assert_eq!(contact, vec![true, false]);
    }
}
