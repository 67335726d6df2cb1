//! The shared human-robot policy (SPEC 1.6; paper Sec. "Human to Robot Policy
//! Learning"): ACT on the tactile latents and positions of a set of fingertips
//! (SPEC 1.6: all four; the paper's appendix: the index alone for pivoting, three
//! for insertion) and the wrist rotation, co-trained on robot and human
//! demonstrations.
//!
//! - [`act`]: the network and its loss;
//! - [`data`]: samples from demonstrations (chunks at the control rate, the human
//!   wrist shift);
//! - [`inputs`]: which inputs each variant reads;
//! - [`runner`]: the real-time step on raw robot frames, with the chunk queue.
//!
//! The encoders and the flow stay frozen: the policy reads latents files
//! (`tactalign encode`, and `tactalign align` for the full method's glove latents).
//! The four [`Variant`]s of the paper differ only in what they are given.

pub mod act;
mod config;
pub mod data;
pub mod inputs;
pub mod runner;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::{Bool, Device, Tensor, TensorData};
pub use config::PolicyConfig;
use glam::Quat;
use serde::{Deserialize, Serialize};
use tactalign_data::recording::{Embodiment, Finger, SensorLayout};
use tactalign_data::task::{Task, TaskSpec};

use crate::checkpoint::{self, Artifacts, CONFIG_FILE, WEIGHTS_FILE};
use crate::error::{ModelError, Result};
use crate::fs::read_json;
use crate::limits::{self, MAX_WIDTH};
use crate::norm::Standardizer;
use crate::policy::act::{Act, ActBatch, ActDims};
use crate::policy::data::{
    Retarget, Samples, Source, finger_slots, mean_wrist_rotation, pace, privileged_dim, proprio_dim, samples,
    to_absolute, wrist_shift,
};
use crate::train::{Batches, fit, gather_rows};

/// File of the policy's normalisation in `pretrained_model/`.
pub const NORMALIZATION_FILE: &str = "normalization.json";

/// The paper's policy variants (Tables 1-3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Robot demonstrations only, with tactile latents.
    RobotOnly,
    /// Human and robot demonstrations, proprioception only.
    NoTactile,
    /// Human and robot demonstrations, raw glove latents.
    NoAlignment,
    /// Human and robot demonstrations, glove latents carried by the flow (TactAlign).
    Full,
}

impl Variant {
    /// All variants, in the paper's column order.
    pub const ALL: [Variant; 4] = [Variant::RobotOnly, Variant::NoTactile, Variant::NoAlignment, Variant::Full];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Variant::RobotOnly => "robot_only",
            Variant::NoTactile => "no_tactile",
            Variant::NoAlignment => "no_alignment",
            Variant::Full => "full",
        }
    }

    /// The column heading of the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            Variant::RobotOnly => "Robot only",
            Variant::NoTactile => "w/o tactile",
            Variant::NoAlignment => "w/o alignment",
            Variant::Full => "TactAlign",
        }
    }

    /// Whether human demonstrations take part.
    pub fn uses_human(self) -> bool {
        self != Variant::RobotOnly
    }

    /// Whether the policy sees tactile latents.
    pub fn uses_tactile(self) -> bool {
        self != Variant::NoTactile
    }

    /// Whether the glove latents must have been aligned (`Some(true)`), must not
    /// have been (`Some(false)`), or are not used.
    pub fn aligned_glove(self) -> Option<bool> {
        match self {
            Variant::NoAlignment => Some(false),
            Variant::Full => Some(true),
            Variant::RobotOnly | Variant::NoTactile => None,
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Variant {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Variant::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| {
            let names: Vec<_> = Variant::ALL.iter().map(|v| v.name()).collect();
            format!("unknown variant {s:?}, expected one of {}", names.join(", "))
        })
    }
}

/// Per-input standardisation; travels with the checkpoint (`normalization.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyNorm {
    /// Proprioception, `P` columns.
    pub proprio: Standardizer,
    /// Tactile latents, `d` columns shared by the fingertips; `None` without tactile.
    pub tactile: Option<Standardizer>,
    /// Actions: `A` columns shared by the chunk steps, or, for relative actions,
    /// `C * A` columns, one set per chunk step (the nearer steps move less).
    pub action: Standardizer,
}

