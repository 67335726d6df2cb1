//! Does the latent carry touch? On a held-out, force-labelled recording of the
//! encoder's embodiment (the benchmark's force-plate set, never used to train the
//! encoder):
//!
//! - reconstruction error of the encoder's decoder, in normalised units, and the
//!   share of the windows' variance it explains;
//! - the same small probe (MLP 2 x 64 ReLU) trained to recover the fingertip's
//!   contact force (L2, newtons) and contact (logistic) from the latent, and from
//!   the raw window it was computed from; several seeds, mean and std.
//!
//! Samples are every fingertip at every frame with a known force; the last
//! `test_share` of each episode's frames are the test set, the rest train the
//! probes.

use std::path::{Path, PathBuf};

use burn::tensor::{Tensor, TensorData};
use serde::{Deserialize, Serialize};
use tactalign_data::preprocess::{WindowIndex, Windows, process_episode, push_window};
use tactalign_data::recording::Dataset;

use crate::encoder::Encoder;
use crate::encoder::data::layout_of;
use crate::error::{ModelError, Result};
use crate::eval::{MeanStd, mean_std, mean_std_3};
use crate::norm::Standardizer;
use crate::probe::{ProbeConfig, ProbeLoss, fit_probe, predict};

/// How the encoder is evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EncoderEvalConfig {
    /// The probes.
    pub probe: ProbeConfig,
    /// Seeded probe runs per input.
    pub seeds: usize,
    /// Share of each episode's last frames used as the test set.
    pub test_share: f64,
}

/// Probe results for one kind of input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeScores {
    /// `latent` or `raw_window`.
    pub input: String,
    /// Features per sample.
    pub dim: usize,
    /// Test L1 error of the force probe per axis (Fx, Fy, Fz), newtons.
    pub force_l1: MeanStd<[f64; 3]>,
    /// Test accuracy of the contact probe.
    pub contact_accuracy: MeanStd<f64>,
}

/// `report/encoder_<embodiment>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EncoderReport {
    /// Whose encoder.
    pub embodiment: String,
    /// The held-out recording.
    pub dataset: PathBuf,
    /// The encoder's latent dimension.
    pub latent_dim: usize,
    /// Probe training samples.
    pub n_train: usize,
    /// Test samples.
    pub n_test: usize,
    /// Mean squared reconstruction error on the test windows, normalised units.
    pub recon_mse: f64,
    /// Variance of each window value across the test windows, averaged over the
    /// window's values, normalised units.
    pub window_variance: f64,
    /// `1 - recon_mse / window_variance`.
    pub recon_explained: f64,
    /// Share of test samples in contact (the accuracy of always guessing the
    /// majority class is `max(rate, 1 - rate)`).
    pub contact_rate: f64,
    /// Mean test force magnitude, newtons (the scale of the force errors).
    pub mean_force_n: f64,
    /// Probe on the latent, then on the raw window.
    pub probes: Vec<ProbeScores>,
    /// Seeds per probe.
    pub seeds: usize,
}

/// Samples of a force-labelled recording: windows, forces and contact flags.
pub(crate) struct Samples {
    /// Every fingertip at every frame with a known force.
    pub windows: Windows,
    /// `(N, 3)` ground-truth force, newtons.
    pub force: Vec<f32>,
    /// `(N,)` post-processed contact flag, 0 or 1.
    pub contact: Vec<f32>,
    /// `(N,)` whether the sample is in the test split.
    pub test: Vec<bool>,
}

pub(crate) fn samples(encoder: &Encoder, dataset: &Dataset, path: &Path, test_share: f64) -> Result<Samples> {
    let spec = dataset.spec();
    let layout = layout_of(spec);
    encoder.check_sensor(spec, path)?;
    let per_finger = layout.taxels * 3;
    let fingers = spec.sensor.fingers.len();
    let mut out =
        Samples { windows: Windows::new(layout.frames, per_finger), force: vec![], contact: vec![], test: vec![] };
    for (e, episode) in dataset.episodes().iter().enumerate() {
        let processed = process_episode(spec, episode, &encoder.spec.signal);
        let force = &episode.columns().force;
        let frames = processed.len();
        let first_test = frames - ((test_share * frames as f64).round() as usize).min(frames);
        for t in 0..frames {
            let Some(row) = force.row(t) else { continue };
            for k in 0..fingers {
                let f = &row[3 * k..3 * k + 3];
                if f.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                push_window(&processed.tactile, per_finger, k, t, layout.frames, &mut out.windows.values);
                out.windows.index.push(WindowIndex { episode: e as u32, frame: t as u32, finger: k as u8 });
                out.force.extend_from_slice(f);
                out.contact.push(f32::from(u8::from(processed.in_contact(t, k))));
                out.test.push(t >= first_test);
            }
        }
    }
    if !out.test.iter().any(|&t| t) || out.test.iter().all(|&t| t) {
        return Err(ModelError::Input {
            reason: "observation.force: too few frames with known force for a train/test split".into(),
            path: path.into(),
        });
    }
    Ok(out)
}

/// Rows of `(N, width)` values where `keep[i]`.
pub(crate) fn rows(values: &[f32], width: usize, keep: &[bool], want: bool) -> Vec<f32> {
    values.chunks_exact(width).zip(keep).filter(|(_, k)| **k == want).flat_map(|(r, _)| r.iter().copied()).collect()
}

