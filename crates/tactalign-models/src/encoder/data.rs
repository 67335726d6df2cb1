//! Training windows for an encoder: cut from post-processed recordings,
//! normalised per channel, split by time into training and validation.

use std::path::PathBuf;

use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use tactalign_data::lerobot::read_dataset;
use tactalign_data::preprocess::{SignalConfig, Windows, process_episode, push_window, window_frames};
use tactalign_data::recording::{Dataset, DatasetSpec, Embodiment};

use crate::encoder::tokens::TokenLayout;
use crate::error::{ModelError, Result};
use crate::train::{Batches, gather_rows};

/// File name of the normalisation statistics in `pretrained_model/`.
pub const NORMALIZATION_FILE: &str = "normalization.json";

/// Smallest standard deviation used to normalise a channel, in counts (the
/// sensors' resolution): a channel that never moves is not blown up.
const MIN_STD_COUNTS: f32 = 1.0;

/// Per-channel statistics of post-processed windows: channel `c` of `n * 3`
/// (taxel-major, then axis) is normalised as `(v - mean[c]) / std[c]` at every
/// frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowNorm {
    /// Mean per channel, counts.
    pub mean: Vec<f32>,
    /// Standard deviation per channel, counts (at least 1).
    pub std: Vec<f32>,
}

impl WindowNorm {
    /// Statistics of `windows` (every frame of every window).
    pub fn fit(windows: &Windows) -> Self {
        let c = windows.per_finger.max(1);
        let mut sum = vec![0.0_f64; c];
        let mut sq = vec![0.0_f64; c];
        for frame in windows.values.chunks_exact(c) {
            for ((s, q), &v) in sum.iter_mut().zip(&mut sq).zip(frame) {
                *s += f64::from(v);
                *q += f64::from(v) * f64::from(v);
            }
        }
        let count = (windows.values.len() / c).max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / count - m * m).max(0.0).sqrt() as f32).max(MIN_STD_COUNTS))
            .collect();
        Self { mean: mean.into_iter().map(|m| m as f32).collect(), std }
    }

    /// Normalises `values` (whole frames of `n * 3` channels) in place.
    pub fn apply(&self, values: &mut [f32]) {
        for frame in values.chunks_exact_mut(self.mean.len().max(1)) {
            for ((v, m), s) in frame.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }
}

/// Normalised windows, `(N, W * n * 3)` row-major, handed out as `(B, W * n * 3)`
/// tensors.
#[derive(Debug, Clone, Default)]
pub struct WindowSet {
    /// Values per window.
    pub width: usize,
    /// `(N, width)` values.
    pub values: Vec<f32>,
}

impl Batches for WindowSet {
    type Batch = Tensor<2>;

    fn len(&self) -> usize {
        self.values.len() / self.width.max(1)
    }

    fn batch(&self, indices: &[usize], device: &Device) -> Tensor<2> {
        gather_rows(&self.values, self.width, indices, device)
    }
}

/// Datasets read for one embodiment's encoder, checked to share one sensor.
pub struct Recordings {
    /// The embodiment.
    pub embodiment: Embodiment,
    /// The sensor's window layout.
    pub layout: TokenLayout,
    /// `(path, dataset)` in the order given.
    pub datasets: Vec<(PathBuf, Dataset)>,
}

/// The window layout of a dataset's sensor.
pub fn layout_of(spec: &DatasetSpec) -> TokenLayout {
    TokenLayout {
        frames: window_frames(spec.fps),
        taxels: spec.sensor.taxel_pos_in_fingertip_m.len(),
        taxel_pos_in_fingertip_m: spec.sensor.taxel_pos_in_fingertip_m.clone(),
    }
}

/// Reads `paths`, refusing a mix of embodiments or sensors.
pub fn read_recordings(paths: &[PathBuf]) -> Result<Recordings> {
    let mut datasets = Vec::with_capacity(paths.len());
    let mut first: Option<(Embodiment, TokenLayout, u32)> = None;
    for path in paths {
        let dataset = read_dataset(path)?;
        let spec = dataset.spec();
        let layout = layout_of(spec);
        match &first {
            None => first = Some((spec.embodiment, layout, spec.fps)),
            Some((embodiment, l, fps)) => {
                if *embodiment != spec.embodiment || *l != layout || *fps != spec.fps {
                    return Err(ModelError::Input {
                        reason: format!(
                            "meta/info.json: tactalign.embodiment {} / sensor / fps {} differ from the first dataset's ({} / fps {fps})",
                            spec.embodiment.name(),
                            spec.fps,
                            embodiment.name()
                        ),
                        path: path.clone(),
                    });
                }
            }
        }
        datasets.push((path.clone(), dataset));
    }
    let Some((embodiment, layout, _)) = first else {
        return Err(ModelError::Input { reason: "no datasets given".into(), path: PathBuf::new() });
    };
    Ok(Recordings { embodiment, layout, datasets })
}

/// Windows of every fingertip every `stride_secs`, split by time: windows ending
/// in the last `valid_share` of each episode's frames go to validation.
pub fn split_windows(
    rec: &Recordings,
    signal: &SignalConfig,
    stride_secs: f64,
    valid_share: f64,
) -> (Windows, Windows) {
    let per_finger = rec.layout.taxels * 3;
    let w = rec.layout.frames;
    let mut train = Windows::new(w, per_finger);
    let mut valid = Windows::new(w, per_finger);
    for (_, dataset) in &rec.datasets {
        let spec = dataset.spec();
        let stride = ((stride_secs * f64::from(spec.fps)).round() as usize).max(1);
        for (e, episode) in dataset.episodes().iter().enumerate() {
            let processed = process_episode(spec, episode, signal);
            let frames = processed.len();
            let first_valid = frames - ((valid_share * frames as f64).round() as usize).min(frames);
            let fingers = spec.sensor.fingers.len();
            for t in (0..frames).step_by(stride) {
                let set = if t >= first_valid { &mut valid } else { &mut train };
                for k in 0..fingers {
                    push_window(&processed.tactile, per_finger, k, t, w, &mut set.values);
                    set.index.push(tactalign_data::preprocess::WindowIndex {
                        episode: e as u32,
                        frame: t as u32,
                        finger: k as u8,
                    });
                }
            }
        }
    }
    (train, valid)
}

/// Normalised copy of `windows` as a [`WindowSet`].
pub fn window_set(windows: &Windows, norm: &WindowNorm) -> WindowSet {
    let mut values = windows.values.clone();
    norm.apply(&mut values);
    WindowSet { width: windows.frames * windows.per_finger, values }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_is_per_channel_with_a_floor() {
        let mut w = Windows::new(1, 2);
        // Channel 0 alternates 0 and 4 (mean 2, std 2); channel 1 is constant.
        w.values = vec![0.0, 7.0, 4.0, 7.0];
        let norm = WindowNorm::fit(&w);
        assert_eq!(norm.mean, vec![2.0, 7.0]);
        assert_eq!(norm.std, vec![2.0, 1.0]);
        let mut v = vec![4.0, 8.0];
        norm.apply(&mut v);
        assert_eq!(v, vec![1.0, 1.0]);
    }
}
