//! `tactalign`: turn tactile-glove demonstrations into robot-hand policies.
//!
//! The binary is thin: each subcommand loads its inputs, calls one library stage
//! and writes its outputs.

mod pipeline;
mod sensitivity;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use tactalign_data::lerobot::{WriteOptions, read_dataset, write_dataset};
use tactalign_data::pairs::{PairConfig, Pairs};
use tactalign_data::preprocess::SignalConfig;
use tactalign_data::recording::{Dataset, Embodiment, Finger, ObjectCategory};
use tactalign_data::sample::sample_dataset;
use tactalign_data::summary::summarize;
use tactalign_data::task::Task;
use tactalign_models::align::LatentMap;
use tactalign_models::align::baseline::BaselineMaps;
use tactalign_models::align::flow::{Flow, FlowConfig, train_flow, train_reflow};
use tactalign_models::align::pairs::{load_pairs, oracle_recordings, pair_recordings, save_pairs};
use tactalign_models::encoder::{Encoder, EncoderConfig, resume_spec, train_encoder};
use tactalign_models::eval::alignment::{
    AlignmentReport, Baselines, ForceSet, Oracle, OracleForce, Subsamples, euler_steps_sweep, evaluate_alignment,
    force_transfer,
};
use tactalign_models::eval::embedding::Method;
use tactalign_models::eval::encoder::{EncoderEvalConfig, evaluate_encoder};
use tactalign_models::eval::policy::{ObjectResult, RolloutPlan, evaluate_expert, evaluate_policy, open_loop};
use tactalign_models::latents::Latents;
use tactalign_models::policy::data::Source;
use tactalign_models::policy::{Policy, PolicyConfig, PolicyInputs, PolicySpec, Variant, train_policy};
use tactalign_models::probe::ProbeConfig;
use tactalign_models::train::TrainConfig;
use tactalign_models::{Backend, device};
use tactalign_report::alignment::AlignmentPlots;
use tactalign_sim::synth::{DatasetPaths, MANIFEST, Manifest, Preset, Role, SynthConfig, synth};

/// Training allocates and frees activations of megabytes every step; mimalloc
/// reuses that memory where glibc's malloc maps and zeroes fresh pages each
/// time (about a tenth of a flow training step at batch 4,096).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// A count flag's parser: `1..=max`, so that a size past any real run is refused
/// before anything is allocated.
fn count(max: u64) -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=max)
}

/// Force-labelled recordings of both embodiments with their encoders: a force
/// probe trained on robot latents is applied to glove latents, raw and aligned.
/// All four or none.
#[derive(Debug, clap::Args)]
struct ForceArgs {
    /// The robot's force-labelled recording (the benchmark's `force_robot`).
    #[arg(long, requires_all = ["human_force", "robot_encoder", "human_encoder"])]
    robot_force: Option<PathBuf>,
    /// The glove's force-labelled recording (the benchmark's `force_human`).
    #[arg(long, requires_all = ["robot_force", "robot_encoder", "human_encoder"])]
    human_force: Option<PathBuf>,
    /// The robot encoder that made the robot latents.
    #[arg(long, requires_all = ["robot_force", "human_force", "human_encoder"])]
    robot_encoder: Option<PathBuf>,
    /// The glove encoder that made the glove latents.
    #[arg(long, requires_all = ["robot_force", "human_force", "robot_encoder"])]
    human_encoder: Option<PathBuf>,
}

impl ForceArgs {
    /// Robot recording, glove recording, robot encoder, glove encoder; `None`
    /// unless all four were given (clap enforces all or none).
    fn paths(&self) -> Option<[&Path; 4]> {
        Some([
            self.robot_force.as_deref()?,
            self.human_force.as_deref()?,
            self.robot_encoder.as_deref()?,
            self.human_encoder.as_deref()?,
        ])
    }
}

/// `tactalign --version`: the version and the commit it was built from.
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("TACTALIGN_COMMIT"), ")");

/// TactAlign: tactile human-to-robot policy transfer.
#[derive(Debug, Parser)]
#[command(name = "tactalign", version = VERSION, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Let a manifest (`--data DIR`) name datasets outside its directory: absolute
    /// paths, `..` and links out are followed. Without it such a manifest is refused.
    #[arg(long, global = true)]
    allow_outside_datasets: bool,
}

/// Set once from `--allow-outside-datasets`, for every manifest this process reads
/// (the pipeline's stages included).
static OUTSIDE_DATASETS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