/// A policy checkpoint's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// The task: its name, control rate, chunk execution and action space (an
    /// earlier build wrote a benchmark task's name alone, which reads as its spec).
    #[serde(deserialize_with = "task_or_benchmark_name")]
    pub task: TaskSpec,
    /// Which variant.
    pub variant: Variant,
    /// Action dimensions (SPEC 1.6).
    pub action_names: Vec<String>,
    /// The fingertips `F` it reads.
    pub fingers: Vec<Finger>,
    /// Tactile latent dimension `d`; 0 without tactile input.
    pub latent_dim: usize,
    /// Proprioception width `P`: `H * (F * 3)`, plus `H * 3` for wrist tasks
    /// (`H`, the history, is `policy.history`), plus `6 + F * 3` for a privileged
    /// policy ([`data::privileged_dim`]).
    pub proprio_dim: usize,
    /// Quaternion `[x, y, z, w]` right-multiplied onto human wrist rotations.
    pub wrist_shift: [f32; 4],
    /// The factor on the human samples' frames per control period
    /// ([`data::Retarget::pace`]; 1 unless `policy.retime_human`).
    #[serde(default = "own_time")]
    pub human_pace: f64,
    /// The robot encoder the robot latents came from (their `encoder` metadata):
    /// rollouts encode the skin with it. Relative to the run directory
    /// ([`crate::fs::relative_to`]; an earlier build recorded it as given), so that
    /// the run can be moved with it: [`Policy::robot_encoder`] resolves it.
    pub robot_encoder: Option<PathBuf>,
    /// The robot's sensor layout (post-processing at run time), found as
    /// [`Self::robot_fps`] is; `None`, the benchmark's skin, for a policy without
    /// touch of a task without robot demonstrations.
    pub robot_sensor: Option<SensorLayout>,
    /// The frame rate the robot's observations arrive at, fps: its demonstrations',
    /// for a task without them the robot encoder's recordings' (the benchmark
    /// robot's 100 for a policy without touch there, and in an earlier build's
    /// checkpoints).
    #[serde(default = "benchmark_robot_fps")]
    pub robot_fps: u32,
    /// Inputs: datasets and latents files, relative to the run directory (an
    /// earlier build recorded them as given).
    pub inputs: Vec<PathBuf>,
    /// Training samples per embodiment.
    pub samples: BTreeMap<String, usize>,
    /// Network and training.
    pub policy: PolicyConfig,
}

fn own_time() -> f64 {
    1.0
}

/// Normalised samples handed out in batches.
struct PolicyData {
    samples: Samples,
    dims: ActDims,
    chunk: usize,
}

impl Batches for PolicyData {
    type Batch = ActBatch;

    fn len(&self) -> usize {
        self.samples.len
    }

    fn batch(&self, indices: &[usize], device: &Device) -> ActBatch {
        let s = &self.samples;
        let (b, c, d) = (indices.len(), self.chunk, self.dims);
        let tactile = (d.fingers > 0)
            .then(|| gather_rows(&s.tactile, d.fingers * d.latent, indices, device).reshape([b, d.fingers, d.latent]));
        let pad: Vec<bool> = indices.iter().flat_map(|&i| s.pad[i * c..(i + 1) * c].iter().copied()).collect();
        ActBatch {
            proprio: gather_rows(&s.proprio, d.proprio, indices, device),
            tactile,
            actions: gather_rows(&s.actions, c * d.action, indices, device).reshape([b, c, d.action]),
            pad: Tensor::<2, Bool>::from_bool(TensorData::new(pad, [b, c]), device),
        }
    }
}

/// What [`train_policy`] learns from.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInputs<'a> {
    /// Robot co-training demonstrations (absent for human-only tasks).
    pub robot: Option<Source<'a>>,
    /// Human co-training demonstrations (absent for the robot-only variant).
    pub human: Option<Source<'a>>,
    /// The robot encoder rollouts encode the skin with, for a tactile policy of a
    /// task without robot demonstrations (otherwise the robot latents name theirs).
    pub robot_encoder: Option<&'a Path>,
}

fn benchmark_robot_fps() -> u32 {
    Embodiment::Robot.default_fps()
}

