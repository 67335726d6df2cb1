//! Rectified flow from glove latents to robot latents (paper Sec. "Tactile
//! Alignment via Rectified Flow", App.; SPEC 1.5).
//!
//! **Time direction (our convention, SPEC 1.5).** For a pseudo-pair `(h, r)`,
//! `x_t = (1 - t) h + t r` with `t ~ U[0, 1]` and target velocity `r - h`; the
//! velocity network `v(x, t)` regresses it (mean squared error). Alignment
//! integrates `dx/dt = v(x, t)` from `t = 0` (a glove latent) to `t = 1` (its
//! robot-space image) with the explicit Euler method in equal steps
//! ([`euler`], kept apart from the network).
//!
//! **Coordinates.** Each side's latents are standardised with their own
//! per-dimension mean and std before the flow sees them ([`Scaling`]): glove
//! latents with the glove's, robot latents with the robot's, and aligned
//! latents are mapped back with the robot's. The two encoders' spaces are
//! unrelated, so in robot units the glove latents sit about 140 away from the
//! robot's, whose own structure is at the scale of 0.1: standardising both
//! sides with the robot's statistics alone made the network spend itself on
//! that offset and blur the robot side's fine structure (`docs/notes/alignment-2d.md`).
//!
//! **Reflow** (optional, SPEC 1.5; Liu et al., "Flow straight and fast"): a
//! second flow trained, from the first one's weights, on the coupling
//! `(h, g(h))` that the first flow makes of the glove latents ([`train_reflow`]).
//! Its paths cross less, so they are straighter and fewer Euler steps lose less.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor, TensorData};
use indicatif::ProgressBar;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tactalign_data::Preset;
use tactalign_data::pairs::Pairs;
use tactalign_data::preprocess::WindowIndex;

use crate::checkpoint::{self, Artifacts, CONFIG_FILE, WEIGHTS_FILE};
use crate::error::{ModelError, Result};
use crate::fs::{read_json, relative_to, resolve_recorded};
use crate::fused::silu;
use crate::latents::Latents;
use crate::limits::{self, MAX_LAYERS, MAX_WIDTH};
use crate::norm::Standardizer;
use crate::progress::progress_bar;
use crate::train::{Batches, Objective, StepOutput, TrainConfig, fit, gather_rows};

/// File of the robot latents' standardisation in `pretrained_model/`.
pub const STANDARDIZER_FILE: &str = "standardizer.json";

/// File of the glove latents' standardisation in `pretrained_model/`. A flow
/// saved without it standardised both sides with the robot's statistics.
pub const GLOVE_STANDARDIZER_FILE: &str = "glove_standardizer.json";

/// The flow's coordinates: each side standardised by its own statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Scaling {
    /// The glove latents' statistics: the flow's start, `x_0`.
    pub glove: Standardizer,
    /// The robot latents' statistics: the flow's end, `x_1`, and its output.
    pub robot: Standardizer,
}

impl Scaling {
    /// Both sides fitted on their latents.
    pub fn fit(human: &Latents, robot: &Latents) -> Self {
        let fit = |l: &Latents| Standardizer::fit(&l.values, l.dim, 1e-6);
        Self { glove: fit(human), robot: fit(robot) }
    }

    /// The same standardisation on both sides (for benchmarks and tests).
    pub fn same(std: Standardizer) -> Self {
        Self { glove: std.clone(), robot: std }
    }

    /// Flow states `(N, d)` row-major at time `t`, in place, back in the latent
    /// space: the two sides' standardisations blended linearly in `t`, so a
    /// state at `t = 0` is its glove latent and one at `t = 1` a robot latent.
    fn unapply_at(&self, values: &mut [f32], t: f32) {
        let (g, r) = (&self.glove, &self.robot);
        let d = g.mean.len().max(1);
        for row in values.chunks_exact_mut(d) {
            for (c, v) in row.iter_mut().enumerate() {
                let std = (1.0 - t) * g.std[c] + t * r.std[c];
                *v = *v * std + (1.0 - t) * g.mean[c] + t * r.mean[c];
            }
        }
    }
}

