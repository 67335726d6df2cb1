//! `tactalign pipeline`: the whole method, stage by stage, as the `tactalign`
//! commands a person would type (each printed before it runs):
//!
//! benchmark (unless `--data`) -> both encoders and their evaluation -> latents of
//! the alignment recordings -> pseudo-pairs -> flow -> (the oracle coupling and
//! its flow) -> alignment report; with `--policies`, per task: co-training
//! latents, aligned glove latents, the four policy variants, then the rollouts
//! and the policy report.
//!
//! Each stage names the outputs of earlier stages it reads, and starts as soon
//! as the stages writing them have ended. With `--jobs 2` (the default on two or
//! more cores) up to two stages run at once, side by side as `tactalign`
//! processes, each printing into `RUN/logs/`, shown when it ends: the glove's
//! encoder is evaluated and encodes its recording while the robot's is still
//! training, and the pairs are found meanwhile. With `--jobs 1` the stages run
//! one after another in this process, in the order listed.
//!
//! A stage whose output exists is skipped (delete the output to run it again); a
//! training stage whose run has checkpoints resumes from the last one (a finished
//! run returns at once). Every stage writes its outputs atomically or as
//! checkpoints, so a crash loses only the stages that were running.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use tactalign_data::lerobot::read_spec;
use tactalign_data::lock::OutputLock;
use tactalign_data::manifest::{MANIFEST, Manifest, Role};
use tactalign_data::recording::Embodiment;
use tactalign_sim::hardware::HardwareVariant;
use tactalign_sim::synth::{Preset, SynthConfig};

use crate::args::Cli;
use crate::commands::read_manifest;
use crate::run;

/// What `tactalign pipeline` was asked to do.
pub struct PipelineArgs {
    /// Size of everything: `tiny`, `default` or `paper`.
    pub preset: Preset,
    /// The run directory.
    pub out: PathBuf,
    /// A benchmark-style directory (with `manifest.json`) of the user's datasets;
    /// without it the benchmark is generated into `out`.
    pub data: Option<PathBuf>,
    /// Seed of the benchmark.
    pub seed: u64,
    /// Train the oracle flow (needs ground-truth force in the alignment recordings).
    pub oracle: bool,
    /// The generated benchmark's hardware.
    pub hardware: HardwareVariant,
    /// Also the policies and their rollouts.
    pub policies: bool,
    /// Training seeds per policy variant (at least 1).
    pub policy_seeds: u64,
    /// Stages run side by side at most (1: one after another, in this process).
    pub jobs: usize,
}

/// Euler steps through the flow for the co-training glove latents. Policies trained
/// on them match the flow's own 100 steps on pivoting, insertion and lid closing and
/// seat the light bulb more often (docs/results.md, "The few-step path"), in seconds
/// instead of minutes.
const COTRAIN_EULER_STEPS: &str = "4";

/// One stage: the `tactalign` arguments, the output that marks it done, and
/// what it reads of earlier stages.
struct Stage {
    args: Vec<String>,
    output: PathBuf,
    /// Resumable training (`--resume` when its run has checkpoints).
    training: bool,
    /// Files and directories written by earlier stages: it waits for every
    /// earlier stage whose output lies at or under one of them.
    reads: Vec<PathBuf>,
}

fn stage(output: PathBuf, args: &[&str]) -> Stage {
    Stage { args: args.iter().map(|a| a.to_string()).collect(), output, training: false, reads: Vec::new() }
}

fn training(run: &Path, args: &[&str]) -> Stage {
    Stage { training: true, ..stage(run.join("checkpoints/last"), args) }
}

impl Stage {
    /// The stage, reading `paths` (outputs of earlier stages, or directories
    /// above them).
    fn reading(self, paths: &[&Path]) -> Self {
        Self { reads: paths.iter().map(|p| p.to_path_buf()).collect(), ..self }
    }
}

/// For each stage, the earlier stages it waits for.
fn dependencies(stages: &[Stage]) -> Vec<Vec<usize>> {
    stages
        .iter()
        .enumerate()
        .map(|(j, st)| (0..j).filter(|&i| st.reads.iter().any(|read| stages[i].output.starts_with(read))).collect())
        .collect()
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap_or_default()
}