/// A [`PolicySpec::task`]: a [`TaskSpec`], or the bare name of a benchmark task.
/// Errors name the field: `task: ...`.
fn task_or_benchmark_name<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<TaskSpec, D::Error> {
    use serde::de::Error;
    match serde_json::Value::deserialize(d)? {
        serde_json::Value::String(name) => Task::from_name(&name)
            .map(Task::spec)
            .ok_or_else(|| D::Error::custom(format!("task: {name:?} is not a benchmark task, and no task spec"))),
        value => TaskSpec::deserialize(value).map_err(|e| D::Error::custom(format!("task: {e}"))),
    }
}

fn check_inputs(
    inputs: &PolicyInputs<'_>,
    task: &TaskSpec,
    variant: Variant,
    cfg: &PolicyConfig,
    run: &Path,
) -> Result<()> {
    let tactile = variant.uses_tactile() && cfg.tactile;
    let refuse = |reason: String| Err(ModelError::Input { reason, path: run.into() });
    if cfg.relative_actions && !task.action.allows_relative() {
        return Err(ModelError::config(
            "policy.relative_actions",
            true,
            format!(
                "the {task} task's actions are not fingertip positions and the wrist, so they have no relative form"
            ),
        ));
    }
    if task.actions_per_chunk == 0 || task.actions_per_chunk > cfg.chunk || task.control_hz == 0 {
        return refuse(format!(
            "the {task} task executes {} actions per chunk at {} Hz; it needs 1 to {} (policy.chunk) at 1 Hz or more",
            task.actions_per_chunk, task.control_hz, cfg.chunk
        ));
    }
    if let (Some(r), Some(h)) = (inputs.robot, inputs.human)
        && r.dataset.spec().action_names != h.dataset.spec().action_names
    {
        return Err(ModelError::Input {
            reason: format!(
                "meta/info.json: action names {:?} differ from the robot demonstrations' {:?} ({})",
                h.dataset.spec().action_names,
                r.dataset.spec().action_names,
                r.path.display()
            ),
            path: h.path.into(),
        });
    }
    if inputs.human.is_some() != variant.uses_human() {
        return refuse(format!("the {variant} variant {} human demonstrations", need(variant.uses_human())));
    }
    if inputs.robot.is_none() && inputs.human.is_none() {
        return refuse("no demonstrations given".into());
    }
    for source in [inputs.robot, inputs.human].into_iter().flatten() {
        if source.latents.is_some() != tactile {
            let without =
                if variant.uses_tactile() && !cfg.tactile { " without touch (policy.tactile false)" } else { "" };
            return refuse(format!("the {variant} variant{without} {} tactile latents", need(tactile)));
        }
    }
    if let (Some((r, _)), Some((h, path))) =
        (inputs.robot.and_then(|r| r.latents), inputs.human.and_then(|h| h.latents))
        && r.dim != h.dim
    {
        return Err(ModelError::Input {
            reason: format!("latents: dimension {} differs from the robot latents' {}", h.dim, r.dim),
            path: path.into(),
        });
    }
    if let (Some(want), Some((latents, path))) = (variant.aligned_glove(), inputs.human.and_then(|h| h.latents)) {
        let aligned = latents.metadata.get("aligned").is_some_and(|v| v == "true");
        if aligned != want {
            return Err(ModelError::Input {
                reason: format!(
                    "the {variant} variant needs {} glove latents (`tactalign {}`)",
                    if want { "aligned" } else { "raw" },
                    if want { "align" } else { "encode" }
                ),
                path: path.into(),
            });
        }
    }
    Ok(())
}

fn need(yes: bool) -> &'static str {
    if yes { "needs" } else { "takes no" }
}