/// The velocity network and its training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowConfig {
    /// Width of each hidden layer (paper: 1024).
    pub hidden: usize,
    /// Hidden layers (paper: 3).
    pub layers: usize,
    /// Euler steps from t = 0 to t = 1 when aligning (paper: 100).
    pub euler_steps: usize,
    /// Optimisation (paper: lr 5e-5, 200,000 steps).
    pub train: TrainConfig,
}

impl FlowConfig {
    /// The named preset.
    pub fn preset(preset: Preset) -> Self {
        let train = TrainConfig {
            steps: 5000,
            batch_size: 512,
            lr: 2e-4,
            min_lr: 1e-6,
            warmup_steps: 200,
            weight_decay: 0.0,
            grad_clip_norm: Some(1.0),
            log_every: 50,
            valid_every: 0,
            save_every: 2500,
            ..TrainConfig::default()
        };
        match preset {
            Preset::Tiny => Self {
                hidden: 32,
                layers: 2,
                euler_steps: 10,
                train: TrainConfig {
                    steps: 20,
                    batch_size: 32,
                    warmup_steps: 2,
                    log_every: 5,
                    save_every: 10,
                    ..train
                },
            },
            Preset::Default => Self { hidden: 1024, layers: 3, euler_steps: 100, train },
            Preset::Paper => Self {
                hidden: 1024,
                layers: 3,
                euler_steps: 100,
                train: TrainConfig { steps: 200_000, lr: 5e-5, warmup_steps: 1000, save_every: 20_000, ..train },
            },
        }
    }

    /// Refuses values that cannot work, naming the field.
    pub fn validate(&self) -> Result<()> {
        limits::counts(
            "flow",
            &[
                ("hidden", self.hidden, MAX_WIDTH),
                ("layers", self.layers, MAX_LAYERS),
                ("euler_steps", self.euler_steps, 100_000),
            ],
        )?;
        limits::parameters("flow", (self.layers * self.hidden * self.hidden) as f64)?;
        self.train.validate("flow.train")
    }
}

/// `v(x, t)`: an MLP on `(x, t)` with SiLU activations.
#[derive(Module, Debug)]
pub struct VelocityField {
    /// Hidden layers, then the output layer.
    pub layers: Vec<Linear>,
}

impl VelocityField {
    /// A fresh network for latents of dimension `dim`.
    pub fn new(cfg: &FlowConfig, dim: usize, device: &Device) -> Self {
        let mut widths = vec![dim + 1];
        widths.extend(std::iter::repeat_n(cfg.hidden, cfg.layers));
        widths.push(dim);
        Self { layers: widths.windows(2).map(|w| LinearConfig::new(w[0], w[1]).init(device)).collect() }
    }

    /// # Shapes
    /// - `x`: `(B, d)`, standardised latents
    /// - `t`: `(B, 1)`, times in `[0, 1]`
    /// - output: `(B, d)`, velocities
    pub fn forward(&self, x: Tensor<2>, t: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len().saturating_sub(1);
        let h = Tensor::cat(vec![x, t], 1); // (B, d + 1)
        self.layers.iter().enumerate().fold(h, |h, (i, layer)| {
            let h = layer.forward(h);
            if i < last { silu(h) } else { h }
        })
    }
}

/// `x_t = (1 - t) h + t r`.
///
/// # Shapes
/// - `h`, `r`: `(B, d)`; `t`: `(B, 1)`; output `(B, d)`
pub fn interpolate(h: Tensor<2>, r: Tensor<2>, t: Tensor<2>) -> Tensor<2> {
    let [b, d] = h.dims();
    let t = t.expand([b, d]);
    h * (t.clone().neg() + 1.0) + r * t
}

/// Integrates `dx/dt = v(x, t)` from `t = 0` to `t = 1` with `steps` explicit Euler
/// steps: `x_{i+1} = x_i + v(x_i, i / steps) / steps`.
///
/// # Shapes
/// - `x0`: `(N, d)`; `v` receives `(N, d)` and `(N, 1)`; output `(N, d)`
pub fn euler(x0: Tensor<2>, steps: usize, v: impl Fn(Tensor<2>, Tensor<2>) -> Tensor<2>) -> Tensor<2> {
    euler_observed(x0, steps, v, |_, _| {})
}