/// The dataset of `role` and `embodiment` (and `task`) a manifest lists.
fn find(manifest: &Manifest, dir: &Path, role: Role, embodiment: Embodiment, task: Option<&str>) -> Option<PathBuf> {
    manifest
        .datasets
        .iter()
        .find(|d| d.role == role && d.embodiment == embodiment && d.task.as_deref() == task)
        .map(|d| dir.join(&d.path))
}

/// Pseudo-pairs match hand–object motion: an alignment recording without a
/// transition of known object pose (two consecutive frames) is refused before the
/// first stage runs, not after encoding.
fn poses_known(dataset: &Path) -> anyhow::Result<()> {
    let recording = tactalign_data::lerobot::read_dataset(dataset)?;
    anyhow::ensure!(
        recording.episodes().iter().any(tactalign_data::recording::Episode::has_pose_transition),
        "{}: field `observation.object_pose`: no two consecutive frames of this alignment recording have an object \
         pose (NaN where unknown); pseudo-pairs are formed from the object's motion and need them (guide, section 6)",
        dataset.display()
    );
    Ok(())
}

/// The stages after the benchmark exists (they read its manifest), in an order
/// that runs each after the stages it reads.
fn stages(args: &PipelineArgs, data: &Path, manifest: &Manifest) -> anyhow::Result<Vec<Stage>> {
    let (out, p) = (args.out.as_path(), args.preset.name());
    let (lat, report) = (out.join("latents"), out.join("report"));
    let mut list = Vec::new();
    let (mut force, mut recordings, mut encoders) = (Vec::new(), Vec::new(), Vec::new());
    for e in [Embodiment::Human, Embodiment::Robot] {
        let encoder = out.join(format!("encoder_{e}"));
        list.push(training(
            &encoder,
            &["train-encoder", "--embodiment", &e.to_string(), "--data", s(data), "--preset", p, "--out", s(&encoder)],
        ));
        encoders.push(encoder);
    }
    for (e, encoder) in [Embodiment::Human, Embodiment::Robot].into_iter().zip(&encoders) {
        let name = e.to_string();
        if let Some(f) = find(manifest, data, Role::Force, e, None) {
            let a = [
                "eval-encoder",
                "--encoder",
                s(encoder),
                "--dataset",
                s(&f),
                "--probe-preset",
                p,
                "--report",
                s(&report),
            ];
            list.push(stage(report.join(format!("encoder_{name}.json")), &a).reading(&[encoder]));
            force.extend([format!("--{name}-force-dataset"), s(&f).to_string()]);
            force.extend([format!("--{name}-encoder"), s(encoder).to_string()]);
        }
        let alignment = find(manifest, data, Role::Alignment, e, None)
            .with_context(|| format!("{} lists no alignment recording of the {name}", data.join(MANIFEST).display()))?;
        let latents = lat.join(format!("alignment_{name}.safetensors"));
        let a = ["encode", "--encoder", s(encoder), "--dataset", s(&alignment), "--out", s(&latents)];
        list.push(stage(latents.clone(), &a).reading(&[encoder]));
        recordings.push(alignment);
    }
    let [human, robot] = [&recordings[0], &recordings[1]];
    let (h_lat, r_lat) = (lat.join("alignment_human.safetensors"), lat.join("alignment_robot.safetensors"));
    let mut flows = Vec::new();
    for (tag, oracle) in [("", false), ("_oracle", true)] {
        if oracle && !args.oracle {
            continue;
        }
        let pairs = out.join(format!("pairs{tag}.safetensors"));
        let mut pair_args = vec!["pairs", "--human-dataset", s(human), "--robot-dataset", s(robot), "--out", s(&pairs)];
        if oracle {
            pair_args.push("--oracle");
        }
        list.push(stage(pairs.clone(), &pair_args));
        flows.push((out.join(format!("flow{tag}")), pairs));
    }
    for (flow, pairs) in &flows {
        let mut a = vec!["train-flow", "--human-latents", s(&h_lat), "--robot-latents", s(&r_lat)];
        a.extend(["--pairs", s(pairs), "--preset", p, "--out", s(flow)]);
        list.push(training(flow, &a).reading(&[&h_lat, &r_lat, pairs]));
    }
    let (flow, pairs) = &flows[0];
    let mut eval: Vec<&str> = vec!["eval-alignment", "--flow", s(flow), "--human-latents", s(&h_lat)];
    eval.extend(["--robot-latents", s(&r_lat), "--pairs", s(pairs), "--report", s(&report)]);
    if args.preset == Preset::Tiny {
        // Exact EMD is cubic in the sample size: small samples keep tiny runs fast.
        eval.extend(["--samples", "200", "--seeds", "2"]);
    }
    if force.len() == 8 {
        eval.extend(force.iter().map(String::as_str));
        eval.extend(["--probe-preset", p]);
    }
    if let Some((oracle, _)) = flows.get(1) {
        eval.extend(["--oracle-flow", s(oracle)]);
    }
    // The encoders are read for the force probe.
    let mut reads: Vec<&Path> = vec![&h_lat, &r_lat, pairs];
    reads.extend(encoders.iter().map(PathBuf::as_path).chain(flows.iter().map(|(f, _)| f.as_path())));
    list.push(stage(report.join("alignment.json"), &eval).reading(&reads));
    if args.policies {
        if let Some(hardware) = SynthConfig::of(manifest, data)?.map(|c| c.hardware).filter(|h| !h.is_standard()) {
            anyhow::bail!(
                "{}: config.hardware is {hardware}; policies are rolled out on the standard hardware only, so run \
                 this benchmark without --policies",
                data.join(MANIFEST).display()
            );
        }
        list.extend(policy_stages(args, data, manifest, &flows[0].0)?);
    }
    Ok(list)
}