/// Trains the `variant` policy of `task` on `inputs`, reading the touch and
/// position of `fingers` (SPEC 1.6: all four), writing
/// checkpoints under `run` (`resume`: continue its last checkpoint, whose config
/// must match).
#[allow(clippy::too_many_arguments)]
pub fn train_policy(
    inputs: &PolicyInputs<'_>,
    task: &TaskSpec,
    variant: Variant,
    fingers: &[Finger],
    cfg: &PolicyConfig,
    run: &Path,
    resume: bool,
    device: &Device,
) -> Result<Policy> {
    cfg.validate()?;
    check_inputs(inputs, task, variant, cfg, run)?;
    let human = match (inputs.human, inputs.robot) {
        (Some(h), Some(r)) => Retarget {
            shift: if task.has_wrist() {
                wrist_shift(mean_wrist_rotation(&h, task)?, mean_wrist_rotation(&r, task)?)
            } else {
                Quat::IDENTITY
            },
            pace: if cfg.retime_human { pace(&h, &r, task)? } else { 1.0 },
        },
        _ if cfg.retime_human => {
            return Err(ModelError::config(
                "policy.retime_human",
                true,
                "retiming needs both human and robot demonstrations of the task",
            ));
        }
        _ => Retarget::IDENTITY,
    };
    let mut all = Samples::default();
    let mut counts = BTreeMap::new();
    let mut paths = Vec::new();
    if fingers.is_empty() {
        return Err(ModelError::config("fingers", "[]", "the policy must read at least one fingertip"));
    }
    for (source, retarget) in [(inputs.robot, Retarget::IDENTITY), (inputs.human, human)] {
        let Some(source) = source else { continue };
        let s = samples(&source, task, &finger_slots(&source, fingers)?, cfg, retarget)?;
        counts.insert(source.dataset.spec().embodiment.name().to_string(), s.len);
        paths.push(crate::fs::relative_to(source.path, run));
        paths.extend(source.latents.map(|(_, p)| crate::fs::relative_to(p, run)));
        all.extend(s);
    }
    let Some(main) = inputs.robot.or(inputs.human) else {
        return Err(ModelError::Input { reason: "no demonstrations given".into(), path: run.into() });
    };
    let first = main.dataset.spec();
    let latent_dim = main.latents.map_or(0, |(l, _)| l.dim);
    let dims = ActDims {
        proprio: observed_dim(cfg, task, fingers.len()),
        fingers: if latent_dim > 0 { fingers.len() } else { 0 },
        latent: latent_dim,
        action: first.action_dim(),
    };
    let norm = PolicyNorm {
        proprio: Standardizer::fit(&all.proprio, dims.proprio, 1e-3),
        tactile: (latent_dim > 0).then(|| Standardizer::fit(&all.tactile, latent_dim, 1e-6)),
        action: Standardizer::fit(&all.actions, action_columns(cfg, dims.action), 1e-3),
    };
    norm.proprio.apply_in_place(&mut all.proprio);
    if let Some(t) = &norm.tactile {
        t.apply_in_place(&mut all.tactile);
    }
    norm.action.apply_in_place(&mut all.actions);

    let robot_encoder = inputs
        .robot
        .and_then(|r| r.latents)
        .and_then(|(l, _)| l.metadata.get("encoder"))
        .map(PathBuf::from)
        .or_else(|| inputs.robot_encoder.filter(|_| latent_dim > 0).map(Path::to_path_buf))
        .map(|encoder| crate::fs::relative_to(&encoder, run));
    // The robot's frame rate and sensor: its demonstrations', or for a tactile policy
    // of a task without them, those of the recordings its encoder learnt from.
    let robot_recording = match (inputs.robot, inputs.robot_encoder) {
        (Some(r), _) => Some(r.dataset.spec().clone()),
        (None, Some(encoder)) if latent_dim > 0 => {
            let recording = crate::encoder::recording_spec(encoder)?;
            if recording.embodiment != Embodiment::Robot {
                return Err(ModelError::Input {
                    reason: format!("this is the {} encoder; a policy reads the robot's", recording.embodiment),
                    path: encoder.into(),
                });
            }
            Some(recording)
        }
        (None, _) => None,
    };
    let spec = PolicySpec {
        task: task.clone(),
        variant,
        action_names: first.action_names.clone(),
        fingers: fingers.to_vec(),
        latent_dim,
        proprio_dim: dims.proprio,
        wrist_shift: human.shift.to_array(),
        human_pace: human.pace,
        robot_encoder,
        robot_sensor: robot_recording.as_ref().map(|r| r.sensor.clone()),
        robot_fps: robot_recording.as_ref().map_or_else(benchmark_robot_fps, |r| r.fps),
        inputs: paths,
        samples: counts,
        policy: cfg.clone(),
    };
    if resume {
        let config = checkpoint::last_config(run)?;
        let mut saved: PolicySpec = read_json(&config)?;
        // Paths an earlier build recorded as given, as this one records them.
        let now = |p: &PathBuf| crate::fs::relative_to(&crate::fs::resolve_recorded(p, run), run);
        saved.inputs = saved.inputs.iter().map(now).collect();
        saved.robot_encoder = saved.robot_encoder.as_ref().map(now);
        checkpoint::check_resumable(&saved, &spec, &config)?;
    }
    let json_err = |source| ModelError::Json { source, path: run.into() };
    let artifacts = Artifacts {
        config: serde_json::to_value(&spec).map_err(json_err)?,
        files: vec![(NORMALIZATION_FILE.into(), serde_json::to_vec_pretty(&norm).map_err(json_err)?)],
    };
    let train_device = device.clone().autodiff();
    train_device.seed(cfg.train.seed);
    let model = Act::new(cfg, dims, &train_device);
    let data = PolicyData { samples: all, dims, chunk: cfg.chunk };
    let model = fit(model, &data, None, &artifacts, &cfg.train, run, resume)?;
    Ok(Policy { spec, norm, model: model.valid(), device: device.clone(), run: run.to_path_buf() })
}