/// [`euler`], calling `observe(i, x_i)` with the state after each step `i`
/// (`1..=steps`; the start `x_0` is the caller's).
pub fn euler_observed(
    x0: Tensor<2>,
    steps: usize,
    v: impl Fn(Tensor<2>, Tensor<2>) -> Tensor<2>,
    mut observe: impl FnMut(usize, &Tensor<2>),
) -> Tensor<2> {
    let [n, _] = x0.dims();
    let device = x0.device();
    let dt = 1.0 / steps.max(1) as f64;
    (0..steps.max(1)).fold(x0, |x, i| {
        let t = Tensor::<2>::full([n, 1], i as f64 * dt, &device);
        let next = x.clone() + v(x, t).mul_scalar(dt);
        observe(i + 1, &next);
        next
    })
}

/// Pseudo-pair latents, standardised: `(P, d)` each.
pub struct FlowBatch {
    /// Glove latents.
    pub h: Tensor<2>,
    /// Robot latents.
    pub r: Tensor<2>,
}

impl Objective for VelocityField {
    type Batch = FlowBatch;

    fn forward_loss(&self, batch: FlowBatch, rng: &mut ChaCha8Rng) -> StepOutput {
        let [b, _] = batch.h.dims();
        let device = batch.h.device();
        let t: Vec<f32> = (0..b).map(|_| rng.random::<f32>()).collect();
        let t = Tensor::<2>::from_data(TensorData::new(t, [b, 1]), &device);
        let x_t = interpolate(batch.h.clone(), batch.r.clone(), t.clone());
        let loss = (self.forward(x_t, t) - (batch.r - batch.h)).square().mean();
        StepOutput { loss, parts: Vec::new() }
    }
}

/// Paired latents `(P, d)` row-major, each side standardised by its own statistics ([`Scaling`]).
pub struct PairedLatents {
    /// `d`.
    pub dim: usize,
    /// Glove side.
    pub h: Vec<f32>,
    /// Robot side.
    pub r: Vec<f32>,
}

impl Batches for PairedLatents {
    type Batch = FlowBatch;

    fn len(&self) -> usize {
        self.h.len() / self.dim.max(1)
    }

    fn batch(&self, indices: &[usize], device: &Device) -> FlowBatch {
        FlowBatch {
            h: gather_rows(&self.h, self.dim, indices, device),
            r: gather_rows(&self.r, self.dim, indices, device),
        }
    }
}

/// Joins pairs to latent rows; a pair naming a row that is missing is an error.
pub fn paired_latents(
    human: &Latents,
    robot: &Latents,
    pairs: &Pairs,
    scaling: &Scaling,
    paths: [&Path; 3],
) -> Result<PairedLatents> {
    if human.dim != robot.dim {
        return Err(ModelError::Input {
            reason: format!("latents: dimension {} differs from the robot latents' {}", human.dim, robot.dim),
            path: paths[0].into(),
        });
    }
    let rows = |l: &Latents| l.index.iter().enumerate().map(|(i, w)| (*w, i)).collect::<HashMap<WindowIndex, usize>>();
    let (h_rows, r_rows) = (rows(human), rows(robot));
    let mut h = Vec::with_capacity(pairs.pairs.len() * human.dim);
    let mut r = Vec::with_capacity(pairs.pairs.len() * robot.dim);
    for (i, p) in pairs.pairs.iter().enumerate() {
        let missing = |side: &str, w: &WindowIndex, path: &Path| ModelError::Input {
            reason: format!(
                "pair {i}: {side} latent of episode {}, frame {}, fingertip {} is not in the latents file",
                w.episode, w.frame, w.finger
            ),
            path: path.into(),
        };
        let hi = *h_rows.get(&p.human).ok_or_else(|| missing("human", &p.human, paths[0]))?;
        let ri = *r_rows.get(&p.robot).ok_or_else(|| missing("robot", &p.robot, paths[1]))?;
        h.extend_from_slice(human.row(hi).unwrap_or_default());
        r.extend_from_slice(robot.row(ri).unwrap_or_default());
    }
    if h.is_empty() {
        return Err(ModelError::Input { reason: "no pseudo-pairs to train on".into(), path: paths[2].into() });
    }
    Ok(PairedLatents { dim: human.dim, h: scaling.glove.apply(&h), r: scaling.robot.apply(&r) })
}

