//! Tactile self-supervised encoders, one per embodiment (SPEC 1.3; paper Sec.
//! "Tactile Self-supervised Learning").
//!
//! - [`tokens`]: window to tokens (taxels for the skin, frame x axis for the glove);
//! - [`model`]: transformer and cross-attention pooling to the latent `d`;
//! - [`jepa`]: the self-supervised objective (masked latent prediction with an EMA
//!   target, plus reconstruction);
//! - [`data`]: training windows and their normalisation.
//!
//! Stages: [`train_encoder`] (recordings in, checkpoints out) and
//! [`Encoder::encode_dataset`] (a recording in, [`Latents`] out).

mod config;
pub mod data;
pub mod jepa;
pub mod model;
pub mod tokens;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
pub use config::EncoderConfig;
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tactalign_data::preprocess::{SignalConfig, Windows, process_episode};
use tactalign_data::recording::{Dataset, DatasetSpec, Embodiment, Finger};

use crate::checkpoint::{self, Artifacts, CONFIG_FILE, WEIGHTS_FILE};
use crate::encoder::data::{
    NORMALIZATION_FILE, WindowNorm, fit_window_norm, layout_of, read_recordings, split_windows, window_set,
};
use crate::encoder::jepa::Jepa;
use crate::encoder::model::TactileEncoder;
use crate::encoder::tokens::TokenLayout;
use crate::error::{ModelError, Result};
use crate::fs::read_json;
use crate::latents::Latents;
use crate::progress::progress_bar;
use crate::train::fit;

/// Windows per forward pass when encoding.
const ENCODE_BATCH: usize = 1024;

/// An encoder checkpoint's `config.json`: the config and everything needed to
/// apply the encoder to new recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderSpec {
    /// Whose sensor it encodes.
    pub embodiment: Embodiment,
    /// Fingertips, in the sensor's order.
    pub fingers: Vec<Finger>,
    /// Window shape and taxel positions.
    pub layout: TokenLayout,
    /// Post-processing applied before windowing.
    pub signal: SignalConfig,
    /// The recordings it was trained on, relative to the run directory
    /// ([`crate::fs::relative_to`]; an earlier build recorded them as given), so
    /// that a run moved together with them resumes: [`resume_spec`] resolves them.
    pub datasets: Vec<PathBuf>,
    /// Model and training config.
    pub encoder: EncoderConfig,
}

impl EncoderSpec {
    /// An untrained encoder's spec for recordings like `data` (benchmarks and
    /// tests).
    pub fn untrained(data: &DatasetSpec, encoder: EncoderConfig) -> Self {
        Self {
            embodiment: data.embodiment,
            fingers: data.sensor.fingers.clone(),
            layout: layout_of(data),
            signal: SignalConfig::default(),
            datasets: Vec::new(),
            encoder,
        }
    }
}

/// Trains the encoder of the embodiment recorded in `datasets` (play and
/// alignment recordings of one embodiment), writing checkpoints under `run`.
/// With `resume`, continues the run from its last checkpoint; the config must
/// then be the checkpoint's (see [`resume_spec`]).
pub fn train_encoder(
    datasets: &[PathBuf],
    cfg: &EncoderConfig,
    run: &Path,
    resume: bool,
    device: &Device,
) -> Result<Encoder> {
    cfg.validate()?;
    let rec = read_recordings(datasets)?;
    let signal = SignalConfig::default();
    let (train, valid) = split_windows(&rec, &signal, cfg.stride_secs, cfg.valid_share);
    if train.is_empty() {
        return Err(ModelError::Input {
            reason: "no training windows in these recordings".into(),
            path: datasets.first().cloned().unwrap_or_default(),
        });
    }
    let norm = fit_window_norm(&train);
    let fingers = rec.datasets.first().map(|(_, d)| d.spec().sensor.fingers.clone()).unwrap_or_default();
    let spec = EncoderSpec {
        embodiment: rec.embodiment,
        fingers,
        layout: rec.layout.clone(),
        signal,
        datasets: datasets.iter().map(|d| crate::fs::relative_to(d, run)).collect(),
        encoder: cfg.clone(),
    };
    if resume {
        let mut saved = resume_spec(run)?;
        saved.datasets = saved.datasets.iter().map(|d| crate::fs::relative_to(d, run)).collect();
        checkpoint::check_resumable(&saved, &spec, &checkpoint::last_config(run)?)?;
    }
    let artifacts = Artifacts {
        config: serde_json::to_value(&spec).map_err(|source| ModelError::Json { source, path: run.into() })?,
        files: vec![(
            NORMALIZATION_FILE.into(),
            serde_json::to_vec_pretty(&norm).map_err(|source| ModelError::Json { source, path: run.into() })?,
        )],
    };
    let device = device.clone().autodiff();
    device.seed(cfg.train.seed);
    let model = Jepa::new(cfg, &rec.layout, &device);
    let valid = (!valid.is_empty()).then(|| window_set(&valid, &norm));
    let model = fit(model, &window_set(&train, &norm), valid.as_ref(), &artifacts, &cfg.train, run, resume)?;
    Ok(Encoder { spec, norm, model: model.valid(), device: device.inner() })
}

