//! The command line: every subcommand and flag, with its documentation and
//! parser (`tactalign --help` prints them).

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};
use tactalign_data::recording::{Embodiment, Finger, ObjectCategory};
use tactalign_models::Backend;
use tactalign_models::eval::embedding::Method;
use tactalign_models::policy::{PolicyConfig, Variant};
use tactalign_models::train::TrainConfig;
use tactalign_report::alignment::paper;
use tactalign_sim::hardware::HardwareVariant;
use tactalign_sim::synth::Preset;

/// A count flag's parser: `1..=max`, so that a size past any real run is refused
/// before anything is allocated.
pub(crate) fn count(max: u64) -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=max)
}

/// Force-labelled recordings of both embodiments with their encoders: a force
/// probe trained on robot latents is applied to glove latents, raw and aligned.
/// All four or none.
#[derive(Debug, clap::Args)]
pub(crate) struct ForceArgs {
    /// The robot's force-labelled dataset (the benchmark's `force_robot`); the four
    /// force flags go together, and without them there is no force probe.
    #[arg(long = "robot-force-dataset", alias = "robot-force", value_name = "DATASET", requires_all = ["human_force", "robot_encoder", "human_encoder"])]
    pub(crate) robot_force: Option<PathBuf>,
    /// The glove's force-labelled dataset (the benchmark's `force_human`); with the
    /// other three force flags.
    #[arg(long = "human-force-dataset", alias = "human-force", value_name = "DATASET", requires_all = ["robot_force", "robot_encoder", "human_encoder"])]
    pub(crate) human_force: Option<PathBuf>,
    /// The robot encoder that made the robot latents; with the other three force flags.
    #[arg(long, requires_all = ["robot_force", "human_force", "human_encoder"])]
    pub(crate) robot_encoder: Option<PathBuf>,
    /// The glove encoder that made the glove latents; with the other three force flags.
    #[arg(long, requires_all = ["robot_force", "human_force", "robot_encoder"])]
    pub(crate) human_encoder: Option<PathBuf>,
}

impl ForceArgs {
    /// Robot recording, glove recording, robot encoder, glove encoder; `None`
    /// unless all four were given (clap enforces all or none).
    pub(crate) fn paths(&self) -> Option<[&Path; 4]> {
        Some([
            self.robot_force.as_deref()?,
            self.human_force.as_deref()?,
            self.robot_encoder.as_deref()?,
            self.human_encoder.as_deref()?,
        ])
    }
}

/// `tactalign --version`: the version and the commit it was built from.
pub(crate) const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("TACTALIGN_COMMIT"), ")");