/// A flow checkpoint's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSpec {
    /// Latent dimension `d`.
    pub latent_dim: usize,
    /// Inputs it was trained on: human latents, robot latents, pairs (for a reflow:
    /// the human latents it coupled, then its teacher's robot latents and pairs),
    /// relative to the run directory ([`crate::fs::relative_to`]; an earlier build
    /// recorded them as given). Provenance: nothing reads them back.
    pub inputs: [PathBuf; 3],
    /// Pairs trained on: pseudo-pairs, or for a reflow the couplings `(h, g(h))`.
    pub n_pairs: usize,
    /// For a reflow: the flow whose coupling it was trained on, relative to the run
    /// directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reflow_of: Option<PathBuf>,
    /// Network and training.
    pub flow: FlowConfig,
}

/// Trains the flow on pseudo-pairs (the latents files and the pairs file read
/// from `paths`: human latents, robot latents, pairs), writing checkpoints under
/// `run`.
#[allow(clippy::too_many_arguments)]
pub fn train_flow(
    human: &Latents,
    robot: &Latents,
    pairs: &Pairs,
    paths: [&Path; 3],
    cfg: &FlowConfig,
    run: &Path,
    resume: bool,
    device: &Device,
) -> Result<Flow> {
    cfg.validate()?;
    let scaling = Scaling::fit(human, robot);
    let data = paired_latents(human, robot, pairs, &scaling, paths)?;
    let spec = FlowSpec {
        latent_dim: robot.dim,
        inputs: paths.map(|p| relative_to(p, run)),
        n_pairs: data.len(),
        reflow_of: None,
        flow: cfg.clone(),
    };
    fit_flow(spec, scaling, &data, None, run, resume, device)
}

/// Reflow: trains a flow on the coupling `(h, g(h))` that `teacher` (loaded
/// from `teacher_path`) makes of the glove latents `human` (read from
/// `human_path`) with its own Euler steps, starting from the teacher's weights.
/// The architecture and scaling are the teacher's; `train` is the schedule.
#[allow(clippy::too_many_arguments)]
pub fn train_reflow(
    teacher: &Flow,
    [teacher_path, human_path]: [&Path; 2],
    human: &Latents,
    train: &TrainConfig,
    run: &Path,
    resume: bool,
    device: &Device,
) -> Result<Flow> {
    teacher.check_dim(human, human_path)?;
    let cfg = FlowConfig { train: train.clone(), ..teacher.spec.flow.clone() };
    cfg.validate()?;
    let h = teacher.scaling.glove.apply(&human.values);
    let bar = progress_bar(human.len(), "reflow coupling", "latents");
    let r = teacher.integrate(&h, teacher.spec.flow.euler_steps, &bar);
    bar.finish_and_clear();
    let data = PairedLatents { dim: human.dim, h, r };
    // The teacher recorded its inputs from its own run directory.
    let teacher_run = checkpoint::run_of(&checkpoint::resolve_pretrained(teacher_path)?);
    let [_, robot, pairs] = teacher.spec.inputs.clone().map(|p| relative_to(&resolve_recorded(&p, &teacher_run), run));
    let spec = FlowSpec {
        latent_dim: human.dim,
        inputs: [relative_to(human_path, run), robot, pairs],
        n_pairs: data.len(),
        reflow_of: Some(relative_to(teacher_path, run)),
        flow: cfg,
    };
    fit_flow(spec, teacher.scaling.clone(), &data, Some(teacher.field()), run, resume, device)
}