/// Mean absolute error per axis between `(N, 3)` predictions and targets.
pub(crate) fn l1_per_axis(pred: &[f32], target: &[f32]) -> [f64; 3] {
    let mut l1 = [0.0; 3];
    for (p, t) in pred.chunks_exact(3).zip(target.chunks_exact(3)) {
        for a in 0..3 {
            l1[a] += f64::from((p[a] - t[a]).abs());
        }
    }
    l1.map(|v| v / (target.len() / 3).max(1) as f64)
}

/// Evaluates `encoder` on the force-labelled recording read from
/// `dataset_path`; probes are trained under `work` (replaced if present).
pub fn evaluate_encoder(
    encoder: &Encoder,
    dataset: &Dataset,
    dataset_path: &Path,
    cfg: &EncoderEvalConfig,
    work: &Path,
) -> Result<EncoderReport> {
    let device = encoder.device();
    let s = samples(encoder, dataset, dataset_path, cfg.test_share)?;
    let width = s.windows.frames * s.windows.per_finger;
    let d = encoder.latent_dim();
    let latents = encoder.encode_windows(&s.windows);

    // Reconstruction on the test windows, with the trained decoder.
    let test_windows = encoder.norm.apply(&rows(&s.windows.values, width, &s.test, true));
    let n_test = test_windows.len() / width;
    let x = Tensor::<2>::from_data(TensorData::new(test_windows.clone(), [n_test, width]), device);
    let recon: Vec<f32> = encoder.jepa().reconstruct(x).into_data().iter::<f32>().collect();
    let recon_mse =
        recon.iter().zip(&test_windows).map(|(r, x)| f64::from(r - x).powi(2)).sum::<f64>() / test_windows.len() as f64;
    // Variance of each window value across the test windows, averaged.
    let mut window_variance = 0.0;
    for j in 0..width {
        let column = test_windows.iter().skip(j).step_by(width).map(|&v| f64::from(v));
        let (sum, sq) = column.fold((0.0, 0.0), |(s, q), v| (s + v, q + v * v));
        let mean = sum / n_test as f64;
        window_variance += (sq / n_test as f64 - mean * mean).max(0.0) / width as f64;
    }

    // Probes: the latent, then the raw (normalised) window.
    let raw = encoder.norm.apply(&s.windows.values);
    let inputs = [("latent", latents, d), ("raw_window", raw, width)];
    let force_train = rows(&s.force, 3, &s.test, false);
    let force_test = rows(&s.force, 3, &s.test, true);
    let contact_train = rows(&s.contact, 1, &s.test, false);
    let contact_test = rows(&s.contact, 1, &s.test, true);
    if work.exists() {
        std::fs::remove_dir_all(work).map_err(ModelError::io("removing", work))?;
    }
    let mut probes = Vec::new();
    for (name, features, dim) in inputs {
        let standardizer = Standardizer::fit(&rows(&features, dim, &s.test, false), dim, 1e-6);
        let x_train = standardizer.apply(&rows(&features, dim, &s.test, false));
        let x_test = standardizer.apply(&rows(&features, dim, &s.test, true));
        let mut force_runs = Vec::new();
        let mut contact_runs = Vec::new();
        for seed in 0..cfg.seeds {
            let train_probe = |targets: &[f32], outputs: usize, loss: ProbeLoss, tag: &str| -> Result<Vec<f32>> {
                let run = work.join(format!("{name}_{tag}_seed{seed}"));
                let data = [x_train.clone(), targets.to_vec()];
                let probe = fit_probe(&cfg.probe, dim, outputs, loss, data, seed as u64, &run, device)?;
                Ok(predict(&probe, &x_test, dim, device))
            };
            let pred = train_probe(&force_train, 3, ProbeLoss::L2, "force")?;
            force_runs.push(l1_per_axis(&pred, &force_test));
            let logits = train_probe(&contact_train, 1, ProbeLoss::Logistic, "contact")?;
            let correct = logits.iter().zip(&contact_test).filter(|(z, y)| (**z > 0.0) == (**y > 0.5)).count();
            contact_runs.push(correct as f64 / contact_test.len() as f64);
        }
        probes.push(ProbeScores {
            input: name.into(),
            dim,
            force_l1: mean_std_3(&force_runs),
            contact_accuracy: mean_std(&contact_runs),
        });
    }
    let n = force_test.len() / 3;
    Ok(EncoderReport {
        embodiment: encoder.spec.embodiment.to_string(),
        dataset: dataset_path.into(),
        latent_dim: d,
        n_train: s.test.len() - n,
        n_test: n,
        recon_mse,
        window_variance,
        recon_explained: 1.0 - recon_mse / window_variance.max(1e-12),
        contact_rate: contact_test.iter().map(|&c| f64::from(c)).sum::<f64>() / n.max(1) as f64,
        mean_force_n: force_test
            .chunks_exact(3)
            .map(|f| f.iter().map(|v| f64::from(v * v)).sum::<f64>().sqrt())
            .sum::<f64>()
            / n.max(1) as f64,
        probes,
        seeds: cfg.seeds,
    })
}