/// The spec in the last checkpoint of `run`, to resume it with: its recordings
/// where they lie now, seen from the current directory.
pub fn resume_spec(run: &Path) -> Result<EncoderSpec> {
    let mut spec: EncoderSpec = read_json(&checkpoint::last_config(run)?)?;
    spec.datasets = spec.datasets.iter().map(|d| crate::fs::resolve_recorded(d, run)).collect();
    Ok(spec)
}

/// The spec of the first recording the encoder at `path` (anything
/// [`Encoder::load`] takes) was trained on: the frame rate and sensor layout of
/// the embodiment it encodes, for a policy of a task without demonstrations of
/// that embodiment. Only the recording's `meta/info.json` is read.
pub fn recording_spec(path: &Path) -> Result<DatasetSpec> {
    let dir = checkpoint::resolve_pretrained(path)?;
    let config = dir.join(CONFIG_FILE);
    let spec: EncoderSpec = read_json(&config)?;
    let Some(first) = spec.datasets.first() else {
        return Err(ModelError::Input {
            reason: "datasets: the encoder names no recording, so its sensor's frame rate is unknown".into(),
            path: config,
        });
    };
    let recording = crate::fs::resolve_recorded(first, &checkpoint::run_of(&dir));
    tactalign_data::lerobot::read_spec(&recording).map_err(|err| ModelError::Input {
        reason: format!("datasets[0] ({}), whose frame rate and sensor the policy needs: {err}", first.display()),
        path: config,
    })
}

/// A trained encoder, ready for inference.
#[derive(Debug)]
pub struct Encoder {
    /// What it encodes and how it was trained.
    pub spec: EncoderSpec,
    /// Window normalisation.
    pub norm: WindowNorm,
    model: Jepa,
    device: Device,
}