/// A run directory's benchmark, generated by an earlier run, is the one this run
/// asks for: its preset, seed and hardware (so a resumed run never mixes two).
fn generated_as_asked(args: &PipelineArgs, manifest: &Manifest) -> anyhow::Result<()> {
    let hardware = SynthConfig::of(manifest, &args.out)?.map(|c| c.hardware);
    let found = (manifest.preset.as_deref(), manifest.seed, hardware);
    let asked = (Some(args.preset.name()), Some(args.seed), Some(args.hardware));
    anyhow::ensure!(
        found == asked,
        "{}: the benchmark there has preset {:?}, seed {} and hardware {}, not the {:?}, {} and {} asked for; \
         pass those, or use another --out",
        args.out.join(MANIFEST).display(),
        found.0.unwrap_or("unknown"),
        found.1.map_or("unknown".into(), |s| s.to_string()),
        hardware.map_or("unknown", HardwareVariant::name),
        args.preset.name(),
        args.seed,
        args.hardware
    );
    Ok(())
}

/// Per task with co-training recordings: latents, aligned glove latents, the
/// variants (the four of the paper's Tables 1-2; for a task with human
/// demonstrations only, Table 3's three, rolled out with the robot encoder); then one
/// evaluation of them all.
/// The benchmark's tasks are rolled out in its simulator (`report/policy.{json,md}`);
/// a lab's own are measured open loop on their robot demonstrations
/// (`report/open_loop.{json,md}`).
fn policy_stages(args: &PipelineArgs, data: &Path, manifest: &Manifest, flow: &Path) -> anyhow::Result<Vec<Stage>> {
    let (out, p) = (args.out.as_path(), args.preset.name());
    let lat = out.join("latents");
    let robot_encoder = out.join("encoder_robot");
    let mut tasks: Vec<&str> = Vec::new();
    let cotrain = manifest.datasets.iter().filter(|d| d.role == Role::Cotrain);
    for task in cotrain.filter_map(|d| d.task.as_deref()) {
        if !tasks.contains(&task) {
            tasks.push(task);
        }
    }
    let mut list = Vec::new();
    // Policy runs: rolled out in the benchmark (`true`) or measured open loop.
    let mut policies: Vec<(PathBuf, bool)> = Vec::new();
    for task in tasks {
        let recording = |e| find(manifest, data, Role::Cotrain, e, Some(task));
        let Some(human) = recording(Embodiment::Human) else { continue };
        // Rolled out when it is a benchmark task by name and spec, as `eval-policy` decides.
        let action_names = read_spec(&human)?.action_names;
        let benchmark = manifest.task_spec(task, &action_names).benchmark().is_some();
        let robot = recording(Embodiment::Robot);
        let latents = |tag: &str| lat.join(format!("cotrain_{task}_{tag}.safetensors"));
        let (h, r, g) = (latents("human"), latents("robot"), latents("human_aligned"));
        for (e, dataset, file) in [("human", Some(&human), &h), ("robot", robot.as_ref(), &r)] {
            let Some(dataset) = dataset else { continue };
            let encoder = out.join(format!("encoder_{e}"));
            list.push(
                stage(file.clone(), &["encode", "--encoder", s(&encoder), "--dataset", s(dataset), "--out", s(file)])
                    .reading(&[&encoder]),
            );
        }
        let align = ["align", "--flow", s(flow), "--latents", s(&h), "--steps", COTRAIN_EULER_STEPS, "--out", s(&g)];
        list.push(stage(g.clone(), &align).reading(&[flow, &h]));
        // The robot's touch: its latents, or (no robot demonstrations) its encoder.
        let robot_touch: Vec<(&str, &Path)> = match robot {
            Some(_) => vec![("--robot-latents", &r)],
            None => vec![("--robot-encoder", &robot_encoder)],
        };
        let glove = |latents| [robot_touch.as_slice(), &[("--human-latents", latents)]].concat();
        let mut variants: Vec<(&str, Vec<(&str, &Path)>)> =
            vec![("no_tactile", vec![]), ("no_alignment", glove(&h)), ("full", glove(&g))];
        if robot.is_some() {
            variants.insert(0, ("robot_only", robot_touch.clone()));
        }
        for (variant, inputs) in variants {
            let reads: Vec<&Path> = inputs.iter().map(|&(_, path)| path).collect();
            for seed in 0..args.policy_seeds {
                let run = match seed {
                    0 => out.join(format!("policy_{task}_{variant}")),
                    _ => out.join(format!("policy_{task}_{variant}_seed{seed}")),
                };
                let seed = seed.to_string();
                let mut a = vec!["train-policy", "--data", s(data), "--task", task, "--variant", variant];
                a.extend(inputs.iter().flat_map(|&(flag, path)| [flag, s(path)]));
                a.extend(["--preset", p, "--seed", &seed, "--out", s(&run)]);
                list.push(training(&run, &a).reading(&reads));
                policies.push((run, benchmark));
            }
        }
    }
    let report = out.join("report");
    let evaluations = [(true, "policy.json", vec!["--expert"]), (false, "open_loop.json", vec!["--data", s(data)])];
    for (benchmark, file, flags) in evaluations {
        let runs: Vec<&Path> = policies.iter().filter(|(_, b)| *b == benchmark).map(|(run, _)| run.as_path()).collect();
        if runs.is_empty() {
            continue;
        }
        let mut a = vec!["eval-policy"];
        a.extend(runs.iter().flat_map(|run| ["--policy", s(run)]));
        a.extend(["--report", s(&report)]);
        a.extend(flags);
        list.push(stage(report.join(file), &a).reading(&runs));
    }
    Ok(list)
}

