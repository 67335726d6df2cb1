//! Training windows for an encoder: cut from post-processed recordings,
//! normalised per channel, split by time into training and validation.

use std::path::PathBuf;

use burn::tensor::{Device, Tensor};
use tactalign_data::lerobot::read_dataset;
use tactalign_data::preprocess::{SignalConfig, Windows, process_episode, push_window, window_frames};
use tactalign_data::recording::{Dataset, DatasetSpec, Embodiment};

use crate::encoder::tokens::TokenLayout;
use crate::error::{ModelError, Result};
use crate::norm::Standardizer;
use crate::train::{Batches, gather_rows};

/// File name of the normalisation statistics in `pretrained_model/`.
pub const NORMALIZATION_FILE: &str = "normalization.json";

/// Smallest standard deviation used to normalise a channel, in counts (the
/// sensors' resolution): a channel that never moves is not blown up.
pub const MIN_STD_COUNTS: f32 = 1.0;

/// Per-channel statistics of post-processed windows: channel `c` of `n * 3`
/// (taxel-major, then axis) is normalised as `(v - mean[c]) / std[c]` at every
/// frame; std at least [`MIN_STD_COUNTS`].
pub type WindowNorm = Standardizer;

/// Statistics of `windows` (every frame of every window).
pub fn fit_window_norm(windows: &Windows) -> WindowNorm {
    Standardizer::fit(&windows.values, windows.per_finger, MIN_STD_COUNTS)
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
                let differs = if *embodiment != spec.embodiment {
                    Some(format!("tactalign.embodiment is {}, the first dataset's {embodiment}", spec.embodiment))
                } else if *fps != spec.fps {
                    Some(format!("fps is {}, the first dataset's {fps}", spec.fps))
                } else {
                    layout.difference(l).map(|d| format!("{d} (the first dataset's)"))
                };
                if let Some(differs) = differs {
                    return Err(ModelError::Input {
                        reason: format!("meta/info.json: {differs}; one encoder reads one sensor"),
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
    WindowSet { width: windows.frames * windows.per_finger, values: norm.apply(&windows.values) }
}
