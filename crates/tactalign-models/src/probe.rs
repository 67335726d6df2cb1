//! A small MLP probe on frozen features: the force decoder of the paper's
//! force-estimation study (App. "Force Decoder": two hidden layers of 64 units,
//! ReLU, L2 loss) and the contact probe of the encoder report.
//!
//! Features are standardised ([`crate::norm::Standardizer`]) with the training
//! set's statistics.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Tensor, TensorData};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tactalign_data::Preset;

use crate::error::{ModelError, Result};
use crate::train::{Batches, Objective, StepOutput, TrainConfig, gather_rows};

/// What a probe regresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbeLoss {
    /// Real targets, squared error.
    L2,
    /// Targets in {0, 1}, logistic loss on the output logit.
    Logistic,
}

/// Probe size and training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeConfig {
    /// Width of each hidden layer (paper: 64).
    pub hidden: usize,
    /// Hidden layers (paper: 2).
    pub layers: usize,
    /// Optimisation.
    pub train: TrainConfig,
}

impl ProbeConfig {
    /// The named preset. `paper` is the paper's schedule (lr 1e-4, 100k steps);
    /// `default` reaches the same loss in far fewer steps with a larger rate.
    pub fn preset(preset: Preset) -> Self {
        let train = TrainConfig {
            steps: 3000,
            batch_size: 256,
            lr: 1e-3,
            min_lr: 1e-5,
            warmup_steps: 100,
            weight_decay: 0.0,
            grad_clip_norm: None,
            log_every: 50,
            valid_every: 0,
            save_every: 3000,
            ..TrainConfig::default()
        };
        let train = match preset {
            Preset::Tiny => TrainConfig { steps: 30, warmup_steps: 3, log_every: 10, save_every: 30, ..train },
            Preset::Default => train,
            Preset::Paper => TrainConfig { steps: 100_000, lr: 1e-4, warmup_steps: 1000, save_every: 100_000, ..train },
        };
        Self { hidden: 64, layers: 2, train }
    }
}

/// The probe network.
#[derive(Module, Debug)]
pub struct Probe {
    /// Hidden layers, then the output layer.
    pub layers: Vec<Linear>,
    /// Activation.
    pub act: Relu,
    #[module(skip)]
    loss: ProbeLoss,
}

impl Probe {
    /// A fresh probe from `inputs` features to `outputs` targets.
    pub fn new(cfg: &ProbeConfig, inputs: usize, outputs: usize, loss: ProbeLoss, device: &Device) -> Self {
        let mut widths = vec![inputs];
        widths.extend(std::iter::repeat_n(cfg.hidden, cfg.layers));
        widths.push(outputs);
        let layers = widths.windows(2).map(|w| LinearConfig::new(w[0], w[1]).init(device)).collect();
        Self { layers, act: Relu::new(), loss }
    }

    /// # Shapes
    /// - `x`: `(B, inputs)`, standardised
    /// - output: `(B, outputs)` (logits for [`ProbeLoss::Logistic`])
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len().saturating_sub(1);
        self.layers.iter().enumerate().fold(x, |h, (i, layer)| {
            let h = layer.forward(h);
            if i < last { self.act.forward(h) } else { h }
        })
    }
}

/// Features and targets of one batch.
pub struct ProbeBatch {
    /// `(B, inputs)`.
    pub x: Tensor<2>,
    /// `(B, outputs)`.
    pub y: Tensor<2>,
}

impl Objective for Probe {
    type Batch = ProbeBatch;

    fn forward_loss(&self, batch: ProbeBatch, _rng: &mut ChaCha8Rng) -> StepOutput {
        let out = self.forward(batch.x);
        let loss = match self.loss {
            ProbeLoss::L2 => (out - batch.y).square().mean(),
            // log(1 + e^z) - y z, the logistic loss on logits.
            ProbeLoss::Logistic => (softplus(out.clone(), 1.0) - out * batch.y).mean(),
        };
        StepOutput { loss, parts: Vec::new() }
    }
}