/// The arguments `st` runs with (`--resume` when its run has checkpoints), or
/// `None` (printed) when its output exists.
fn pending(w: &mut impl Write, label: &str, st: &Stage) -> anyhow::Result<Option<Vec<String>>> {
    if st.output.exists() && !st.training {
        writeln!(w, "[{label}] skip (exists: {}; delete it to run again)", st.output.display())?;
        return Ok(None);
    }
    let mut args = st.args.clone();
    if st.training && st.output.exists() {
        args.push("--resume".into());
    }
    Ok(Some(args))
}

/// Runs `tactalign args` in this process; its time in seconds.
fn run_here(w: &mut impl Write, label: &str, args: &[String]) -> anyhow::Result<f64> {
    writeln!(w, "[{label}] tactalign {}", args.join(" "))?;
    w.flush()?;
    let started = Instant::now();
    let cli = Cli::try_parse_from(std::iter::once("tactalign".to_string()).chain(args.iter().cloned()))
        .context("internal: a pipeline stage does not parse")?;
    run(cli, w).with_context(|| format!("stage {label} failed; fix it and rerun: finished stages are kept"))?;
    Ok(started.elapsed().as_secs_f64())
}

/// One stage to run: its label, log name and arguments.
struct Job {
    label: String,
    log: PathBuf,
    args: Vec<String>,
}