#[derive(Debug, Subcommand)]
enum Command {
    /// The whole method, stage by stage: generate the benchmark (or read `--data`),
    /// train and evaluate both encoders, encode, pair, train the flow and the oracle's,
    /// evaluate the alignment (`OUT/report/alignment.{json,md}` and plots); with
    /// `--policies` also the four policy variants per task and their rollouts. A
    /// stage whose output exists is skipped (delete it to run it again); training
    /// resumes from its last checkpoint.
    Pipeline {
        /// Size of everything: `tiny` (seconds), `default` (the demo), `paper`.
        #[arg(long, default_value = "default")]
        preset: Preset,
        /// Run directory (datasets too, unless `--data`).
        #[arg(long)]
        out: PathBuf,
        /// A directory with a benchmark-style `manifest.json` naming your own LeRobot
        /// datasets (roles `play`, `alignment`, `force`, `cotrain`); default: generate
        /// the benchmark into `--out`.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Seed of the generated benchmark.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Train the oracle flow on pairs matched by ground-truth force (the ceiling;
        /// needs force in the alignment recordings). Default: on for the generated
        /// benchmark, off with `--data`.
        #[arg(long)]
        oracle: Option<bool>,
        /// Also train the four policy variants per task and roll them out.
        #[arg(long)]
        policies: bool,
        /// At most this many stages run side by side, each as its own process
        /// printing into `OUT/logs/` and starting once the stages it reads have
        /// ended (1: one after another, in this process). Default: 2 on two or
        /// more cores.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        jobs: Option<u64>,
    },
    /// Summarise a LeRobot v3.0 dataset: episodes, frames, features, tasks,
    /// objects, contact share per fingertip and tactile norm ranges.
    Info {
        /// Dataset directory (the one holding `meta/` and `data/`).
        dir: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Generate the synthetic benchmark: play data, alignment and co-training
    /// demonstrations for both embodiments, and the force-labelled sets, as LeRobot
    /// v3.0 datasets listed in `OUT/manifest.json`.
    Synth {
        /// Size: `tiny` (seconds, for tests), `default` (the demo), `paper` (the paper's counts).
        #[arg(long, default_value = "default")]
        preset: Preset,
        /// Random seed; the same seed writes the same bytes.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Write into an existing output directory, replacing its datasets.
        #[arg(long)]
        overwrite: bool,
        /// Record the object pose in every task demonstration, not only in the
        /// alignment set's (for privileged diagnosis policies, `train-policy
        /// --privileged`; the default, as the paper, leaves it unknown elsewhere).
        #[arg(long)]
        object_pose_everywhere: bool,
    },
    /// Write a random but valid dataset (right shapes and ranges, no physics) to
    /// try the data layer and other tools on, then summarise it.
    Sample {
        /// Which embodiment's schema to use.
        #[arg(long, default_value = "robot")]
        embodiment: Embodiment,
        /// Number of episodes.
        #[arg(long, default_value_t = 4, value_parser = count(10_000))]
        episodes: usize,
        /// Frames per episode.
        #[arg(long, default_value_t = 200, value_parser = count(100_000))]
        frames: usize,
        /// Random seed; the same seed writes the same bytes.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output dataset directory.
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing dataset at `--out` (only once the new one is complete).
        #[arg(long)]
        overwrite: bool,
    },
    /// Train one embodiment's tactile encoder (JEPA with an EMA target, plus a
    /// reconstruction decoder) on its play and alignment recordings. Writes
    /// `OUT/checkpoints/<step>/{pretrained_model,training_state}`, `OUT/checkpoints/last`
    /// and `OUT/metrics.jsonl`.
    TrainEncoder {
        /// Whose encoder: `human` (glove) or `robot` (skin).
        #[arg(long)]
        embodiment: Embodiment,
        /// A benchmark directory (with `manifest.json`): its `play` and `alignment`
        /// recordings of the embodiment are used.
        #[arg(long, conflicts_with = "dataset")]
        data: Option<PathBuf>,
        /// Recordings to train on instead of `--data` (repeat the flag).
        #[arg(long)]
        dataset: Vec<PathBuf>,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Encode a recording with a trained encoder: one latent per fingertip per
    /// frame, written as safetensors (`latents`, `episode_index`, `frame_index`,
    /// `fingertip`).
    Encode {
        /// Encoder: a run directory, a checkpoint directory or a `pretrained_model` directory.
        #[arg(long)]
        encoder: PathBuf,
        /// The recording (LeRobot v3.0 dataset directory).
        #[arg(long)]
        dataset: PathBuf,
        /// Output file (`.safetensors`).
        #[arg(long)]
        out: PathBuf,
        /// `cpu` or `cuda`.
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// Does the latent carry touch? On a held-out force-labelled recording: the
    /// decoder's reconstruction error, and a small probe recovering force and
    /// contact from the latent versus from the raw window. Writes
    /// `REPORT/encoder_<embodiment>.{json,md}` and the training curves as PNG.
    EvalEncoder {
        /// Encoder run directory (its `metrics.jsonl` is plotted; probes are trained under `ENCODER/probes`).
        #[arg(long)]
        encoder: PathBuf,
        /// Held-out recording with force labels (the benchmark's `force_<embodiment>`).
        #[arg(long)]
        dataset: PathBuf,
        /// Report directory [default: `report` beside the encoder run].
        #[arg(long)]
        report: Option<PathBuf>,
        /// Probe size: `tiny`, `default` or `paper`.
        #[arg(long, default_value = "default")]
        preset: Preset,
        /// Seeded probe runs per input.
        #[arg(long, default_value_t = 5, value_parser = count(1_000))]
        seeds: usize,
        /// `cpu` or `cuda`.
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// Pseudo-pairs between human and robot alignment recordings from hand–object
    /// motion (SPEC 1.4): per-task pose normalisation, transition similarity, the N
    /// nearest robot transitions under delta, the contact filter.
    Pairs {
        /// Human alignment recording (object pose known).
        #[arg(long)]
        human: PathBuf,
        /// Robot alignment recording.
        #[arg(long)]
        robot: PathBuf,
        /// Output pairs file (`.safetensors`).
        #[arg(long)]
        out: PathBuf,
        /// Weight of the motion terms in the similarity.
        #[arg(long, default_value_t = 1.0)]
        lambda: f64,
        /// Robot transitions kept per human transition.
        #[arg(long, default_value_t = 3, value_parser = count(1_000))]
        n_nearest: usize,
        /// Largest similarity kept.
        #[arg(long, default_value_t = 2.0)]
        delta: f64,
        /// Pair by ground-truth force instead (the oracle coupling: each glove
        /// sample with the `--n-nearest` robot samples of the same fingertip nearest
        /// in force). A ceiling for evaluation, not the method.
        #[arg(long)]
        oracle: bool,
        /// Seed of the oracle's random tie-breaks.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Train the rectified flow that carries glove latents into the robot's latent
    /// space, on pseudo-pairs (SPEC 1.5).
    TrainFlow {
        /// Latents of the human alignment recording (`tactalign encode`).
        #[arg(long)]
        human_latents: PathBuf,
        /// Latents of the robot alignment recording.
        #[arg(long)]
        robot_latents: PathBuf,
        /// Pairs file (`tactalign pairs`).
        #[arg(long)]
        pairs: PathBuf,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Reflow (optional): train a second flow, from a trained flow's weights, on
    /// the coupling (h, g(h)) that the trained flow makes of glove latents. Its
    /// paths are straighter, so fewer Euler steps (`align --steps`) lose less.
    Reflow {
        /// The trained flow: a run directory, a checkpoint directory or a
        /// `pretrained_model` directory.
        #[arg(long)]
        flow: PathBuf,
        /// Glove latents to couple (those of the human alignment recording).
        #[arg(long)]
        human_latents: PathBuf,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Carry glove latents into the robot latent space with a trained flow.
    Align {
        /// Flow: a run directory, a checkpoint directory or a `pretrained_model` directory.
        #[arg(long)]
        flow: PathBuf,
        /// Glove latents (`tactalign encode`).
        #[arg(long)]
        latents: PathBuf,
        /// Output latents file.
        #[arg(long)]
        out: PathBuf,
        /// Euler steps (default: the flow's own, 100 at the default preset); fewer
        /// is faster, see `report/alignment.md` for what it costs.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        steps: Option<u64>,
        /// `cpu` or `cuda`.
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// Measure the alignment: exact EMD between glove, aligned glove and robot
    /// latents (with the robot-robot floor), and the pairs' coverage. Writes
    /// `REPORT/alignment.{json,md}`.
    EvalAlignment {
        /// Flow: a run directory, a checkpoint directory or a `pretrained_model` directory.
        #[arg(long)]
        flow: PathBuf,
        /// Glove latents (for example of the human alignment recording).
        #[arg(long)]
        human_latents: PathBuf,
        /// Robot latents.
        #[arg(long)]
        robot_latents: PathBuf,
        /// The pairs file the flow was trained on.
        #[arg(long)]
        pairs: PathBuf,
        /// Report directory.
        #[arg(long)]
        report: PathBuf,
        /// Points per side in each EMD subsample.
        #[arg(long, default_value_t = 1000, value_parser = count(10_000))]
        samples: usize,
        /// Seeded subsamples averaged (and seeded force-probe runs).
        #[arg(long, default_value_t = 5, value_parser = count(1_000))]
        seeds: usize,
        /// The 2-D embedding of the plots and of the 2-D EMD: `umap` (as the
        /// paper) or `pca`.
        #[arg(long, default_value_t = Method::Umap)]
        embedding: Method,
        /// The force probe across embodiments (all four or none).
        #[command(flatten)]
        force: ForceArgs,
        /// Force-probe schedule: `tiny`, `default` or `paper` (the paper's 100k steps
        /// at lr 1e-4).
        #[arg(long, default_value = "default")]
        probe_preset: Preset,
        /// A flow trained on the oracle coupling (`pairs --oracle`): its figures
        /// are reported beside ours as the ceiling.
        #[arg(long)]
        oracle_flow: Option<PathBuf>,
        /// `cpu` or `cuda`.
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// The paper's sensitivity tables: for each `--lambda` (at delta 2.0) and each
    /// `--delta` (at lambda 1.0), pseudo-pairs, a flow trained on them and its
    /// latent-space EMD reduction. Pairs files and flow runs go under `--out`
    /// (finished ones are reused, training resumes); the tables go to
    /// `REPORT/sensitivity.{json,md}`.
    Sensitivity(sensitivity::SensitivityArgs),
    /// Train an ACT policy for one task and variant on the benchmark's co-training
    /// demonstrations (SPEC 1.6): `robot_only`, `no_tactile` (proprioception only),
    /// `no_alignment` (raw glove latents) or `full` (glove latents through the flow).
    /// Encoders and flow stay frozen: tactile variants read latents files.
    TrainPolicy {
        /// A benchmark directory (with `manifest.json`): its `cotrain` recordings of the task.
        #[arg(long)]
        data: PathBuf,
        /// `pivoting`, `insertion`, `lid_closing` or `light_bulb`.
        #[arg(long, value_parser = parse_task)]
        task: Task,
        /// `robot_only`, `no_tactile`, `no_alignment` or `full`.
        #[arg(long)]
        variant: Variant,
        /// Latents of the robot co-training recording (`tactalign encode`); tactile variants.
        #[arg(long)]
        robot_latents: Option<PathBuf>,
        /// The robot encoder rollouts encode the skin with, for a tactile policy of a
        /// task without robot demonstrations (`light_bulb`); otherwise the robot
        /// latents name theirs.
        #[arg(long)]
        robot_encoder: Option<PathBuf>,
        /// Latents of the human co-training recording: raw (`tactalign encode`) for
        /// `no_alignment`, aligned (`tactalign align`) for `full`.
        #[arg(long)]
        human_latents: Option<PathBuf>,
        /// Fingertips whose touch and position the policy reads, comma-separated
        /// [default: all four, SPEC 1.6]. The paper's appendix uses `index` for
        /// pivoting and `thumb,index,middle` for insertion.
        #[arg(long, value_delimiter = ',', value_parser = parse_finger)]
        fingers: Vec<Finger>,
        /// Frames of proprioception the policy reads, one control period apart
        /// (1: the current frame only, as ACT).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
        history: u16,
        /// Predict each chunk relative to where the hand is when it is predicted
        /// (positions minus the current ones, the wrist rotation from the current
        /// one; statistics per chunk step) instead of as absolute targets (ACT's).
        #[arg(long)]
        relative_actions: bool,
        /// Retime the human demonstrations to the robot's pace (the ratio of their
        /// mean durations of the task), so that a human chunk covers as much of the
        /// task as a robot one; needs both embodiments' demonstrations.
        #[arg(long)]
        retime_human: bool,
        /// Also read what only the simulator knows: the object pose and the true
        /// contact force of each fingertip (a diagnosis, not a deployable policy;
        /// the recordings need object poses on every frame, `synth
        /// --object-pose-everywhere`).
        #[arg(long)]
        privileged: bool,
        /// Read no tactile latents, only proprioception (a robot-only policy
        /// without touch, to measure what touch adds).
        #[arg(long)]
        proprio_only: bool,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Roll policies out in the benchmark: every object of the task, `--rollouts`
    /// seeded rollouts each, with the robot's skin model. Merges the results into
    /// `REPORT/policy.{json,md}` and plots a success and a failure per policy.
    EvalPolicy {
        /// Policy run directories (repeat the flag).
        #[arg(long, required = true)]
        policy: Vec<PathBuf>,
        /// Report directory.
        #[arg(long)]
        report: PathBuf,
        /// Rollouts per object.
        #[arg(long, default_value_t = 10, value_parser = count(100_000))]
        rollouts: usize,
        /// Seed of the rollouts' initial conditions (the same for every policy).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Robot encoder [default: the one the policy's robot latents came from].
        #[arg(long)]
        robot_encoder: Option<PathBuf>,
        /// Also roll out the scripted robot demonstrator on the same seeds, as the
        /// reference column.
        #[arg(long)]
        expert: bool,
        /// Object categories to roll out, comma-separated: `seen_by_both`,
        /// `human_only`, `unseen_by_both`.
        #[arg(long, value_delimiter = ',', value_parser = parse_category,
              default_value = "seen_by_both,human_only,unseen_by_both")]
        categories: Vec<ObjectCategory>,
        /// Instead of rolling out, replay the robot co-training recording of the
        /// policy's task in this benchmark directory (held-out demonstrations, for
        /// example `synth --seed 1`) and write the action error per chunk step to
        /// `REPORT/open_loop.{json,md}`.
        #[arg(long)]
        open_loop: Option<PathBuf>,
        /// Temporal ensembling with this weight decay (ACT's 0.01): the policy runs
        /// at every control step and averages the overlapping chunks' predictions
        /// [default: off, the task's actions per chunk executed open loop].
        #[arg(long)]
        temporal_ensemble: Option<f32>,
        /// `cpu` or `cuda`.
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
}

fn parse_category(s: &str) -> Result<ObjectCategory, String> {
    ObjectCategory::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| {
        let names: Vec<_> = ObjectCategory::ALL.iter().map(|c| c.name()).collect();
        format!("unknown object category {s:?}, expected one of {}", names.join(", "))
    })
}

fn parse_finger(s: &str) -> Result<Finger, String> {
    Finger::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
        let names: Vec<_> = Finger::ALL.iter().map(|f| f.name()).collect();
        format!("unknown finger {s:?}, expected one of {}", names.join(", "))
    })
}

fn parse_task(s: &str) -> Result<Task, String> {
    Task::from_name(s).ok_or_else(|| {
        let names: Vec<_> = Task::ALL.iter().map(|t| t.name()).collect();
        format!("unknown task {s:?}, expected one of {}", names.join(", "))
    })
}

/// What every training command takes.
#[derive(Debug, clap::Args)]
struct RunArgs {
    /// Run directory for checkpoints and metrics.
    #[arg(long)]
    out: PathBuf,
    /// Model and training size: `tiny`, `default` or `paper`.
    #[arg(long, default_value = "default")]
    preset: Preset,
    /// Override the preset's number of optimizer steps.
    #[arg(long, value_parser = count(tactalign_models::limits::MAX_STEPS as u64))]
    steps: Option<usize>,
    /// Seed of initialisation and of every step's randomness.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue the run in `--out` from its last checkpoint (the encoder takes its
    /// config and recordings from there; other flags are ignored).
    #[arg(long)]
    resume: bool,
    /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
    #[arg(long, default_value = "cpu")]
    device: Backend,
}

impl RunArgs {
    /// Applies `--seed` and `--steps` to a preset's training config.
    fn apply(&self, train: &mut TrainConfig) {
        train.seed = self.seed;
        if let Some(steps) = self.steps {
            train.steps = steps;
            train.warmup_steps = train.warmup_steps.min(steps / 10);
        }
    }
}

/// The `play` and `alignment` recordings of `embodiment` in a benchmark directory.
fn encoder_recordings(dir: &Path, embodiment: Embodiment) -> anyhow::Result<Vec<PathBuf>> {
    let path = dir.join(MANIFEST);
    let manifest = read_manifest(dir)?;
    let paths: Vec<PathBuf> = manifest
        .datasets
        .iter()
        .filter(|d| d.embodiment == embodiment && matches!(d.role, Role::Play | Role::Alignment))
        .map(|d| dir.join(&d.path))
        .collect();
    anyhow::ensure!(!paths.is_empty(), "{} lists no play or alignment recordings of the {embodiment}", path.display());
    Ok(paths)
}

fn train_encoder_command(
    w: &mut impl Write,
    embodiment: Embodiment,
    data: Option<PathBuf>,
    dataset: Vec<PathBuf>,
    run: &RunArgs,
) -> anyhow::Result<()> {
    let out = &run.out;
    let (datasets, cfg) = if run.resume {
        let spec = resume_spec(out).with_context(|| format!("cannot resume {}", out.display()))?;
        (spec.datasets, spec.encoder)
    } else {
        let datasets = match data {
            Some(dir) => encoder_recordings(&dir, embodiment)?,
            None => dataset,
        };
        anyhow::ensure!(!datasets.is_empty(), "give the recordings with --data DIR or --dataset DIR");
        let mut cfg = EncoderConfig::preset(run.preset);
        run.apply(&mut cfg.train);
        (datasets, cfg)
    };
    let started = std::time::Instant::now();
    let encoder = train_encoder(&datasets, &cfg, out, run.resume, &device(run.device)?)
        .with_context(|| format!("cannot train the encoder in {}", out.display()))?;
    anyhow::ensure!(
        encoder.spec.embodiment == embodiment,
        "the recordings are of the {}, not the {embodiment}",
        encoder.spec.embodiment
    );
    writeln!(
        w,
        "trained the {} encoder ({} steps, d = {}) in {:.1} s",
        encoder.spec.embodiment,
        cfg.train.steps,
        encoder.latent_dim(),
        started.elapsed().as_secs_f64()
    )?;
    writeln!(w, "checkpoint: {}", out.join("checkpoints/last/pretrained_model").display())?;
    writeln!(w, "metrics:    {}", out.join("metrics.jsonl").display())?;
    Ok(())
}

fn encode_command(
    w: &mut impl Write,
    encoder: &Path,
    dataset: &Path,
    out: &Path,
    backend: Backend,
) -> anyhow::Result<()> {
    let model = Encoder::load(encoder, &device(backend)?)
        .with_context(|| format!("cannot load the encoder {}", encoder.display()))?;
    let data = read_dataset(dataset).with_context(|| format!("cannot read dataset {}", dataset.display()))?;
    let mut latents = model.encode_dataset(&data, dataset)?;
    latents.metadata.insert("encoder".into(), encoder.display().to_string());
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    latents.save(out).with_context(|| format!("cannot write {}", out.display()))?;
    writeln!(w, "wrote {} latents (d = {}) to {}", latents.len(), latents.dim, out.display())?;
    Ok(())
}

fn eval_encoder_command(
    w: &mut impl Write,
    encoder: &Path,
    dataset: &Path,
    report: Option<PathBuf>,
    preset: Preset,
    seeds: usize,
    backend: Backend,
) -> anyhow::Result<()> {
    let model = Encoder::load(encoder, &device(backend)?)
        .with_context(|| format!("cannot load the encoder {}", encoder.display()))?;
    let data = read_dataset(dataset).with_context(|| format!("cannot read dataset {}", dataset.display()))?;
    let cfg = EncoderEvalConfig { probe: ProbeConfig::preset(preset), seeds, test_share: 0.2 };
    let result = evaluate_encoder(&model, &data, dataset, &cfg, &encoder.join("probes"))?;
    let report_dir = report.unwrap_or_else(|| encoder.parent().unwrap_or(Path::new(".")).join("report"));
    let md = tactalign_report::encoder::encoder_report(&report_dir, &result, &encoder.join("metrics.jsonl"))?;
    writeln!(w, "reconstruction: {:.1} % of the variance explained", 100.0 * result.recon_explained)?;
    for p in &result.probes {
        let [x, y, z] = p.force_l1.mean;
        writeln!(
            w,
            "probe on {:<10} ({:>4}-d): force L1 {x:.3} / {y:.3} / {z:.3} N, contact accuracy {:.3}",
            p.input, p.dim, p.contact_accuracy.mean
        )?;
    }
    writeln!(w, "report: {}", md.display())?;
    Ok(())
}

fn pairs_command(
    w: &mut impl Write,
    [human, robot, out]: [&Path; 3],
    cfg: PairConfig,
    oracle: Option<u64>,
) -> anyhow::Result<()> {
    let pairs = match oracle {
        Some(seed) => oracle_recordings(human, robot, &cfg, seed).context("cannot build the oracle coupling")?,
        None => pair_recordings(human, robot, &cfg).context("cannot extract pseudo-pairs")?,
    };
    save_pairs(&pairs, &cfg, out).with_context(|| format!("cannot write {}", out.display()))?;
    let c = pairs.counts;
    let unit = if oracle.is_some() { "samples    " } else { "transitions" };
    writeln!(w, "human {unit}        {:>9}", c.human_transitions)?;
    writeln!(w, "robot {unit}        {:>9}", c.robot_transitions)?;
    if oracle.is_none() {
        let (h, r) = (c.human_unknown_pose, c.robot_unknown_pose);
        writeln!(w, "  left out, pose unknown {h:>9} human, {r} robot")?;
    }
    writeln!(w, "  with a matching group  {:>9}", c.human_with_group)?;
    if oracle.is_some() {
        writeln!(w, "oracle: {} nearest in force {:>9}", cfg.n_nearest, c.within_delta)?;
    } else {
        writeln!(w, "pairs: {} nearest, S < {} {:>9}", cfg.n_nearest, cfg.delta, c.within_delta)?;
        writeln!(w, "  contact-consistent     {:>9}", c.contact_consistent)?;
    }
    for term in &pairs.skipped_terms {
        writeln!(w, "note: {term} does not vary in the robot's demonstrations, so S leaves it out")?;
    }
    writeln!(w, "wrote {}", out.display())?;
    Ok(())
}

fn read_latents(path: &Path) -> anyhow::Result<Latents> {
    Latents::load(path).with_context(|| format!("cannot read latents {}", path.display()))
}

fn train_flow_command(w: &mut impl Write, [human, robot, pairs_path]: [&Path; 3], run: &RunArgs) -> anyhow::Result<()> {
    let out = &run.out;
    let (h, r) = (read_latents(human)?, read_latents(robot)?);
    let pairs = load_pairs(pairs_path).with_context(|| format!("cannot read pairs {}", pairs_path.display()))?;
    let mut cfg = FlowConfig::preset(run.preset);
    run.apply(&mut cfg.train);
    let started = std::time::Instant::now();
    let flow = train_flow(&h, &r, &pairs, [human, robot, pairs_path], &cfg, out, run.resume, &device(run.device)?)
        .with_context(|| format!("cannot train the flow in {}", out.display()))?;
    writeln!(
        w,
        "trained the flow on {} pseudo-pairs ({} steps) in {:.1} s",
        flow.spec.n_pairs,
        cfg.train.steps,
        started.elapsed().as_secs_f64()
    )?;
    writeln!(w, "checkpoint: {}", out.join("checkpoints/last/pretrained_model").display())?;
    Ok(())
}

fn reflow_command(w: &mut impl Write, teacher_path: &Path, human: &Path, run: &RunArgs) -> anyhow::Result<()> {
    let device = device(run.device)?;
    let teacher = Flow::load(teacher_path, &device)
        .with_context(|| format!("cannot load the flow {}", teacher_path.display()))?;
    let mut train = FlowConfig::preset(run.preset).train;
    run.apply(&mut train);
    let started = std::time::Instant::now();
    let flow =
        train_reflow(&teacher, [teacher_path, human], &read_latents(human)?, &train, &run.out, run.resume, &device)
            .with_context(|| format!("cannot train the reflow in {}", run.out.display()))?;
    writeln!(
        w,
        "reflowed on {} couplings ({} Euler steps of the teacher, {} training steps) in {:.1} s",
        flow.spec.n_pairs,
        teacher.spec.flow.euler_steps,
        train.steps,
        started.elapsed().as_secs_f64()
    )?;
    writeln!(w, "checkpoint: {}", run.out.join("checkpoints/last/pretrained_model").display())?;
    Ok(())
}

fn align_command(
    w: &mut impl Write,
    flow: &Path,
    [latents, out]: [&Path; 2],
    steps: Option<u64>,
    backend: Backend,
) -> anyhow::Result<()> {
    let mut model =
        Flow::load(flow, &device(backend)?).with_context(|| format!("cannot load the flow {}", flow.display()))?;
    if let Some(steps) = steps {
        model.spec.flow.euler_steps = usize::try_from(steps)?;
    }
    let aligned = model.align(&read_latents(latents)?, latents)?;
    aligned.save(out).with_context(|| format!("cannot write {}", out.display()))?;
    writeln!(
        w,
        "aligned {} latents ({} Euler steps) into {}",
        aligned.len(),
        model.spec.flow.euler_steps,
        out.display()
    )?;
    Ok(())
}

fn eval_alignment_command(
    w: &mut impl Write,
    (flow, oracle_flow): (&Path, Option<&Path>),
    [human, robot, pairs_path]: [&Path; 3],
    report: &Path,
    (samples, seeds, embedding): (usize, usize, Method),
    force: Option<([&Path; 4], Preset)>,
    backend: Backend,
) -> anyhow::Result<()> {
    let dev = device(backend)?;
    let load_flow =
        |path: &Path| Flow::load(path, &dev).with_context(|| format!("cannot load the flow {}", path.display()));
    let model = load_flow(flow)?;
    let oracle = oracle_flow.map(load_flow).transpose()?;
    let (h, r) = (read_latents(human)?, read_latents(robot)?);
    let pairs = load_pairs(pairs_path).with_context(|| format!("cannot read pairs {}", pairs_path.display()))?;
    let steps = model.spec.flow.euler_steps;
    let mut sweep: Vec<usize> = [1, 2, 4, 8, 16].into_iter().filter(|&k| k < steps).collect();
    sweep.push(steps);
    // The maps that use no pairs, fitted on the same latents as the flow.
    let baselines = BaselineMaps::fit(&h.values, &r.values, h.dim)
        .with_context(|| format!("cannot fit the baselines on {} and {}", human.display(), robot.display()))?;
    let protocol = Subsamples { samples, seeds, embedding };
    // Our flow and the oracle's side by side (each on every core as well).
    let (ours, oracle_result) = rayon::join(
        || -> anyhow::Result<_> {
            let (mut result, embedded) = evaluate_alignment(&h, &r, &pairs, &model, Some(&baselines), protocol)?;
            result.euler_steps = euler_steps_sweep(&model, &h, &r, &result, &sweep)?;
            Ok((result, embedded))
        },
        // Only its latent-space figures are reported: the cheap, repeatable 2-D embedding.
        || {
            let protocol = Subsamples { embedding: Method::Pca, ..protocol };
            oracle.as_ref().map(|o| evaluate_alignment(&h, &r, &Pairs::default(), o, None, protocol))
        },
    );
    let (mut result, embedded) = ours?;
    if let (Some(o), Some(o_result)) = (&oracle, oracle_result) {
        let (o_result, _) = o_result?;
        result.oracle = Some(Oracle {
            n_pairs: o.spec.n_pairs,
            emd_after: o_result.emd_after,
            emd_gap_closed: o_result.emd_gap_closed,
            force_l1: None,
        });
    }
    let force = match force {
        Some(([robot_force, human_force, robot_encoder, human_encoder], probe_preset)) => {
            let load = |path: &Path| {
                Encoder::load(path, &dev).with_context(|| format!("cannot load the encoder {}", path.display()))
            };
            let read =
                |path: &Path| read_dataset(path).with_context(|| format!("cannot read dataset {}", path.display()));
            let (robot_model, human_model) = (load(robot_encoder)?, load(human_encoder)?);
            let (robot_data, human_data) = (read(robot_force)?, read(human_force)?);
            let sets = [
                ForceSet { encoder: &robot_model, dataset: &robot_data, path: robot_force },
                ForceSet { encoder: &human_model, dataset: &human_data, path: human_force },
            ];
            let cfg = EncoderEvalConfig { probe: ProbeConfig::preset(probe_preset), seeds, test_share: 0.2 };
            // The oracle's flow (if any), then the baselines, through the same probes.
            let mut also: Vec<&dyn LatentMap> = oracle.iter().map(|o| o as &dyn LatentMap).collect();
            also.extend(baselines.all().map(|b| b as &dyn LatentMap));
            let measured = force_transfer(&sets[0], &sets[1], &model, &also, &cfg, &report.join("force_probes"))?;
            result.force_l1 = Some(measured.l1);
            let mut errors = measured.also.into_iter();
            if let Some(o) = result.oracle.as_mut() {
                o.force_l1 = errors.next().map(|h2r_aligned| OracleForce { h2r_aligned });
            }
            if let Some(b) = result.baselines.as_mut() {
                b.all_mut().into_iter().zip(errors).for_each(|(figures, error)| figures.force_l1 = Some(error));
            }
            Some(measured.latents)
        }
        None => None,
    };
    result.mark_ties();
    // The first subsample of glove latents along the flow, at t = 0, 1/4, .. 1.
    let at: Vec<usize> = (0..=4).map(|k| k * steps / 4).collect();
    let subsample: Vec<f32> =
        embedded.human_rows.iter().flat_map(|&i| h.row(i).unwrap_or_default().iter().copied()).collect();
    let path: Vec<(f32, Vec<f32>)> =
        at.iter().map(|&k| k as f32 / steps as f32).zip(model.align_path(&subsample, steps, &at)).collect();
    let plots = AlignmentPlots { embedded: &embedded, path: &path, force: force.as_ref() };
    let md = tactalign_report::alignment::alignment_report(report, &result, &plots)?;
    print_alignment(w, &result)?;
    writeln!(w, "report: {}", md.display())?;
    Ok(())
}

/// The headline figures of an alignment report.
fn print_alignment(w: &mut impl Write, result: &AlignmentReport) -> anyhow::Result<()> {
    writeln!(
        w,
        "EMD(H, R) {:.3} -> EMD(g(H), R) {:.3} (floor {:.3}): reduction {:.1} %, gap closed {:.1} %",
        result.emd_before,
        result.emd_after,
        result.emd_floor,
        100.0 * result.emd_reduction,
        100.0 * result.emd_gap_closed
    )?;
    for row in &result.euler_steps {
        let (k, after, gap) = (row.steps, row.emd_after, 100.0 * row.emd_gap_closed);
        writeln!(w, "  {k:>3} Euler steps: EMD(g(H), R) {after:.3}, gap closed {gap:.1} %")?;
    }
    let e2 = &result.emd_2d;
    write!(w, "2-D embedding: EMD {:.4} -> {:.4}: reduction {:.1} %", e2.before, e2.after, 100.0 * e2.reduction)?;
    match e2.subsample_span() {
        Some((lo, hi)) => writeln!(w, " (subsamples {:.1} to {:.1} %)", 100.0 * lo, 100.0 * hi)?,
        None => writeln!(w)?,
    }
    let axes = |m: [f64; 3]| format!("{:.3} / {:.3} / {:.3}", m[0], m[1], m[2]);
    if let Some(f) = &result.force_l1 {
        writeln!(w, "force L1 (Fx / Fy / Fz, N): R->R {}", axes(f.r2r.mean))?;
        writeln!(w, "  H->R raw {} -> aligned {}", axes(f.h2r_raw.mean), axes(f.h2r_aligned.mean))?;
        let [a, b, c] = f.h2r_reduction.map(|x| 100.0 * x);
        writeln!(w, "  alignment cuts the H->R error by {a:.0} / {b:.0} / {c:.0} %")?;
    }
    for (kind, b) in result.baselines.iter().flat_map(Baselines::all) {
        let (after, gap, red_2d) = (b.emd_after, 100.0 * b.emd_gap_closed, 100.0 * b.emd_2d.reduction);
        write!(w, "baseline {}: EMD {after:.3}, gap closed {gap:.1} %, 2-D reduction {red_2d:.1} %", kind.title())?;
        match &b.force_l1 {
            Some(f) => writeln!(w, ", force L1 {}", axes(f.mean))?,
            None => writeln!(w)?,
        }
        if !b.matches_flow.is_empty() {
            writeln!(w, "  matches or beats the flow on: {}", b.matches_flow.join(", "))?;
        }
    }
    if let Some(o) = &result.oracle {
        writeln!(w, "oracle coupling: EMD(g(H), R) {:.3}, gap closed {:.1} %", o.emd_after, 100.0 * o.emd_gap_closed)?;
        if let Some(f) = &o.force_l1 {
            writeln!(w, "  H->R through the oracle flow {}", axes(f.h2r_aligned.mean))?;
        }
    }
    Ok(())
}

fn read_manifest(dir: &Path) -> anyhow::Result<Manifest> {
    let paths = if outside_datasets() { DatasetPaths::Anywhere } else { DatasetPaths::Inside };
    Ok(Manifest::read_with(dir, paths)?)
}

/// Whether `--allow-outside-datasets` is in force (the pipeline passes it on).
fn outside_datasets() -> bool {
    OUTSIDE_DATASETS.load(std::sync::atomic::Ordering::Relaxed)
}

/// The `cotrain` recording of `task` by `embodiment` a benchmark directory's
/// manifest lists, if any.
fn find_cotrain(dir: &Path, task: Task, embodiment: Embodiment) -> anyhow::Result<Option<PathBuf>> {
    Ok(read_manifest(dir)?
        .datasets
        .iter()
        .find(|d| d.role == Role::Cotrain && d.embodiment == embodiment && d.task.as_deref() == Some(task.name()))
        .map(|d| dir.join(&d.path)))
}

/// The `cotrain` recording of `task` by `embodiment` in a benchmark directory.
fn cotrain_recording(dir: &Path, task: Task, embodiment: Embodiment) -> anyhow::Result<PathBuf> {
    find_cotrain(dir, task, embodiment)?.with_context(|| no_cotrain(dir, task, embodiment))
}

fn no_cotrain(dir: &Path, task: Task, embodiment: Embodiment) -> String {
    format!("{} lists no {task} co-training recording of the {embodiment}", dir.join(MANIFEST).display())
}

fn train_policy_command(
    w: &mut impl Write,
    data: &Path,
    (task, variant, fingers, mut cfg): (Task, Variant, &[Finger], PolicyConfig),
    [robot_latents, human_latents, robot_encoder]: [Option<PathBuf>; 3],
    run: &RunArgs,
) -> anyhow::Result<()> {
    let out = &run.out;
    let (cfg, fingers) = if run.resume {
        let (_, dir) = tactalign_models::checkpoint::last_checkpoint(out)?
            .with_context(|| format!("nothing to resume in {}: no checkpoints/last", out.display()))?;
        let path = dir.join("pretrained_model/config.json");
        let spec: PolicySpec = tactalign_models::fs::read_json(&path)?;
        (spec.policy, spec.fingers)
    } else {
        run.apply(&mut cfg.train);
        (cfg, fingers.to_vec())
    };
    let tactile = variant.uses_tactile() && cfg.tactile;
    let flag = |given: &Option<PathBuf>, name: &str, what: &str| -> anyhow::Result<Option<(PathBuf, Latents)>> {
        match given {
            Some(path) if tactile => Ok(Some((path.clone(), read_latents(path)?))),
            Some(_) => {
                eprintln!("note: ignoring --{name}: this {variant} policy reads no tactile latents");
                Ok(None)
            }
            None if tactile => anyhow::bail!("the {variant} variant needs --{name} ({what})"),
            None => Ok(None),
        }
    };
    // A task may have human demonstrations only (the light bulb): then no robot
    // recording, and tactile policies name the robot encoder themselves.
    let robot = match find_cotrain(data, task, Embodiment::Robot)? {
        None if variant.uses_human() => {
            if robot_latents.is_some() {
                eprintln!("note: ignoring --robot-latents: {} has no robot {task} demonstrations", data.display());
            }
            if tactile && robot_encoder.is_none() {
                anyhow::bail!(
                    "{} has no robot {task} demonstrations: the {variant} variant needs --robot-encoder \
                     (the encoder rollouts encode the skin with)",
                    data.join(MANIFEST).display()
                );
            }
            None
        }
        found => {
            let path = found.with_context(|| no_cotrain(data, task, Embodiment::Robot))?;
            let dataset = read_dataset(&path).with_context(|| format!("cannot read dataset {}", path.display()))?;
            let what = "`tactalign encode` of the robot co-training recording";
            Some((path, dataset, flag(&robot_latents, "robot-latents", what)?))
        }
    };
    let human = if variant.uses_human() {
        let path = cotrain_recording(data, task, Embodiment::Human)?;
        let dataset = read_dataset(&path).with_context(|| format!("cannot read dataset {}", path.display()))?;
        let what = if variant == Variant::Full {
            "the human co-training latents through the flow, `tactalign align`"
        } else {
            "raw latents of the human co-training recording, `tactalign encode`"
        };
        Some((path, dataset, flag(&human_latents, "human-latents", what)?))
    } else {
        if human_latents.is_some() {
            eprintln!("note: ignoring --human-latents: the robot_only variant uses no human data");
        }
        None
    };
    let inputs = PolicyInputs {
        robot: robot.as_ref().map(|(p, d, l)| source(p, d, l)),
        human: human.as_ref().map(|(p, d, l)| source(p, d, l)),
        robot_encoder: robot_encoder.as_deref(),
    };
    let started = std::time::Instant::now();
    let policy = train_policy(&inputs, task, variant, &fingers, &cfg, out, run.resume, &device(run.device)?)
        .with_context(|| format!("cannot train the policy in {}", out.display()))?;
    let samples: Vec<String> = policy.spec.samples.iter().map(|(e, n)| format!("{n} {e}")).collect();
    writeln!(
        w,
        "trained the {task} {variant} policy on {} samples ({} steps) in {:.1} s",
        samples.join(" + "),
        cfg.train.steps,
        started.elapsed().as_secs_f64()
    )?;
    writeln!(w, "checkpoint: {}", out.join("checkpoints/last/pretrained_model").display())?;
    Ok(())
}

fn source<'a>(path: &'a Path, dataset: &'a Dataset, latents: &'a Option<(PathBuf, Latents)>) -> Source<'a> {
    Source { dataset, path, latents: latents.as_ref().map(|(p, l)| (l, p.as_path())) }
}

/// How `eval-policy` rolls out (or, with `open_loop`, replays instead).
#[derive(Debug, Clone)]
struct Rollouts {
    count: usize,
    seed: u64,
    expert: bool,
    categories: Vec<ObjectCategory>,
    open_loop: Option<PathBuf>,
    temporal_ensemble: Option<f32>,
}

fn progress_bar(message: String) -> indicatif::ProgressBar {
    let bar = tactalign_models::progress::bar(
        1,
        "{msg:<28} [{bar:30}] {pos}/{len} rollouts {elapsed}",
        "{msg}: {pos}/{len} rollouts ({elapsed} in, eta {eta})",
    );
    bar.set_message(message);
    bar
}

fn print_results(w: &mut impl Write, name: &str, objects: &[ObjectResult]) -> std::io::Result<()> {
    let successes: usize = objects.iter().map(|o| o.successes).sum();
    let total: usize = objects.iter().map(|o| o.rollouts).sum();
    writeln!(w, "{name:<22} {successes:>4}/{total:<4} successes")?;
    for o in objects {
        writeln!(w, "  {:<12} {:<15} {}/{}", o.object, o.category.name(), o.successes, o.rollouts)?;
    }
    Ok(())
}

fn load_policy_and_encoder(
    path: &Path,
    robot_encoder: Option<&Path>,
    dev: &tactalign_models::Device,
) -> anyhow::Result<(Policy, Option<Encoder>)> {
    let policy = Policy::load(path, dev).with_context(|| format!("cannot load the policy {}", path.display()))?;
    let encoder = match (
        policy.network().uses_tactile(),
        robot_encoder.map(Path::to_path_buf).or(policy.spec.robot_encoder.clone()),
    ) {
        (false, _) => None,
        (true, Some(e)) => {
            Some(Encoder::load(&e, dev).with_context(|| format!("cannot load the robot encoder {}", e.display()))?)
        }
        (true, None) => anyhow::bail!("{} does not name its robot encoder; pass --robot-encoder", path.display()),
    };
    Ok((policy, encoder))
}

fn eval_policy_command(
    w: &mut impl Write,
    policies: &[PathBuf],
    report: &Path,
    rollouts: &Rollouts,
    robot_encoder: Option<&Path>,
    backend: Backend,
) -> anyhow::Result<()> {
    let dev = device(backend)?;
    if let Some(data) = &rollouts.open_loop {
        return open_loop_command(w, policies, data, report, robot_encoder, &dev);
    }
    let plan = RolloutPlan {
        rollouts: rollouts.count,
        seed: rollouts.seed,
        categories: &rollouts.categories,
        temporal_ensemble: rollouts.temporal_ensemble,
    };
    anyhow::ensure!(plan.rollouts > 0, "--rollouts must be at least 1");
    anyhow::ensure!(!plan.categories.is_empty(), "--categories names no object category");
    let mut evals = Vec::new();
    for path in policies {
        let (policy, encoder) = load_policy_and_encoder(path, robot_encoder, &dev)?;
        let bar = progress_bar(format!("{} {}", policy.spec.task, policy.spec.variant));
        let eval = evaluate_policy(&policy, encoder.as_ref(), plan, &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        })
        .with_context(|| format!("cannot roll out {}", path.display()))?;
        bar.finish_and_clear();
        print_results(w, &format!("{} {}", eval.task, eval.variant), &eval.objects)?;
        evals.push(eval);
    }
    let mut reference = Vec::new();
    if rollouts.expert {
        let mut tasks: Vec<Task> = evals.iter().map(|e| e.task).collect();
        tasks.dedup();
        for task in tasks {
            let bar = progress_bar(format!("{task} scripted demonstrator"));
            let results = evaluate_expert(task, plan, &mut |done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            })?;
            bar.finish_and_clear();
            print_results(w, &format!("{task} scripted (ref.)"), &results)?;
            reference.push((task, results));
        }
    }
    let md = tactalign_report::policy::policy_report(report, &evals, &reference)?;
    writeln!(w, "report: {}", md.display())?;
    Ok(())
}

fn open_loop_command(
    w: &mut impl Write,
    policies: &[PathBuf],
    data: &Path,
    report: &Path,
    robot_encoder: Option<&Path>,
    dev: &tactalign_models::Device,
) -> anyhow::Result<()> {
    let mut results = Vec::new();
    for path in policies {
        let (policy, encoder) = load_policy_and_encoder(path, robot_encoder, dev)?;
        let task = policy.spec.task;
        let recording = cotrain_recording(data, task, Embodiment::Robot)?;
        let dataset =
            read_dataset(&recording).with_context(|| format!("cannot read dataset {}", recording.display()))?;
        let r = open_loop(&policy, encoder.as_ref(), &dataset, &recording)
            .with_context(|| format!("cannot replay {} through {}", recording.display(), path.display()))?;
        let last = r.executed.saturating_sub(1);
        let at = |e: &tactalign_models::eval::policy::StepErrors| e.position_mm.get(last).copied().unwrap_or(f64::NAN);
        writeln!(
            w,
            "{task} {:<13} step {}: {:.2} mm (holding still {:.2} mm); in contact {:.2} mm ({:.2} mm)",
            policy.spec.variant,
            r.executed,
            at(&r.policy),
            at(&r.hold),
            at(&r.policy_contact),
            at(&r.hold_contact)
        )?;
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        results.push((name, r));
    }
    let md = tactalign_report::policy::open_loop_report(report, &results)?;
    writeln!(w, "report: {}", md.display())?;
    Ok(())
}

fn print_summary(w: &mut impl Write, dir: &Path, json: bool) -> anyhow::Result<()> {
    let dataset = read_dataset(dir).with_context(|| format!("cannot read dataset {}", dir.display()))?;
    let summary = summarize(&dataset, &SignalConfig::default());
    if json {
        writeln!(w, "{}", serde_json::to_string_pretty(&summary)?)?;
    } else {
        writeln!(w, "{}\n{summary}", dir.display())?;
    }
    Ok(())
}

fn synth_command(
    w: &mut impl Write,
    cfg: &SynthConfig,
    preset: Preset,
    seed: u64,
    out: &Path,
    overwrite: bool,
) -> anyhow::Result<()> {
    let bar = tactalign_models::progress::bar(
        1,
        "{spinner} {msg:<40} [{bar:30}] {pos}/{len} {elapsed}",
        "{msg}: {pos}/{len} ({elapsed} in)",
    );
    let name = preset.name();
    let started = std::time::Instant::now();
    let manifest = synth(cfg, name, seed, out, overwrite, &mut |what, done, total| {
        bar.set_message(what.to_string());
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("cannot generate the benchmark in {}", out.display()))?;
    bar.finish_and_clear();
    let report = tactalign_report::benchmark::benchmark_report(out, &manifest)
        .with_context(|| format!("cannot write the benchmark report in {}", out.display()))?;
    let secs = started.elapsed().as_secs_f64();
    writeln!(w, "wrote {} datasets to {} in {secs:.1} s", manifest.datasets.len(), out.display())?;
    for d in &manifest.datasets {
        writeln!(w, "  {:<28} {:>5} episodes {:>9} frames", d.path, d.episodes, d.frames)?;
    }
    writeln!(w, "demonstrator success (failed demonstrations are dropped)")?;
    for s in &manifest.demonstrator_success {
        let share = 100.0 * s.successes as f64 / s.attempts.max(1) as f64;
        let embodiment = s.embodiment.to_string();
        writeln!(
            w,
            "  {:<12} {:<12} {embodiment:<6} {:>4}/{:<4} {share:5.1} %",
            s.task, s.object, s.successes, s.attempts
        )?;
    }
    let [x, y, z] = report.naive_error_ratio;
    writeln!(
        w,
        "naive force transfer (robot regressor on glove data): error x{x:.1} / x{y:.1} / x{z:.1} (Fx / Fy / Fz)"
    )?;
    writeln!(w, "manifest: {}", out.join(MANIFEST).display())?;
    writeln!(w, "report:   {}", out.join("report/benchmark.md").display())?;
    Ok(())
}

fn run(cli: Cli, w: &mut impl Write) -> anyhow::Result<()> {
    if cli.allow_outside_datasets {
        OUTSIDE_DATASETS.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    match cli.command {
        Command::Pipeline { preset, out, data, seed, oracle, policies, jobs } => {
            let oracle = oracle.unwrap_or(data.is_none());
            let cores = std::thread::available_parallelism().map_or(1, usize::from);
            let jobs = jobs.map_or(cores.min(2), |j| usize::try_from(j).unwrap_or(usize::MAX));
            pipeline::pipeline_command(w, &pipeline::PipelineArgs { preset, out, data, seed, oracle, policies, jobs })
        }
        Command::Info { dir, json } => print_summary(w, &dir, json),
        Command::Synth { preset, seed, out, overwrite, object_pose_everywhere } => {
            let cfg = SynthConfig { object_pose_everywhere, ..SynthConfig::preset(preset) };
            synth_command(w, &cfg, preset, seed, &out, overwrite)
        }
        Command::Sample { embodiment, episodes, frames, seed, out, overwrite } => {
            anyhow::ensure!(
                episodes * frames <= 10_000_000,
                "--episodes {episodes} x --frames {frames} is more than the 10,000,000 frames a sample dataset may have"
            );
            let _lock = tactalign_data::lock::OutputLock::acquire(&out)?;
            let dataset = sample_dataset(embodiment, episodes, frames, seed)?;
            write_dataset(&dataset, &out, &WriteOptions { overwrite, ..WriteOptions::default() })
                .with_context(|| format!("cannot write dataset {}", out.display()))?;
            print_summary(w, &out, false)
        }
        Command::TrainEncoder { embodiment, data, dataset, run } => {
            train_encoder_command(w, embodiment, data, dataset, &run)
        }
        Command::Encode { encoder, dataset, out, device } => encode_command(w, &encoder, &dataset, &out, device),
        Command::Pairs { human, robot, out, lambda, n_nearest, delta, oracle, seed } => {
            let cfg = PairConfig { lambda, n_nearest, delta };
            pairs_command(w, [&human, &robot, &out], cfg, oracle.then_some(seed))
        }
        Command::TrainFlow { human_latents, robot_latents, pairs, run } => {
            train_flow_command(w, [&human_latents, &robot_latents, &pairs], &run)
        }
        Command::Reflow { flow, human_latents, run } => reflow_command(w, &flow, &human_latents, &run),
        Command::Align { flow, latents, out, steps, device } => {
            align_command(w, &flow, [&latents, &out], steps, device)
        }
        Command::EvalAlignment {
            flow,
            human_latents,
            robot_latents,
            pairs,
            report,
            samples,
            seeds,
            embedding,
            force,
            probe_preset,
            oracle_flow,
            device,
        } => {
            let inputs = [human_latents.as_path(), &robot_latents, &pairs];
            let flows = (flow.as_path(), oracle_flow.as_deref());
            let force = force.paths().map(|f| (f, probe_preset));
            eval_alignment_command(w, flows, inputs, &report, (samples, seeds, embedding), force, device)
        }
        Command::Sensitivity(args) => sensitivity::sensitivity_command(w, &args),
        Command::TrainPolicy {
            data,
            task,
            variant,
            robot_latents,
            robot_encoder,
            human_latents,
            fingers,
            history,
            relative_actions,
            retime_human,
            privileged,
            proprio_only,
            run,
        } => {
            let fingers = if fingers.is_empty() { Finger::ALL.to_vec() } else { fingers };
            let given = [robot_latents, human_latents, robot_encoder];
            let cfg = PolicyConfig {
                history: usize::from(history),
                relative_actions,
                retime_human,
                privileged,
                tactile: !proprio_only,
                ..PolicyConfig::preset(run.preset)
            };
            train_policy_command(w, &data, (task, variant, &fingers, cfg), given, &run)
        }
        Command::EvalPolicy {
            policy,
            report,
            rollouts,
            seed,
            robot_encoder,
            expert,
            categories,
            open_loop,
            temporal_ensemble,
            device,
        } => {
            let rollouts = Rollouts { count: rollouts, seed, expert, categories, open_loop, temporal_ensemble };
            eval_policy_command(w, &policy, &report, &rollouts, robot_encoder.as_deref(), device)
        }
        Command::EvalEncoder { encoder, dataset, report, preset, seeds, device } => {
            eval_encoder_command(w, &encoder, &dataset, report, preset, seeds, device)
        }
    }
}

/// Whether `err` comes from stdout being closed (`tactalign info ... | head`).
fn broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|e| e.downcast_ref::<std::io::Error>().is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe))
}

fn main() -> ExitCode {
    let mut stdout = std::io::stdout().lock();
    match run(Cli::parse(), &mut stdout) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) if broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