/// TactAlign: tactile human-to-robot policy transfer.
#[derive(Debug, Parser)]
#[command(name = "tactalign", version = VERSION, about, long_about = None)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
    /// Let a manifest (`--data DIR`) name datasets outside its directory: absolute
    /// paths, `..` and links out are followed. Without it such a manifest is
    /// refused; commands that read no manifest ignore it.
    #[arg(long, global = true)]
    pub(crate) allow_outside_datasets: bool,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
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
        #[arg(long, overrides_with = "no_oracle")]
        oracle: bool,
        /// Leave the oracle flow out, also for the generated benchmark.
        #[arg(long, overrides_with = "oracle")]
        no_oracle: bool,
        /// The generated benchmark's glove, skin and fingertips (as `synth
        /// --hardware`).
        #[arg(long, default_value = "standard", conflicts_with = "data")]
        hardware: HardwareVariant,
        /// Also train the four policy variants per task and roll them out.
        #[arg(long)]
        policies: bool,
        /// Training seeds per policy variant with `--policies` (0, 1, ...): seed 0
        /// trains into `OUT/policy_<task>_<variant>`, seed S into
        /// `OUT/policy_<task>_<variant>_seed<S>`; the rollouts pool them.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=100))]
        policy_seeds: u64,
        /// At most this many stages run side by side, each as its own process
        /// printing into `OUT/logs/` and starting once the stages it reads have
        /// ended (1: one after another, in this process) [default: 2, or 1 on a
        /// single core].
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=64))]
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
        /// The glove, skin and fingertips to record with: `standard`, or a variant
        /// for robustness studies (`glove_response`, `skin_4x4`, `firm_tips`; the
        /// guide's "Hardware variants").
        #[arg(long, default_value = "standard")]
        hardware: HardwareVariant,
    },
    /// Convert a LeRobot v3.0 dataset recorded elsewhere (`LeRobotDataset.create`,
    /// LeRobot's recording tools) into tactalign's schema, as a mapping file says:
    /// which features hold the tactile signal, the fingertip positions, the wrist
    /// and object poses, the forces and the action, the sensor and the per-episode
    /// facts (the guide's "Importing a LeRobot dataset"; examples in
    /// `examples/import/`). Features it does not name, videos among them, are left
    /// out and listed.
    Import {
        /// The source dataset directory (the one holding `meta/` and `data/`).
        source: PathBuf,
        /// The mapping file (TOML).
        #[arg(long)]
        mapping: PathBuf,
        /// A CSV with an `episode_index` column and the columns the mapping's
        /// `[episodes]` facts read with `{ csv = "..." }`.
        #[arg(long)]
        episodes: Option<PathBuf>,
        /// Output dataset directory.
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing dataset at OUT (only once the new one is complete).
        #[arg(long)]
        overwrite: bool,
    },
    /// Write `DIR/manifest.json` for the LeRobot datasets directly inside DIR, for
    /// `pipeline --data DIR`: each dataset's role from its name (`play_*`,
    /// `alignment_*`, `force_*`, `cotrain_*`, as the benchmark names them), its
    /// embodiment and counts from its metadata, a `cotrain` dataset's task from its one
    /// task string. Datasets it cannot place are listed, to add by hand (the guide's
    /// section 6 and `docs/manifest.schema.json`).
    Init {
        /// The directory holding the datasets.
        dir: PathBuf,
        /// Replace an existing `manifest.json`.
        #[arg(long)]
        overwrite: bool,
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
        /// recordings of the embodiment are used. This or `--dataset` is needed,
        /// unless `--resume`.
        #[arg(long, conflicts_with = "dataset")]
        data: Option<PathBuf>,
        /// Datasets to train on instead of `--data` (repeat the flag).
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
        /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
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
        /// Probe size and schedule: `tiny`, `default` or `paper`.
        #[arg(long, default_value = "default", alias = "preset")]
        probe_preset: Preset,
        /// Seeded probe runs per input.
        #[arg(long, default_value_t = 5, value_parser = count(1_000))]
        seeds: usize,
        /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// Pseudo-pairs between human and robot alignment recordings from hand–object
    /// motion (SPEC 1.4): per-task pose normalisation, transition similarity, the N
    /// nearest robot transitions under delta, the contact filter.
    Pairs {
        /// Human alignment recording (object pose known).
        #[arg(long = "human-dataset", alias = "human", value_name = "DATASET")]
        human: PathBuf,
        /// Robot alignment recording.
        #[arg(long = "robot-dataset", alias = "robot", value_name = "DATASET")]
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
        /// Also drop a pair in contact whose two contact levels (each the rank of
        /// the tactile norm among its own side's contact frames of that task and
        /// fingertip, 0 to 1) differ by more than this. Off by default (the
        /// paper's binary contact filter).
        #[arg(long, value_name = "RANK")]
        level_tolerance: Option<f64>,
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
        /// Override the preset's width of the velocity network's hidden layers.
        #[arg(long, value_parser = count(tactalign_models::limits::MAX_WIDTH as u64))]
        hidden: Option<usize>,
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
        /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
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
        /// Probe size and schedule: `tiny`, `default` or `paper` (the paper's 100k
        /// steps at lr 1e-4).
        #[arg(long, default_value = "default")]
        probe_preset: Preset,
        /// A flow trained on the oracle coupling (`pairs --oracle`): its figures
        /// are reported beside ours as the ceiling.
        #[arg(long)]
        oracle_flow: Option<PathBuf>,
        /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// The paper's sensitivity tables: for each `--lambda` (at delta 2.0) and each
    /// `--delta` (at lambda 1.0), pseudo-pairs, a flow trained on them and its
    /// latent-space EMD reduction. Pairs files and flow runs go under `--out`
    /// (finished ones are reused, training resumes); the tables go to
    /// `REPORT/sensitivity.{json,md}`.
    Sensitivity(SensitivityArgs),
    /// Train an ACT policy for one task and variant on the benchmark's co-training
    /// demonstrations (SPEC 1.6): `robot_only`, `no_tactile` (proprioception only),
    /// `no_alignment` (raw glove latents) or `full` (glove latents through the flow).
    /// Encoders and flow stay frozen: tactile variants read latents files.
    TrainPolicy(TrainPolicyArgs),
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
        /// policy's task in `--data` (held-out demonstrations, for example `synth
        /// --seed 1`) and write the action error per chunk step to
        /// `REPORT/open_loop.{json,md}`.
        #[arg(long, requires = "data")]
        open_loop: bool,
        /// A data directory (with `manifest.json`) whose robot co-training
        /// recordings `--open-loop` replays; also measures policies of tasks the
        /// benchmark cannot roll out (a lab's), open loop, without `--open-loop`.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Temporal ensembling with this weight decay (ACT's 0.01): the policy runs
        /// at every control step and averages the overlapping chunks' predictions
        /// [default: off, the task's actions per chunk executed open loop].
        #[arg(long)]
        temporal_ensemble: Option<f32>,
        /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
        #[arg(long, default_value = "cpu")]
        device: Backend,
    },
    /// Write a Rerun recording of a dataset episode, or of a policy rolled out in the
    /// benchmark: the fingertips and their paths, the wrist and object poses,
    /// per-taxel touch on each pad, contact flags, the actions and (with
    /// `--policy`) the chunks the policy predicts. Open it with `rerun FILE.rrd`, or
    /// stream to a running viewer with `--connect`.
    View(ViewArgs),
    /// Run a policy's real-time step on a recorded robot episode as on the robot
    /// (every frame observed, an action at every control step) and write the
    /// actions it commands to a JSON file: what the policy would have done, and the
    /// reference a runner in another process (the Python package) must match.
    Replay {
        /// Policy run directory.
        #[arg(long)]
        policy: PathBuf,
        /// Robot encoder [default: the one the policy's robot latents came from].
        #[arg(long)]
        robot_encoder: Option<PathBuf>,
        /// Robot dataset holding the episode.
        #[arg(long)]
        dataset: PathBuf,
        /// Episode index.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// Output JSON file: `actions` `(steps, A)`, `action_names`, `control_hz`.
        #[arg(long)]
        out: PathBuf,
    },
}