/// How a stage stands while the pipeline runs.
#[derive(Clone, Copy, PartialEq)]
enum State {
    Waiting,
    Running,
    /// Done, skipped or failed: stages reading it may start (a failure stops
    /// the pipeline once the running stages have ended).
    Ended,
}

/// Runs `jobs` (`None`: done already), up to `slots` at once, each as its own
/// `tactalign` process printing into its log, and each once the jobs it
/// depends on (`deps`) have ended; shows each log when its job ends. Returns
/// each job's command and time in seconds.
///
/// A job's own threads (rayon's, where a stage works on every core) get the
/// cores of the slots no other job takes when it starts (`RAYON_NUM_THREADS`,
/// unless set already): so a stage run beside another keeps to its share and
/// leaves the other its cores, and the last stage has them all.
fn run_side_by_side(
    w: &mut impl Write,
    jobs: &[Option<Job>],
    deps: &[Vec<usize>],
    slots: usize,
) -> anyhow::Result<Vec<(String, f64)>> {
    let exe = std::env::current_exe().context("cannot find the tactalign executable to run stages side by side")?;
    let mut state: Vec<State> = jobs.iter().map(|j| if j.is_some() { State::Waiting } else { State::Ended }).collect();
    let (mut times, mut failed) = (Vec::new(), Vec::new());
    let (sender, ended) = std::sync::mpsc::channel();
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let share_cores = std::env::var_os("RAYON_NUM_THREADS").is_none();
    let allow_outside = crate::commands::outside_datasets();
    let mut running = 0;
    loop {
        while running < slots && failed.is_empty() {
            let ready = |j: usize| state[j] == State::Waiting && deps[j].iter().all(|&i| state[i] == State::Ended);
            let next =
                jobs.iter().enumerate().find_map(|(j, job)| job.as_ref().filter(|_| ready(j)).map(|job| (j, job)));
            let Some((j, job)) = next else { break };
            writeln!(w, "[{}] tactalign {} (log: {})", job.label, job.args.join(" "), job.log.display())?;
            w.flush()?;
            let others = running + (0..jobs.len()).filter(|&i| i != j && ready(i)).count();
            let threads = thread_share(cores, slots, others);
            let (exe, args, log, sender) = (exe.clone(), job.args.clone(), job.log.clone(), sender.clone());
            std::thread::spawn(move || {
                let started = Instant::now();
                let mut command = Command::new(&exe);
                if allow_outside {
                    command.arg("--allow-outside-datasets");
                }
                if share_cores {
                    command.env("RAYON_NUM_THREADS", threads.to_string());
                }
                let status = File::create(&log)
                    .and_then(|log| command.args(&args).stdout(log.try_clone()?).stderr(log).status());
                // The pipeline waits for every job it started, so it is still listening.
                let _ = sender.send((j, status.map(|status| (status, started.elapsed().as_secs_f64()))));
            });
            state[j] = State::Running;
            running += 1;
        }
        if running == 0 {
            break;
        }
        let (j, result): (usize, std::io::Result<(ExitStatus, f64)>) =
            ended.recv().context("internal: a pipeline stage's thread ended without a word")?;
        (state[j], running) = (State::Ended, running - 1);
        let Some(job) = &jobs[j] else { continue };
        match std::fs::read(&job.log) {
            Ok(bytes) => writeln!(w, "[{}] output:\n{}", job.label, String::from_utf8_lossy(&bytes).trim_end())?,
            Err(e) => writeln!(w, "[{}] cannot read its output {}: {e}", job.label, job.log.display())?,
        }
        w.flush()?;
        match result {
            Ok((status, secs)) if status.success() => times.push((job.args[0].clone(), secs)),
            Ok((status, _)) => failed.push(format!("stage {} ({status}; output in {})", job.label, job.log.display())),
            Err(e) => failed.push(format!("stage {} (cannot run it: {e})", job.label)),
        }
    }
    anyhow::ensure!(failed.is_empty(), "{} failed; fix it and rerun: finished stages are kept", failed.join(", "));
    Ok(times)
}