/// A trained policy, ready to act.
#[derive(Debug)]
pub struct Policy {
    /// What it was trained on and how.
    pub spec: PolicySpec,
    /// Input and output normalisation.
    pub norm: PolicyNorm,
    model: Act,
    device: Device,
    /// Its run directory (`RUN` of `RUN/checkpoints/<step>/pretrained_model`).
    run: PathBuf,
}

impl Policy {
    /// Loads the policy that `path` names (run, checkpoint or `pretrained_model`).
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        let dir = checkpoint::resolve_pretrained(path)?;
        let spec: PolicySpec = read_json(&dir.join(CONFIG_FILE))?;
        spec.policy.validate()?;
        limits::counts(
            "config",
            &[
                ("proprio_dim", spec.proprio_dim, MAX_WIDTH),
                ("action_names", spec.action_names.len(), 64),
                // Zero for a policy without touch.
                ("latent_dim", spec.latent_dim.max(1), MAX_WIDTH),
            ],
        )?;
        let per_frame = proprio_dim(&spec.task, spec.fingers.len());
        if spec.proprio_dim != observed_dim(&spec.policy, &spec.task, spec.fingers.len()) {
            return Err(ModelError::Input {
                reason: format!(
                    "proprio_dim {} is not policy.history {} x {per_frame} (the {} fingertips' positions{}){}",
                    spec.proprio_dim,
                    spec.policy.history,
                    spec.fingers.len(),
                    if spec.task.has_wrist() { " and the wrist rotation" } else { "" },
                    if spec.policy.privileged { " plus the privileged object pose and forces" } else { "" }
                ),
                path: dir.join(CONFIG_FILE),
            });
        }
        let norm: PolicyNorm = read_json(&dir.join(NORMALIZATION_FILE))?;
        let norm_path = dir.join(NORMALIZATION_FILE);
        norm.proprio.check(spec.proprio_dim, "proprio", &norm_path)?;
        norm.action.check(action_columns(&spec.policy, spec.action_names.len()), "action", &norm_path)?;
        match &norm.tactile {
            Some(tactile) => tactile.check(spec.latent_dim, "tactile", &norm_path)?,
            None if spec.latent_dim > 0 => {
                return Err(ModelError::Input {
                    reason: format!("tactile: missing, the config has latent_dim {}", spec.latent_dim),
                    path: norm_path,
                });
            }
            None => {}
        }
        let policy = Self::init(spec, norm, device);
        let model = checkpoint::load_weights(policy.model, &dir.join(WEIGHTS_FILE))?;
        // RUN of RUN/checkpoints/<step>/pretrained_model.
        let run = checkpoint::run_of(&dir);
        Ok(Self { model, run, ..policy })
    }

    /// A policy of `spec` with freshly initialised weights (for latency benchmarks
    /// and tests; [`Self::load`] for a trained one).
    pub fn init(spec: PolicySpec, norm: PolicyNorm, device: &Device) -> Self {
        let dims = ActDims {
            proprio: spec.proprio_dim,
            fingers: if spec.latent_dim > 0 { spec.fingers.len() } else { 0 },
            latent: spec.latent_dim,
            action: spec.action_names.len(),
        };
        let model = Act::new(&spec.policy, dims, device);
        Self { spec, norm, model, device: device.clone(), run: PathBuf::from(".") }
    }

    /// The robot encoder its rollouts encode the skin with, where it lies now:
    /// [`PolicySpec::robot_encoder`] from the run directory it was loaded from (a
    /// path an earlier build recorded as given is kept where it still exists).
    pub fn robot_encoder(&self) -> Option<PathBuf> {
        Some(crate::fs::resolve_recorded(self.spec.robot_encoder.as_ref()?, &self.run))
    }

    /// The network (inference copy).
    pub fn network(&self) -> &Act {
        &self.model
    }

    /// The chunk of `C` absolute actions `(C, A)` row-major for one observation:
    /// `proprio` `[P]` (the policy's fingertip positions, the wrist rotation vector
    /// for wrist tasks, of each history frame newest first; then, for a privileged
    /// policy, [`data::privileged_state`]), for tactile policies
    /// their latents `[F * d]`, and `current` `[A]`, where the hand is now in action
    /// space ([`data::hand_state`] of the fingertips the actions command,
    /// [`tactalign_data::task::ActionSpace::fingers`]; what relative actions are added to).
    pub fn act(&self, proprio: &[f32], tactile: Option<&[f32]>, current: &[f32]) -> Vec<f32> {
        let p = self.norm.proprio.apply(proprio);
        let proprio = Tensor::<2>::from_data(TensorData::new(p, [1, self.spec.proprio_dim]), &self.device);
        let tactile = match (&self.norm.tactile, tactile) {
            (Some(norm), Some(t)) => {
                let t = norm.apply(t);
                let shape = [1, self.spec.fingers.len(), self.spec.latent_dim];
                Some(Tensor::<3>::from_data(TensorData::new(t, shape), &self.device))
            }
            _ => None,
        };
        let mut chunk: Vec<f32> = self.model.act(proprio, tactile).into_data().iter::<f32>().collect();
        self.norm.action.unapply_in_place(&mut chunk);
        if self.spec.policy.relative_actions {
            for action in chunk.chunks_exact_mut(self.spec.action_names.len()) {
                to_absolute(&self.spec.task, current, action);
            }
        }
        chunk
    }
}