pub(crate) fn parse_category(s: &str) -> Result<ObjectCategory, String> {
    ObjectCategory::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| {
        let names: Vec<_> = ObjectCategory::ALL.iter().map(|c| c.name()).collect();
        format!("unknown object category {s:?}, expected one of {}", names.join(", "))
    })
}

pub(crate) fn parse_finger(s: &str) -> Result<Finger, String> {
    Finger::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
        let names: Vec<_> = Finger::ALL.iter().map(|f| f.name()).collect();
        format!("unknown finger {s:?}, expected one of {}", names.join(", "))
    })
}

/// What every training command takes.
#[derive(Debug, clap::Args)]
pub(crate) struct RunArgs {
    /// Run directory for checkpoints and metrics.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Model and training size: `tiny`, `default` or `paper`.
    #[arg(long, default_value = "default")]
    pub(crate) preset: Preset,
    /// Override the preset's number of optimizer steps.
    #[arg(long, value_parser = count(tactalign_models::limits::MAX_STEPS as u64))]
    pub(crate) steps: Option<usize>,
    /// Override the preset's peak learning rate (the warm-up and the cosine decay
    /// keep their lengths; the floor is lowered to it if it lies above).
    #[arg(long)]
    pub(crate) lr: Option<f64>,
    /// Seed of initialisation and of every step's randomness.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Continue the run in `--out` from its last checkpoint (weights, optimizer,
    /// step). `train-encoder` takes its config and recordings from the checkpoint and
    /// ignores the other flags; `train-flow`, `reflow` and `train-policy` need the
    /// flags the run was started with.
    #[arg(long)]
    pub(crate) resume: bool,
    /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
    #[arg(long, default_value = "cpu")]
    pub(crate) device: Backend,
}