/// The threads of a job started while `others` jobs run or are ready to: the
/// cores of the slots they leave it (at least one).
fn thread_share(cores: usize, slots: usize, others: usize) -> usize {
    let free = slots - others.min(slots - 1);
    (cores * free / slots).max(1)
}

/// Runs every stage that is not done yet; prints each stage's time.
pub fn pipeline_command(w: &mut impl Write, args: &PipelineArgs) -> anyhow::Result<()> {
    for path in std::iter::once(&args.out).chain(&args.data) {
        anyhow::ensure!(path.to_str().is_some(), "{}: the pipeline needs UTF-8 paths", path.display());
    }
    let started = Instant::now();
    let data = args.data.clone().unwrap_or_else(|| args.out.clone());
    let mut times: Vec<(String, f64)> = Vec::new();
    let mut add = |command: &str, secs: f64| match times.iter_mut().find(|(name, _)| name == command) {
        Some((_, total)) => *total += secs,
        None => times.push((command.to_string(), secs)),
    };
    // One pipeline per run directory; each stage locks its own output as well.
    let _lock = OutputLock::acquire_as(&args.out, "pipeline")?;
    if args.data.is_none() {
        // A benchmark whose generation was killed while moving into place is finished
        // first; one killed earlier is generated again.
        if tactalign_sim::synth::finish_interrupted(&args.out)? {
            writeln!(w, "finished the benchmark an interrupted synth left in {}", args.out.display())?;
        }
        let seed = args.seed.to_string();
        let synth = stage(
            args.out.join(MANIFEST),
            &[
                "synth",
                "--preset",
                args.preset.name(),
                "--seed",
                &seed,
                "--hardware",
                args.hardware.name(),
                "--out",
                s(&args.out),
            ],
        );
        if let Some(a) = pending(w, "benchmark", &synth)? {
            add("synth", run_here(w, "benchmark", &a)?);
        }
    }
    let manifest = read_manifest(&data)?;
    if args.data.is_none() {
        generated_as_asked(args, &manifest)?;
    }
    let stages = stages(args, &data, &manifest)?;
    for e in Embodiment::ALL {
        if let Some(alignment) = find(&manifest, &data, Role::Alignment, e, None) {
            poses_known(&alignment)?;
        }
    }
    let logs = args.out.join("logs");
    let mut jobs = Vec::new();
    for (number, st) in (1..).zip(&stages) {
        let label = format!("{number}/{}", stages.len());
        let log = logs.join(format!("{number:02}_{}.log", st.args[0]));
        jobs.push(pending(w, &label, st)?.map(|args| Job { label, log, args }));
    }
    if args.jobs <= 1 {
        for job in jobs.iter().flatten() {
            add(&job.args[0], run_here(w, &job.label, &job.args)?);
        }
    } else if jobs.iter().any(Option::is_some) {
        std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
        for (command, secs) in run_side_by_side(w, &jobs, &dependencies(&stages), args.jobs)? {
            add(&command, secs);
        }
    }
    writeln!(
        w,
        "\npipeline done in {:.1} min; time per command (all its stages, side-by-side ones overlapping):",
        started.elapsed().as_secs_f64() / 60.0
    )?;
    for (name, secs) in &times {
        writeln!(w, "  {name:<16} {secs:>8.1} s")?;
    }
    writeln!(w, "reports: {}", args.out.join("report").display())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use tactalign_data::lerobot::{WriteOptions, write_dataset};
    use tactalign_data::manifest::ManifestEntry;
    use tactalign_data::recording::{Dataset, DatasetSpec, SensorLayout};
    use tactalign_data::task::Task;

    use super::*;

    /// The stages of a benchmark run with policies of `policy_seeds` training
    /// seeds each, and a lab's two tasks beside the benchmark's.
    fn planned(policy_seeds: u64) -> Vec<Stage> {
        let entry = |role: Role, embodiment, task: Option<&str>| ManifestEntry {
            role,
            embodiment,
            task: task.map(Into::into),
            path: match task {
                Some(task) => format!("{role}_{task}_{embodiment}"),
                None => format!("{role}_{embodiment}"),
            },
            episodes: None,
            frames: None,
            control_hz: None,
            actions_per_chunk: None,
        };
        let mut datasets = Vec::new();
        for e in [Embodiment::Human, Embodiment::Robot] {
            datasets.extend([entry(Role::Alignment, e, None), entry(Role::Force, e, None)]);
        }
        // Light bulb: human demonstrations only.
        datasets.extend([
            entry(Role::Cotrain, Embodiment::Human, Some("pivoting")),
            entry(Role::Cotrain, Embodiment::Robot, Some("pivoting")),
        ]);
        datasets.push(entry(Role::Cotrain, Embodiment::Human, Some("light_bulb")));
        // A lab's own tasks, one under a benchmark task's name: trained as the
        // others, measured open loop.
        for task in ["pour", "insertion"] {
            datasets.extend([
                entry(Role::Cotrain, Embodiment::Human, Some(task)),
                entry(Role::Cotrain, Embodiment::Robot, Some(task)),
            ]);
        }
        let manifest = Manifest {
            format_version: 1,
            preset: Some("tiny".into()),
            seed: Some(0),
            config: None,
            datasets,
            demonstrator_success: Vec::new(),
        };
        let args = PipelineArgs {
            preset: Preset::Tiny,
            out: "run".into(),
            data: None,
            seed: 0,
            oracle: true,
            hardware: HardwareVariant::Standard,
            policies: true,
            policy_seeds,
            jobs: 2,
        };
        // The stages read the human co-training recordings' action names: write
        // them, empty; the lab's tasks command joints.
        let data = tempfile::tempdir().unwrap();
        for d in manifest.datasets.iter().filter(|d| d.role == Role::Cotrain && d.embodiment == Embodiment::Human) {
            let task = d.task.as_deref().and_then(Task::from_name).filter(|&t| t != Task::Insertion);
            let action_names = task.map_or_else(|| vec!["joint.0".to_string()], Task::action_names);
            let spec = DatasetSpec { embodiment: d.embodiment, fps: 30, sensor: SensorLayout::glove(), action_names };
            write_dataset(&Dataset::new(spec).unwrap(), &data.path().join(&d.path), &WriteOptions::default()).unwrap();
        }
        stages(&args, data.path(), &manifest).unwrap()
    }

    /// What each stage of [`planned`]`(1)` waits for, as `command output` lines.
    fn waits() -> Vec<(String, Vec<String>)> {
        let list = planned(1);
        let name = |st: &Stage| format!("{} {}", st.args[0], st.output.display());
        let deps = dependencies(&list);
        list.iter().zip(deps).map(|(st, d)| (name(st), d.into_iter().map(|i| name(&list[i])).collect())).collect()
    }

    fn of<'a>(waits: &'a [(String, Vec<String>)], stage: &str) -> Vec<&'a str> {
        let found = waits.iter().find(|(name, _)| name == stage);
        let mut names: Vec<&str> = found.map(|(_, d)| d.iter().map(String::as_str).collect()).unwrap_or_default();
        names.sort_unstable();
        names
    }

    #[test]
    fn a_stage_gets_the_cores_the_others_leave_it() {
        // Two cores, two slots: alone it has both, beside another one.
        assert_eq!(thread_share(2, 2, 0), 2);
        assert_eq!(thread_share(2, 2, 1), 1);
        // Sixteen cores, two slots: half each, however many wait.
        assert_eq!(thread_share(16, 2, 1), 8);
        assert_eq!(thread_share(16, 2, 5), 8);
        // More slots than cores: still one thread.
        assert_eq!(thread_share(2, 4, 3), 1);
    }

    #[test]
    fn each_stage_waits_for_the_stages_it_reads_and_no_others() {
        let w = waits();
        assert_eq!(w.len(), 39, "{w:#?}");
        let (human, robot) =
            ("train-encoder run/encoder_human/checkpoints/last", "train-encoder run/encoder_robot/checkpoints/last");
        let (h_lat, r_lat) =
            ("encode run/latents/alignment_human.safetensors", "encode run/latents/alignment_robot.safetensors");
        let (pairs, oracle_pairs) = ("pairs run/pairs.safetensors", "pairs run/pairs_oracle.safetensors");
        let (flow, oracle_flow) =
            ("train-flow run/flow/checkpoints/last", "train-flow run/flow_oracle/checkpoints/last");
        assert!(of(&w, human).is_empty() && of(&w, robot).is_empty() && of(&w, pairs).is_empty());
        // The glove's side goes on while the robot's encoder trains.
        assert_eq!(of(&w, "eval-encoder run/report/encoder_human.json"), [human]);
        assert_eq!(of(&w, h_lat), [human]);
        assert_eq!(of(&w, flow), [h_lat, r_lat, pairs]);
        assert_eq!(of(&w, oracle_flow), [h_lat, r_lat, oracle_pairs]);
        let mut report = vec![h_lat, r_lat, pairs, human, robot, flow, oracle_flow];
        report.sort_unstable();
        assert_eq!(of(&w, "eval-alignment run/report/alignment.json"), report);
        // Policies: the aligned latents wait for the flow and the glove's latents.
        let aligned = "align run/latents/cotrain_pivoting_human_aligned.safetensors";
        assert_eq!(of(&w, aligned), ["encode run/latents/cotrain_pivoting_human.safetensors", flow]);
        let bulb = |variant: &str| format!("train-policy run/policy_light_bulb_{variant}/checkpoints/last");
        assert!(of(&w, &bulb("no_tactile")).is_empty(), "{w:#?}");
        let bulb_aligned = "align run/latents/cotrain_light_bulb_human_aligned.safetensors";
        assert_eq!(of(&w, &bulb("full")), [bulb_aligned, robot]);
        assert_eq!(of(&w, "eval-policy run/report/policy.json").len(), 7, "{w:#?}");
        let lab = ["insertion", "pour"].map(|task| {
            ["full", "no_alignment", "no_tactile", "robot_only"]
                .map(|variant| format!("train-policy run/policy_{task}_{variant}/checkpoints/last"))
        });
        assert_eq!(of(&w, "eval-policy run/report/open_loop.json"), lab.concat(), "{w:#?}");
    }

    #[test]
    fn each_training_seed_trains_its_own_run_and_the_rollouts_pool_them() {
        let one = planned(1);
        let three = planned(3);
        let training = |list: &[Stage]| list.iter().filter(|st| st.args[0] == "train-policy").count();
        assert_eq!((training(&one), training(&three)), (15, 45));
        assert_eq!(three.len(), one.len() + 30);
        let run = Path::new("run/policy_pivoting_full_seed2");
        let st = three.iter().find(|st| st.output.starts_with(run)).expect("seed 2 of the full pivoting policy");
        let seed = st.args.iter().position(|a| a == "--seed").map(|i| st.args[i + 1].as_str());
        assert_eq!(seed, Some("2"));
        let rollouts = three.iter().find(|st| st.output == Path::new("run/report/policy.json")).unwrap();
        assert_eq!(rollouts.args.iter().filter(|a| *a == "--policy").count(), 21);
        assert!(rollouts.reads.iter().any(|r| r == run));
        // The co-training glove latents go through the few-step path.
        let aligned = Path::new("run/latents/cotrain_pivoting_human_aligned.safetensors");
        let align = three.iter().find(|st| st.output == aligned).unwrap();
        assert!(align.args.windows(2).any(|a| a == ["--steps", COTRAIN_EULER_STEPS]), "{:?}", align.args);
    }
}