/// Standardised features with targets, `(N, inputs)` and `(N, outputs)`.
#[derive(Debug, Clone)]
pub struct ProbeData {
    /// Features per row.
    pub inputs: usize,
    /// Targets per row.
    pub outputs: usize,
    /// `(N, inputs)`.
    pub x: Vec<f32>,
    /// `(N, outputs)`.
    pub y: Vec<f32>,
}

impl ProbeData {
    /// Checks that `x` and `y` have the same number of rows.
    pub fn new(inputs: usize, outputs: usize, x: Vec<f32>, y: Vec<f32>) -> Result<Self> {
        if inputs == 0 || outputs == 0 || !x.len().is_multiple_of(inputs) || y.len() != x.len() / inputs * outputs {
            return Err(ModelError::config(
                "probe data",
                format!("{} features / {} targets", x.len(), y.len()),
                format!("must be whole rows of {inputs} features and {outputs} targets"),
            ));
        }
        Ok(Self { inputs, outputs, x, y })
    }
}

impl Batches for ProbeData {
    type Batch = ProbeBatch;

    fn len(&self) -> usize {
        self.x.len() / self.inputs
    }

    fn batch(&self, indices: &[usize], device: &Device) -> ProbeBatch {
        ProbeBatch {
            x: gather_rows(&self.x, self.inputs, indices, device),
            y: gather_rows(&self.y, self.outputs, indices, device),
        }
    }
}

/// Trains a fresh probe with seed `seed` on standardised `(N, inputs)` features
/// `x` and `(N, outputs)` targets `y`; its run directory is `run`.
#[allow(clippy::too_many_arguments)]
pub fn fit_probe(
    cfg: &ProbeConfig,
    inputs: usize,
    outputs: usize,
    loss: ProbeLoss,
    [x, y]: [Vec<f32>; 2],
    seed: u64,
    run: &std::path::Path,
    device: &Device,
) -> Result<Probe> {
    let mut cfg = cfg.clone();
    cfg.train.seed = seed;
    let train_device = device.clone().autodiff();
    train_device.seed(seed);
    let data = ProbeData::new(inputs, outputs, x, y)?;
    let probe = Probe::new(&cfg, inputs, outputs, loss, &train_device);
    Ok(crate::train::fit(probe, &data, None, &Default::default(), &cfg.train, run, false)?.valid())
}

/// Outputs of `probe` for standardised `(N, inputs)` features, `(N, outputs)`.
pub fn predict(probe: &Probe, x: &[f32], inputs: usize, device: &Device) -> Vec<f32> {
    let mut out = Vec::new();
    for chunk in x.chunks(4096 * inputs.max(1)) {
        let rows = chunk.len() / inputs.max(1);
        let t = Tensor::<2>::from_data(TensorData::new(chunk.to_vec(), [rows, inputs]), device);
        out.extend(probe.forward(t).into_data().iter::<f32>());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::fit;

    #[test]
    fn probe_fits_a_linear_map() {
        let device = Device::flex().autodiff();
        device.seed(0);
        // y = 2 x0 - x1 on a grid.
        let x: Vec<f32> = (0..200).flat_map(|i| [(i % 20) as f32 / 10.0 - 1.0, (i / 20) as f32 / 5.0 - 1.0]).collect();
        let y: Vec<f32> = x.chunks(2).map(|r| 2.0 * r[0] - r[1]).collect();
        let data = ProbeData::new(2, 1, x.clone(), y.clone()).unwrap();
        let mut cfg = ProbeConfig::preset(Preset::Default);
        cfg.train.steps = 400;
        cfg.train.save_every = 400;
        let dir = tempfile::tempdir().unwrap();
        let probe = Probe::new(&cfg, 2, 1, ProbeLoss::L2, &device);
        let probe = fit(probe, &data, None, &Default::default(), &cfg.train, dir.path(), false).unwrap().valid();
        let pred = predict(&probe, &x, 2, &device.inner());
        let mae = pred.iter().zip(&y).map(|(p, t)| (p - t).abs()).sum::<f32>() / y.len() as f32;
        assert!(mae < 0.05, "mean absolute error {mae}");
    }
}