impl RunArgs {
    /// Applies `--seed`, `--steps` and `--lr` to a preset's training config.
    pub(crate) fn apply(&self, train: &mut TrainConfig) {
        train.seed = self.seed;
        if let Some(lr) = self.lr {
            train.lr = lr;
            train.min_lr = train.min_lr.min(lr);
        }
        if let Some(steps) = self.steps {
            train.steps = steps;
            train.warmup_steps = train.warmup_steps.min(steps / 10);
        }
    }
}

/// What `tactalign train-policy` was asked to do.
#[derive(Debug, clap::Args)]
pub(crate) struct TrainPolicyArgs {
    /// A data directory (with `manifest.json`): its `cotrain` recordings of the task.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// The task, as `--data`'s manifest names its `cotrain` recordings: `pivoting`,
    /// `insertion`, `lid_closing`, `light_bulb` or a lab's own (its action space
    /// is the recordings' `action` names; its control rate and actions per chunk are
    /// the manifest's).
    #[arg(long)]
    pub(crate) task: String,
    /// `robot_only`, `no_tactile`, `no_alignment` or `full`.
    #[arg(long)]
    pub(crate) variant: Variant,
    /// Latents of the robot co-training recording (`tactalign encode`); tactile variants.
    #[arg(long)]
    pub(crate) robot_latents: Option<PathBuf>,
    /// The robot encoder rollouts encode the skin with, for a tactile policy of a
    /// task without robot demonstrations (`light_bulb`); otherwise the robot
    /// latents name theirs.
    #[arg(long)]
    pub(crate) robot_encoder: Option<PathBuf>,
    /// Latents of the human co-training recording: raw (`tactalign encode`) for
    /// `no_alignment`, aligned (`tactalign align`) for `full`.
    #[arg(long)]
    pub(crate) human_latents: Option<PathBuf>,
    /// Fingertips whose touch and position the policy reads, comma-separated
    /// [default: all four, SPEC 1.6]. The paper's appendix uses `index` for
    /// pivoting and `thumb,index,middle` for insertion.
    #[arg(long, value_delimiter = ',', value_parser = parse_finger)]
    pub(crate) fingers: Vec<Finger>,
    /// Frames of proprioception the policy reads, one control period apart
    /// (1: the current frame only, as ACT).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub(crate) history: u16,
    /// Predict each chunk relative to where the hand is when it is predicted
    /// (positions minus the current ones, the wrist rotation from the current
    /// one; statistics per chunk step) instead of as absolute targets (ACT's).
    #[arg(long)]
    pub(crate) relative_actions: bool,
    /// Retime the human demonstrations to the robot's pace (the ratio of their
    /// mean durations of the task), so that a human chunk covers as much of the
    /// task as a robot one; needs both embodiments' demonstrations.
    #[arg(long)]
    pub(crate) retime_human: bool,
    /// Also read what only the simulator knows: the object pose and the true
    /// contact force of each fingertip (a diagnosis, not a deployable policy;
    /// the recordings need object poses on every frame, `synth
    /// --object-pose-everywhere`).
    #[arg(long)]
    pub(crate) privileged: bool,
    /// Read no tactile latents, only proprioception (a robot-only policy
    /// without touch, to measure what touch adds).
    #[arg(long)]
    pub(crate) proprio_only: bool,
    #[command(flatten)]
    pub(crate) run: RunArgs,
}

impl TrainPolicyArgs {
    /// The fingertips read: `--fingers`, or all four.
    pub(crate) fn fingers(&self) -> Vec<Finger> {
        if self.fingers.is_empty() { Finger::ALL.to_vec() } else { self.fingers.clone() }
    }

    /// The policy config: the preset's, with the flags on top.
    pub(crate) fn config(&self) -> PolicyConfig {
        PolicyConfig {
            history: usize::from(self.history),
            relative_actions: self.relative_actions,
            retime_human: self.retime_human,
            privileged: self.privileged,
            tactile: !self.proprio_only,
            ..PolicyConfig::preset(self.run.preset)
        }
    }
}

