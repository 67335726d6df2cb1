//! [`fit`]: the loop itself.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::{self, Artifacts, METRICS_FILE};
use crate::error::{ModelError, Result};
use crate::fs::{create_dir, write_atomic};
use crate::fused::FusedAdamW;
use crate::progress::progress_bar;
use crate::train::{TrainConfig, lr_at};

/// The loss of one batch and its named parts for the log.
pub struct StepOutput {
    /// Scalar loss to minimise, shape `[1]`.
    pub loss: Tensor<1>,
    /// Named parts of the loss (or other scalars), each `[1]`; read only when logged.
    pub parts: Vec<(&'static str, Tensor<1>)>,
}

/// A model that can be trained by [`fit`].
pub trait Objective: Module + Sized {
    /// What one step consumes.
    type Batch;

    /// Loss of `batch`. Every random choice (masks, noise, time samples) must come
    /// from `rng`, so that a step is reproducible.
    fn forward_loss(&self, batch: Self::Batch, rng: &mut ChaCha8Rng) -> StepOutput;

    /// Runs after every optimizer step with the share of training done (`(0, 1]`);
    /// EMA teachers update here.
    fn after_step(self, _progress: f64) -> Self {
        self
    }
}

/// A training or validation set that hands out batches by sample index.
pub trait Batches {
    /// What one step consumes.
    type Batch;

    /// Number of samples.
    fn len(&self) -> usize;

    /// True when there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples at `indices`, as tensors on `device`.
    fn batch(&self, indices: &[usize], device: &Device) -> Self::Batch;
}

/// The rows `indices` of `(N, width)` row-major `values` as a `(B, width)` tensor:
/// what most [`Batches::batch`] implementations hand out.
pub fn gather_rows(values: &[f32], width: usize, indices: &[usize], device: &Device) -> Tensor<2> {
    let mut out = Vec::with_capacity(indices.len() * width);
    for &i in indices {
        out.extend_from_slice(&values[i * width..(i + 1) * width]);
    }
    Tensor::from_data(TensorData::new(out, [indices.len(), width]), device)
}

/// The random stream of step `step` of a run seeded with `seed`.
pub fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step as u64 + 1);
    rng
}

/// Stream of the validation passes (never used by a training step).
const VALID_STREAM: u64 = 0;

/// The optimizer every model trains with: AdamW (fused on the CPU) with `cfg`'s
/// epsilon, weight decay and gradient clipping by norm.
pub fn optimizer(cfg: &TrainConfig) -> ModuleOptimizer {
    FusedAdamW { epsilon: cfg.adam_eps, weight_decay: cfg.weight_decay }.init(cfg.grad_clip_norm)
}