/// The one flow training: a network (fresh, or a copy of `init`'s weights) fitted
/// to `data` under `spec.flow.train`, checkpoints under `run`.
fn fit_flow(
    spec: FlowSpec,
    scaling: Scaling,
    data: &PairedLatents,
    init: Option<&VelocityField>,
    run: &Path,
    resume: bool,
    device: &Device,
) -> Result<Flow> {
    let cfg = &spec.flow;
    // A run saved before each side had its own statistics may stay as it is
    // (it loads as it was trained), but not train on in other coordinates.
    if let (true, Some((step, last))) = (resume, checkpoint::last_checkpoint(run)?)
        && step < cfg.train.steps
        && !last.join(checkpoint::PRETRAINED_DIR).join(GLOVE_STANDARDIZER_FILE).exists()
    {
        return Err(ModelError::Input {
            reason: format!(
                "this flow run has no {GLOVE_STANDARDIZER_FILE}: it was started with the robot's statistics on \
                 both sides and cannot go on with each side's own; delete it to train it again"
            ),
            path: run.into(),
        });
    }
    let json_err = |source| ModelError::Json { source, path: run.into() };
    let artifacts = Artifacts {
        config: serde_json::to_value(&spec).map_err(json_err)?,
        files: vec![
            (STANDARDIZER_FILE.into(), serde_json::to_vec_pretty(&scaling.robot).map_err(json_err)?),
            (GLOVE_STANDARDIZER_FILE.into(), serde_json::to_vec_pretty(&scaling.glove).map_err(json_err)?),
        ],
    };
    let train_device = device.clone().autodiff();
    train_device.seed(cfg.train.seed);
    let field = match init {
        Some(init) => init.clone().fork(&train_device).train(),
        None => VelocityField::new(cfg, spec.latent_dim, &train_device),
    };
    let field = fit(field, data, None, &artifacts, &cfg.train, run, resume)?;
    Ok(Flow { spec, scaling, field: field.valid(), device: device.clone() })
}

/// A trained flow, ready to align.
#[derive(Debug)]
pub struct Flow {
    /// What it was trained on and how.
    pub spec: FlowSpec,
    /// Its coordinates: each side's standardisation.
    pub scaling: Scaling,
    field: VelocityField,
    device: Device,
}