/// What `tactalign view` was asked to show, and where.
#[derive(Debug, clap::Args)]
pub(crate) struct ViewArgs {
    /// A dataset holding the episode to show (with `--policy`, a robot dataset,
    /// replayed frame by frame through the policy's runner).
    #[arg(long, required_unless_present = "rollout")]
    pub(crate) dataset: Option<PathBuf>,
    /// Episode index in `--dataset`.
    #[arg(long, default_value_t = 0)]
    pub(crate) episode: usize,
    /// A policy run: the chunks it predicts along the `--dataset` episode, or the
    /// policy rolled out with `--rollout`.
    #[arg(long)]
    pub(crate) policy: Option<PathBuf>,
    /// Robot encoder [default: the one the policy's robot latents came from].
    #[arg(long)]
    pub(crate) robot_encoder: Option<PathBuf>,
    /// Roll the policy out on this object of its task (`rvp_plus`, `haweek`, ...)
    /// instead of showing a recorded episode.
    #[arg(long, requires = "policy", conflicts_with = "dataset")]
    pub(crate) rollout: Option<String>,
    /// The rollout's environment seed (placement, grasp, sensor noise).
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// The `.rrd` file to write.
    #[arg(long, required_unless_present = "connect")]
    pub(crate) out: Option<PathBuf>,
    /// Stream to a running viewer instead, at this gRPC address [default: the local
    /// viewer, `rerun+http://127.0.0.1:9876/proxy`].
    #[arg(long, num_args = 0..=1, conflicts_with = "out", value_name = "URL")]
    pub(crate) connect: Option<Option<String>>,
}

/// What `tactalign sensitivity` was asked to do.
#[derive(Debug, clap::Args)]
pub(crate) struct SensitivityArgs {
    /// The human alignment recording.
    #[arg(long = "human-dataset", alias = "human", value_name = "DATASET")]
    pub(crate) human: PathBuf,
    /// The robot alignment recording.
    #[arg(long = "robot-dataset", alias = "robot", value_name = "DATASET")]
    pub(crate) robot: PathBuf,
    /// Latents of the human alignment recording (`tactalign encode`).
    #[arg(long)]
    pub(crate) human_latents: PathBuf,
    /// Latents of the robot alignment recording.
    #[arg(long)]
    pub(crate) robot_latents: PathBuf,
    /// Values of lambda, comma-separated (the paper's by default), at delta 2.0.
    #[arg(long, value_delimiter = ',', default_values_t = paper::LAMBDA.map(|(lambda, _)| lambda))]
    pub(crate) lambda: Vec<f64>,
    /// Values of delta, comma-separated (the paper's by default), at lambda 1.0.
    #[arg(long, value_delimiter = ',', default_values_t = paper::DELTA.map(|(delta, _)| delta))]
    pub(crate) delta: Vec<f64>,
    /// Directory for the pairs files and flow runs.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Report directory.
    #[arg(long)]
    pub(crate) report: PathBuf,
    /// Flow size and schedule: `tiny`, `default` or `paper`.
    #[arg(long, default_value = "default")]
    pub(crate) preset: Preset,
    /// Override the preset's optimizer steps for every flow.
    #[arg(long, value_parser = count(tactalign_models::limits::MAX_STEPS as u64))]
    pub(crate) steps: Option<usize>,
    /// Points per side in each EMD subsample.
    #[arg(long, default_value_t = 1000, value_parser = count(10_000))]
    pub(crate) samples: usize,
    /// Seeded subsamples averaged.
    #[arg(long, default_value_t = 5, value_parser = count(1_000))]
    pub(crate) seeds: usize,
    /// The 2-D embedding of the 2-D reduction: `umap` (as the paper) or `pca`.
    #[arg(long, default_value_t = Method::Umap)]
    pub(crate) embedding: Method,
    /// `cpu` (burn's Flex backend) or `cuda` (needs a build with `--features tactalign-models/cuda`).
    #[arg(long, default_value = "cpu")]
    pub(crate) device: Backend,
}