/// Trains `model` on `train` for `cfg.steps` steps, validating on `valid`, writing
/// `metrics.jsonl` and checkpoints under `run` (see [`crate::checkpoint`]).
///
/// `model` must live on an autodiff device. With `resume`, training continues from
/// the run's last checkpoint (which must exist); without it, a run directory that
/// already holds checkpoints is refused rather than overwritten.
pub fn fit<M, D>(
    model: M,
    train: &D,
    valid: Option<&D>,
    artifacts: &Artifacts,
    cfg: &TrainConfig,
    run: &Path,
    resume: bool,
) -> Result<M>
where
    M: Objective,
    D: Batches<Batch = M::Batch>,
{
    cfg.validate("train")?;
    if train.is_empty() {
        return Err(ModelError::Input { reason: "the training set is empty".into(), path: run.into() });
    }
    let device = model.devices().into_iter().next().unwrap_or_default();
    if !device.is_autodiff() {
        return Err(ModelError::config("device", format!("{device:?}"), "training needs an autodiff device"));
    }
    create_dir(run)?;
    let _lock = tactalign_data::lock::OutputLock::acquire(run)?;
    let mut optimizer = optimizer(cfg);
    let mut model = model;

    let metrics_path = run.join(METRICS_FILE);
    let start = match (checkpoint::last_checkpoint(run)?, resume) {
        (Some((step, _)), true) if step > cfg.steps => {
            return Err(ModelError::Input {
                reason: format!("the last checkpoint is of step {step}, past the config's {} steps", cfg.steps),
                path: run.into(),
            });
        }
        (Some((step, dir)), true) => {
            (model, optimizer) = checkpoint::load_training_state(&dir, model, optimizer)?;
            truncate_metrics(&metrics_path, step)?;
            step
        }
        (None, true) => {
            return Err(ModelError::Input {
                reason: "nothing to resume: no checkpoints/last".into(),
                path: run.into(),
            });
        }
        (Some(_), false) => {
            return Err(ModelError::Input {
                reason: "the run directory already holds checkpoints; resume it or choose another".into(),
                path: run.into(),
            });
        }
        (None, false) => {
            write_atomic(&metrics_path, b"")?;
            0
        }
    };
    let mut metrics = std::fs::OpenOptions::new()
        .append(true)
        .open(&metrics_path)
        .map_err(ModelError::io("opening", &metrics_path))?;

    let bar = progress_bar(cfg.steps, "train", "steps").with_position(start as u64);
    let mut timer = Instant::now();
    let mut timed_steps = 0usize;

    for step in start..cfg.steps {
        let lr = lr_at(cfg, step);
        let mut rng = step_rng(cfg.seed, step);
        let indices: Vec<usize> = (0..cfg.batch_size).map(|_| rng.random_range(0..train.len())).collect();
        let out = model.forward_loss(train.batch(&indices, &device), &mut rng);
        let grads = GradientsParams::from_grads(out.loss.backward(), &model);
        model = optimizer.step(lr, model, grads);
        let done = step + 1;
        model = model.after_step(done as f64 / cfg.steps as f64);
        timed_steps += 1;

        if done.is_multiple_of(cfg.log_every) || done == cfg.steps {
            let rate = timed_steps as f64 / timer.elapsed().as_secs_f64().max(1e-9);
            let mut line = scalars(&out);
            let loss = line.get("loss").copied().unwrap_or(f64::NAN);
            line.insert("lr".into(), lr);
            line.insert("steps_per_s".into(), rate);
            write_metrics(&mut metrics, &metrics_path, done, "train", &line)?;
            if !loss.is_finite() {
                return Err(ModelError::Input {
                    reason: format!(
                        "training diverged: the loss is {loss} at step {done} (see {METRICS_FILE}); \
                         no checkpoint of it was written"
                    ),
                    path: run.into(),
                });
            }
            bar.set_message(format!("loss {loss:.4}"));
            timer = Instant::now();
            timed_steps = 0;
        }
        bar.set_position(done as u64);
        let validate_now = (cfg.valid_every > 0 && done.is_multiple_of(cfg.valid_every)) || done == cfg.steps;
        if let (Some(valid), true) = (valid, validate_now) {
            let line = validate(&model, valid, cfg, &device);
            write_metrics(&mut metrics, &metrics_path, done, "valid", &line)?;
        }
        if done.is_multiple_of(cfg.save_every) || done == cfg.steps {
            checkpoint::save_checkpoint(run, done, &model, &optimizer, artifacts)?;
        }
    }
    bar.finish();
    Ok(model)
}

/// Mean loss and parts over the first `valid_batches` batches of `valid`, in
/// order, with a fixed random stream, on the model's inference copy.
fn validate<M, D>(model: &M, valid: &D, cfg: &TrainConfig, device: &Device) -> BTreeMap<String, f64>
where
    M: Objective,
    D: Batches<Batch = M::Batch>,
{
    let model = model.valid();
    let device = device.clone().inner();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(VALID_STREAM);
    let mut sums: BTreeMap<String, f64> = BTreeMap::new();
    let mut batches = 0usize;
    let indices: Vec<usize> = (0..valid.len()).collect();
    for chunk in indices.chunks(cfg.batch_size).take(cfg.valid_batches) {
        let out = model.forward_loss(valid.batch(chunk, &device), &mut rng);
        for (name, value) in scalars(&out) {
            *sums.entry(name).or_default() += value;
        }
        batches += 1;
    }
    for value in sums.values_mut() {
        *value /= batches.max(1) as f64;
    }
    sums
}

fn scalars(out: &StepOutput) -> BTreeMap<String, f64> {
    let read = |t: &Tensor<1>| f64::from(t.clone().into_scalar::<f32>());
    let mut line = BTreeMap::new();
    line.insert("loss".to_string(), read(&out.loss));
    for (name, value) in &out.parts {
        line.insert((*name).to_string(), read(value));
    }
    line
}

fn write_metrics(
    file: &mut std::fs::File,
    path: &Path,
    step: usize,
    split: &str,
    values: &BTreeMap<String, f64>,
) -> Result<()> {
    let mut object = serde_json::Map::new();
    object.insert("step".into(), step.into());
    object.insert("split".into(), split.into());
    for (name, value) in values {
        object.insert(name.clone(), serde_json::Value::from(*value));
    }
    let mut line = serde_json::Value::Object(object).to_string();
    line.push('\n');
    file.write_all(line.as_bytes()).map_err(ModelError::io("writing", path))
}

/// Drops the lines of `metrics.jsonl` logged after `step`, so that a resumed run's
/// log reads as the uninterrupted run's.
fn truncate_metrics(path: &Path, step: usize) -> Result<()> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(ModelError::io("reading", path)(e)),
    };
    let kept: String = text
        .lines()
        .filter(|line| {
            serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v.get("step").and_then(serde_json::Value::as_u64))
                .is_some_and(|s| s as usize <= step)
        })
        .flat_map(|line| [line, "\n"])
        .collect();
    write_atomic(path, kept.as_bytes())
}