impl Encoder {
    /// Loads the encoder that `path` names: a run directory (its last checkpoint), a
    /// checkpoint directory or a `pretrained_model` directory.
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        let dir = checkpoint::resolve_pretrained(path)?;
        let spec: EncoderSpec = read_json(&dir.join(CONFIG_FILE))?;
        spec.encoder.validate()?;
        let norm: WindowNorm = read_json(&dir.join(NORMALIZATION_FILE))?;
        norm.check(spec.layout.taxels * 3, "window normalisation", &dir.join(NORMALIZATION_FILE))?;
        let encoder = Self::init(spec, norm, device);
        let model = checkpoint::load_weights(encoder.model, &dir.join(WEIGHTS_FILE))?;
        Ok(Self { model, ..encoder })
    }

    /// An encoder of `spec` with freshly initialised weights (for latency
    /// benchmarks and tests; [`Self::load`] for a trained one).
    pub fn init(spec: EncoderSpec, norm: WindowNorm, device: &Device) -> Self {
        let model = Jepa::new(&spec.encoder, &spec.layout, device);
        Self { spec, norm, model, device: device.clone() }
    }

    /// `d`.
    pub fn latent_dim(&self) -> usize {
        self.spec.encoder.latent_dim
    }

    /// The encoder network (inference copy).
    pub fn network(&self) -> &TactileEncoder {
        &self.model.online
    }

    /// The encoder with its self-supervised heads (the reconstruction decoder).
    pub fn jepa(&self) -> &Jepa {
        &self.model
    }

    /// The device it runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Latents of post-processed windows, `(N, d)` row-major, in chunks of
    /// `ENCODE_BATCH` windows on every core. Each chunk is encoded on its own,
    /// so the result does not depend on the number of cores. A single chunk
    /// (the policy's real-time step) stays on the calling thread.
    pub fn encode_windows(&self, windows: &Windows) -> Vec<f32> {
        self.encode_counted(windows, &ProgressBar::hidden())
    }

    /// [`Self::encode_windows`], counting the windows on `bar`.
    fn encode_counted(&self, windows: &Windows, bar: &ProgressBar) -> Vec<f32> {
        let width = (windows.frames * windows.per_finger).max(1);
        let encode = |chunk: &[f32]| -> Vec<f32> {
            let x = Tensor::<2>::from_data(
                TensorData::new(self.norm.apply(chunk), [chunk.len() / width, width]),
                &self.device,
            );
            let out = self.model.online.forward(x).into_data().iter::<f32>().collect();
            bar.inc((chunk.len() / width) as u64);
            out
        };
        let chunk_len = ENCODE_BATCH * width;
        if windows.values.len() <= chunk_len {
            return encode(&windows.values);
        }
        windows.values.par_chunks(chunk_len).map(encode).collect::<Vec<_>>().concat()
    }

    /// Refuses a dataset (read from `path`) of another embodiment or sensor than
    /// the encoder was trained on, naming what differs.
    pub fn check_sensor(&self, spec: &DatasetSpec, path: &Path) -> Result<()> {
        let differs = if spec.embodiment != self.spec.embodiment {
            Some(format!("tactalign.embodiment is {}, the encoder's {}", spec.embodiment, self.spec.embodiment))
        } else {
            layout_of(spec).difference(&self.spec.layout).map(|d| format!("{d} (the encoder's)"))
        };
        match differs {
            Some(differs) => Err(ModelError::Input { reason: format!("meta/info.json: {differs}"), path: path.into() }),
            None => Ok(()),
        }
    }

    /// Latents of every fingertip at every frame of `dataset` (read from `path`).
    pub fn encode_dataset(&self, dataset: &Dataset, path: &Path) -> Result<Latents> {
        let spec = dataset.spec();
        let layout = layout_of(spec);
        self.check_sensor(spec, path)?;
        let mut windows = Windows::new(layout.frames, layout.taxels * 3);
        for (e, episode) in dataset.episodes().iter().enumerate() {
            let processed = process_episode(spec, episode, &self.spec.signal);
            windows.push_episode(e as u32, &processed.tactile, 1);
        }
        let bar = progress_bar(windows.index.len(), "encode", "windows");
        let values = self.encode_counted(&windows, &bar);
        bar.finish_and_clear();
        let fingers: Vec<&str> = spec.sensor.fingers.iter().map(|f| f.name()).collect();
        let metadata = HashMap::from([
            ("embodiment".to_string(), spec.embodiment.name().to_string()),
            ("fingers".to_string(), fingers.join(",")),
            ("dataset".to_string(), path.display().to_string()),
        ]);
        Ok(Latents { dim: self.latent_dim(), values, index: windows.index, metadata })
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use tactalign_data::preset::Preset;
    use tactalign_data::recording::SensorLayout;

    use super::*;
    use crate::norm::Standardizer;

    #[test]
    fn encoding_many_windows_at_once_equals_encoding_them_in_parts() {
        // 2,500 glove windows: three chunks, encoded side by side where there are cores.
        let embodiment = Embodiment::Human;
        let data = DatasetSpec {
            embodiment,
            fps: embodiment.default_fps(),
            sensor: SensorLayout::glove(),
            action_names: Vec::new(),
        };
        let spec = EncoderSpec::untrained(&data, EncoderConfig::preset(Preset::Tiny));
        let (frames, channels) = (spec.layout.frames, spec.layout.taxels * 3);
        let width = frames * channels;
        let norm = Standardizer { mean: vec![0.5; channels], std: vec![2.0; channels] };
        let encoder = Encoder::init(spec, norm, &Device::flex());
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut windows = Windows::new(frames, channels);
        windows.values = (0..2500 * width).map(|_| rng.random_range(-3.0f32..3.0)).collect();
        let part = |values: &[f32]| {
            encoder.encode_windows(&Windows { values: values.to_vec(), ..Windows::new(frames, channels) })
        };
        let (first, rest) = windows.values.split_at(ENCODE_BATCH * width);
        assert_eq!(encoder.encode_windows(&windows), [part(first), part(rest)].concat());
    }
}