impl Flow {
    /// Loads the flow that `path` names (run, checkpoint or `pretrained_model`).
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        let dir = checkpoint::resolve_pretrained(path)?;
        let spec: FlowSpec = read_json(&dir.join(CONFIG_FILE))?;
        spec.flow.validate()?;
        limits::counts("config", &[("latent_dim", spec.latent_dim, MAX_WIDTH)])?;
        limits::parameters("flow", ((spec.latent_dim + 1) * 2 * spec.flow.hidden) as f64)?;
        let read = |name: &str| -> Result<Standardizer> {
            let std: Standardizer = read_json(&dir.join(name))?;
            std.check(spec.latent_dim, "latent standardiser", &dir.join(name))?;
            Ok(std)
        };
        let robot = read(STANDARDIZER_FILE)?;
        let glove =
            if dir.join(GLOVE_STANDARDIZER_FILE).exists() { read(GLOVE_STANDARDIZER_FILE)? } else { robot.clone() };
        let flow = Self::init(spec, Scaling { glove, robot }, device);
        let field = checkpoint::load_weights(flow.field, &dir.join(WEIGHTS_FILE))?;
        Ok(Self { field, ..flow })
    }

    /// A flow of `spec` with freshly initialised weights (for latency benchmarks
    /// and tests; [`Self::load`] for a trained one).
    pub fn init(spec: FlowSpec, scaling: Scaling, device: &Device) -> Self {
        let field = VelocityField::new(&spec.flow, spec.latent_dim, device);
        Self { spec, scaling, field, device: device.clone() }
    }

    /// The velocity network (inference copy).
    pub fn field(&self) -> &VelocityField {
        &self.field
    }

    /// Carries glove latents `(N, d)` row-major into the robot latent space with
    /// `steps` Euler steps.
    pub fn align_values(&self, values: &[f32], steps: usize) -> Vec<f32> {
        self.carry(values, steps, &ProgressBar::hidden())
    }

    /// [`Self::align_values`], counting the latents on `bar`.
    fn carry(&self, values: &[f32], steps: usize, bar: &ProgressBar) -> Vec<f32> {
        let mut out = self.integrate(&self.scaling.glove.apply(values), steps, bar);
        self.scaling.robot.unapply_in_place(&mut out);
        out
    }

    /// [`euler`] through the velocity network from standardised glove latents `x0`
    /// `(N, d)` row-major, counting them on `bar`: chunks of 4,096 rows, on
    /// every core. Each chunk is integrated on its own, so the result does not
    /// depend on the number of cores.
    fn integrate(&self, x0: &[f32], steps: usize, bar: &ProgressBar) -> Vec<f32> {
        let d = self.spec.latent_dim.max(1);
        let chunks: Vec<Vec<f32>> = x0
            .par_chunks(4096 * d)
            .map(|chunk| {
                let x = Tensor::<2>::from_data(TensorData::new(chunk.to_vec(), [chunk.len() / d, d]), &self.device);
                let out = euler(x, steps, |x, t| self.field.forward(x, t)).into_data().iter::<f32>().collect();
                bar.inc((chunk.len() / d) as u64);
                out
            })
            .collect();
        chunks.concat()
    }

    /// Refuses latents of another dimension than the flow's, naming `path`.
    fn check_dim(&self, latents: &Latents, path: &Path) -> Result<()> {
        if latents.dim == self.spec.latent_dim {
            return Ok(());
        }
        Err(ModelError::Input {
            reason: format!("latents: dimension {} differs from the flow's {}", latents.dim, self.spec.latent_dim),
            path: path.into(),
        })
    }

    /// The path of glove latents `(N, d)` through the flow: the state after each
    /// step count in `at` (0 is the input, `steps` the aligned latents), each
    /// `(N, d)` in the latent space ([`Scaling`]'s two sides blended at its time).
    pub fn align_path(&self, values: &[f32], steps: usize, at: &[usize]) -> Vec<Vec<f32>> {
        let d = self.spec.latent_dim;
        let x = self.scaling.glove.apply(values);
        let x = Tensor::<2>::from_data(TensorData::new(x, [values.len() / d.max(1), d]), &self.device);
        let mut states = vec![Vec::new(); at.len()];
        let mut keep = |i: usize, x: &Tensor<2>| {
            for (slot, _) in states.iter_mut().zip(at).filter(|(_, k)| **k == i) {
                let mut v: Vec<f32> = x.clone().into_data().iter::<f32>().collect();
                self.scaling.unapply_at(&mut v, i as f32 / steps.max(1) as f32);
                *slot = v;
            }
        };
        keep(0, &x);
        euler_observed(x, steps, |x, t| self.field.forward(x, t), &mut keep);
        states
    }

    /// Aligned copy of `latents` (read from `path`) with the flow's own number of
    /// Euler steps, with a progress bar.
    pub fn align(&self, latents: &Latents, path: &Path) -> Result<Latents> {
        self.check_dim(latents, path)?;
        let bar = progress_bar(latents.len(), "align", "latents");
        let mut out = latents.clone();
        out.values = self.carry(&latents.values, self.spec.flow.euler_steps, &bar);
        bar.finish_and_clear();
        out.metadata.insert("aligned".into(), "true".into());
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor(values: Vec<f32>, shape: [usize; 2]) -> Tensor<2> {
        Tensor::from_data(TensorData::new(values, shape), &Device::flex())
    }

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().iter::<f32>().collect()
    }

    /// `n` glove latents in 2-D, each paired with a robot latent drawn at random
    /// from a shifted cloud: many-to-many pairs whose straight paths cross.
    fn crossing_pairs(n: usize) -> (Latents, Latents, Pairs) {
        use rand::SeedableRng;
        use tactalign_data::pairs::Pair;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let at = |frame: usize| WindowIndex { episode: 0, frame: frame as u32, finger: 0 };
        let cloud = |rng: &mut ChaCha8Rng, shift: f32| -> Vec<f32> {
            (0..2 * n).map(|i| rng.random_range(-1.0f32..1.0) + if i % 2 == 0 { shift } else { 0.0 }).collect()
        };
        let latents = |values| Latents { dim: 2, values, index: (0..n).map(at).collect(), metadata: HashMap::new() };
        let (h, r) = (latents(cloud(&mut rng, -3.0)), latents(cloud(&mut rng, 3.0)));
        let pairs = (0..n).map(|i| Pair { human: at(i), robot: at(rng.random_range(0..n)), similarity: 0.0 }).collect();
        (h, r, Pairs { pairs, ..Default::default() })
    }

    #[test]
    fn reflow_starts_from_its_teacher_and_straightens_it() {
        let (h, r, pairs) = crossing_pairs(256);
        let device = Device::flex();
        let mut cfg = FlowConfig::preset(Preset::Tiny);
        cfg.train = TrainConfig { steps: 300, batch_size: 64, lr: 3e-3, save_every: 300, ..cfg.train };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path();
        let teacher = train_flow(&h, &r, &pairs, [path; 3], &cfg, &path.join("teacher"), false, &device).unwrap();
        // One step at a vanishing rate (weights move by 1e-30): the reflow is its teacher.
        let still = TrainConfig { steps: 1, lr: 1e-30, min_lr: 0.0, warmup_steps: 0, save_every: 1, ..cfg.train };
        let teacher_run = path.join("teacher");
        let copy =
            train_reflow(&teacher, [&teacher_run, path], &h, &still, &path.join("copy"), false, &device).unwrap();
        assert_eq!(copy.align_values(&h.values, 10), teacher.align_values(&h.values, 10));
        // Paths are recorded from the run directory: the teacher's inputs were `path`.
        assert_eq!(copy.spec.reflow_of.as_deref(), Some(Path::new("../teacher")));
        assert!(copy.spec.inputs.iter().all(|p| p == Path::new("..")), "{:?}", copy.spec.inputs);
        // Trained: one Euler step of the reflow lands nearer the teacher's
        // many-step result than one step of the teacher does.
        let reflow =
            train_reflow(&teacher, [&teacher_run, path], &h, &cfg.train, &path.join("reflow"), false, &device).unwrap();
        let target = teacher.align_values(&h.values, 100);
        let error = |flow: &Flow| {
            let one = flow.align_values(&h.values, 1);
            one.iter().zip(&target).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() / target.len() as f32
        };
        let (before, after) = (error(&teacher), error(&reflow));
        assert!(after < 0.5 * before, "1-step error: teacher {before}, reflow {after}");
    }

    #[test]
    fn each_side_keeps_its_own_standardisation_through_a_checkpoint() {
        let (h, r, pairs) = crossing_pairs(64);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path();
        let cfg = FlowConfig::preset(Preset::Tiny);
        let flow = train_flow(&h, &r, &pairs, [path; 3], &cfg, &path.join("flow"), false, &Device::flex()).unwrap();
        // The clouds are centred at x = -3 (glove) and x = +3 (robot): each side
        // is standardised by its own mean, so both start the flow near 0.
        assert!((flow.scaling.glove.mean[0] + 3.0).abs() < 0.3 && (flow.scaling.robot.mean[0] - 3.0).abs() < 0.3);
        let loaded = Flow::load(&path.join("flow"), &Device::flex()).unwrap();
        assert_eq!(loaded.scaling, flow.scaling);
        assert_eq!(loaded.align_values(&h.values, 10), flow.align_values(&h.values, 10));
        // Along the path, the state at t = 0 is the glove latent and at t = 1 the aligned one.
        let path_states = flow.align_path(&h.values, 10, &[0, 10]);
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
        assert!(close(&path_states[0], &h.values) && close(&path_states[1], &flow.align_values(&h.values, 10)));
        // A flow saved before the glove's own statistics used the robot's on both sides.
        let model = checkpoint::resolve_pretrained(&path.join("flow")).unwrap();
        std::fs::remove_file(model.join(GLOVE_STANDARDIZER_FILE)).unwrap();
        let old = Flow::load(&path.join("flow"), &Device::flex()).unwrap();
        assert_eq!(old.scaling, Scaling::same(flow.scaling.robot));
        // Such a run, finished, resumes as a no-op; it does not train on in the new coordinates.
        train_flow(&h, &r, &pairs, [path; 3], &cfg, &path.join("flow"), true, &Device::flex()).unwrap();
        assert_eq!(Flow::load(&path.join("flow"), &Device::flex()).unwrap().scaling, old.scaling);
        let longer = FlowConfig { train: TrainConfig { steps: 40, ..cfg.train.clone() }, ..cfg };
        let resumed = train_flow(&h, &r, &pairs, [path; 3], &longer, &path.join("flow"), true, &Device::flex());
        let message = resumed.unwrap_err().to_string();
        assert!(message.contains(GLOVE_STANDARDIZER_FILE), "{message}");
    }

    #[test]
    fn a_flow_whose_statistics_or_weights_would_make_nan_is_refused_at_load() {
        let (h, r, pairs) = crossing_pairs(64);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path();
        let cfg = FlowConfig::preset(Preset::Tiny);
        train_flow(&h, &r, &pairs, [path; 3], &cfg, &path.join("flow"), false, &Device::flex()).unwrap();
        let model = checkpoint::resolve_pretrained(&path.join("flow")).unwrap();
        let file = model.join(GLOVE_STANDARDIZER_FILE);
        let good = std::fs::read(&file).unwrap();
        let mut std: Standardizer = serde_json::from_slice(&good).unwrap();
        std.std[1] = 0.0;
        std::fs::write(&file, serde_json::to_vec(&std).unwrap()).unwrap();
        let err = Flow::load(&path.join("flow"), &Device::flex()).unwrap_err().to_string();
        assert!(err.contains("std[1] is 0") && err.contains(GLOVE_STANDARDIZER_FILE), "{err}");
        std::fs::write(&file, good).unwrap();
        // A velocity field with a NaN weight: refused at load, naming the tensor.
        let weights = model.join(WEIGHTS_FILE);
        let mut poisoned = std::fs::read(&weights).unwrap();
        let n = poisoned.len();
        poisoned[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
        std::fs::write(&weights, poisoned).unwrap();
        let err = Flow::load(&path.join("flow"), &Device::flex()).unwrap_err().to_string();
        assert!(err.contains("holds NaN") && err.contains(WEIGHTS_FILE), "{err}");
        // Training that diverges stops with an error and leaves no checkpoint of it.
        let train =
            TrainConfig { steps: 20, lr: 1e30, log_every: 1, save_every: 20, grad_clip_norm: None, ..cfg.train };
        let wild = FlowConfig { train, ..cfg };
        let run = path.join("wild");
        let err = train_flow(&h, &r, &pairs, [path; 3], &wild, &run, false, &Device::flex()).unwrap_err().to_string();
        assert!(err.contains("training diverged"), "{err}");
        assert!(checkpoint::last_checkpoint(&run).unwrap().is_none());
    }

    #[test]
    fn aligning_many_latents_at_once_equals_aligning_them_in_parts() {
        // 5,000 rows: two chunks, integrated side by side where there are cores.
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let d = 4;
        let spec = FlowSpec {
            latent_dim: d,
            inputs: Default::default(),
            n_pairs: 0,
            reflow_of: None,
            flow: FlowConfig::preset(Preset::Tiny),
        };
        let flow =
            Flow::init(spec, Scaling::same(Standardizer { mean: vec![0.5; d], std: vec![2.0; d] }), &Device::flex());
        let x: Vec<f32> = (0..5000 * d).map(|_| rng.random_range(-3.0f32..3.0)).collect();
        let (first, rest) = x.split_at(4096 * d);
        let parts = [flow.align_values(first, 3), flow.align_values(rest, 3)].concat();
        assert_eq!(flow.align_values(&x, 3), parts);
    }

    #[test]
    fn interpolation_runs_from_h_at_zero_to_r_at_one() {
        let h = tensor(vec![1.0, -2.0, 0.0, 4.0], [2, 2]);
        let r = tensor(vec![3.0, 2.0, 1.0, 0.0], [2, 2]);
        let t = tensor(vec![0.0, 0.25], [2, 1]);
        assert_eq!(values(interpolate(h, r, t)), vec![1.0, -2.0, 0.25, 3.0]);
    }

    #[test]
    fn euler_is_exact_for_a_constant_field_and_compounds_a_linear_one() {
        let x0 = tensor(vec![1.0, 2.0], [1, 2]);
        let c = tensor(vec![0.5, -1.0], [1, 2]);
        let x1 = euler(x0.clone(), 7, |_, _| c.clone());
        for (a, b) in values(x1).iter().zip([1.5, 1.0]) {
            assert!((a - b).abs() < 1e-6);
        }
        // dx/dt = x: Euler gives x0 (1 + 1/n)^n, which tends to e x0.
        let x1 = values(euler(x0, 100, |x, _| x));
        let factor = (1.0 + 1.0 / 100.0_f64).powi(100) as f32;
        assert!((x1[0] - factor).abs() < 1e-4 && (x1[1] - 2.0 * factor).abs() < 1e-4);
        // dx/dt = t: x1 = x0 + sum_i i/n^2 = x0 + (n - 1) / (2 n).
        let x0 = tensor(vec![0.0], [1, 1]);
        let x1 = values(euler(x0, 10, |_, t| t))[0];
        assert!((x1 - 0.45).abs() < 1e-6);
    }
}