/// Width of the policy's proprioception input `P` (see [`PolicySpec::proprio_dim`]).
fn observed_dim(cfg: &PolicyConfig, task: &TaskSpec, fingers: usize) -> usize {
    cfg.history * proprio_dim(task, fingers) + if cfg.privileged { privileged_dim(fingers) } else { 0 }
}

/// Columns of the action statistics for `A`-dimensional actions: `A`, or `C * A`
/// for relative actions (see [`PolicyNorm::action`]).
fn action_columns(cfg: &PolicyConfig, action: usize) -> usize {
    if cfg.relative_actions { cfg.chunk * action } else { action }
}

#[cfg(test)]
mod tests {
    use tactalign_data::task::ActionSpace;

    use super::*;

    #[derive(Debug, Deserialize)]
    struct Written {
        #[serde(deserialize_with = "task_or_benchmark_name")]
        task: TaskSpec,
    }

    #[test]
    fn a_task_reads_as_its_spec_or_as_an_earlier_build_s_benchmark_name() {
        let read = |json: &str| serde_json::from_str::<Written>(json).map(|w| w.task).map_err(|e| e.to_string());
        assert_eq!(read(r#"{"task": "insertion"}"#), Ok(Task::Insertion.spec()));
        let pour = TaskSpec { name: "pour".into(), control_hz: 20, actions_per_chunk: 5, action: ActionSpace::Other };
        assert_eq!(read(&serde_json::json!({ "task": pour }).to_string()), Ok(pour));
        for (json, says) in [
            (r#"{"task": "pour"}"#, "task: \"pour\" is not a benchmark task"),
            (r#"{"task": {"name": "pour"}}"#, "task: missing field `control_hz`"),
        ] {
            let err = read(json).unwrap_err();
            assert!(err.contains(says), "{err}");
        }
    }
}
