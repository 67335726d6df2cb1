//! `tactalign pipeline`: the whole method, stage by stage, as the `tactalign`
//! commands a person would type (each printed before it runs):
//!
//! benchmark (unless `--data`) -> both encoders and their evaluation -> latents of
//! the alignment recordings -> pseudo-pairs -> flow -> (the oracle coupling and
//! its flow) -> alignment report; with `--policies`, per task: co-training
//! latents, aligned glove latents, the four policy variants, then the rollouts
//! and the policy report.
//!
//! Stages come in groups of independent ones (the same command for the two
//! embodiments, for our pairs and the oracle's, for the policy variants); with
//! `--jobs 2` (the default on two or more cores) a group's stages run side by side
//! as `tactalign` processes, each printing into `RUN/logs/`, shown once they have
//! all ended.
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
use tactalign_data::recording::Embodiment;
use tactalign_sim::synth::{MANIFEST, Manifest, Preset};

use crate::{Cli, read_manifest, run};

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
    /// Also the policies and their rollouts.
    pub policies: bool,
    /// Stages run side by side at most (1: one after another, in this process).
    pub jobs: usize,
}

/// One stage: the `tactalign` arguments and the output that marks it done.
struct Stage {
    args: Vec<String>,
    output: PathBuf,
    /// Resumable training (`--resume` when its run has checkpoints).
    training: bool,
}

fn stage(output: PathBuf, args: &[&str]) -> Stage {
    Stage { args: args.iter().map(|a| a.to_string()).collect(), output, training: false }
}

/// Independent stages, which may run side by side.
type Group = Vec<Stage>;

fn training(run: &Path, args: &[&str]) -> Stage {
    Stage { training: true, ..stage(run.join("checkpoints/last"), args) }
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap_or_default()
}

/// The dataset of `role` and `embodiment` (and `task`) a manifest lists.
fn find(manifest: &Manifest, dir: &Path, role: &str, embodiment: Embodiment, task: Option<&str>) -> Option<PathBuf> {
    manifest
        .datasets
        .iter()
        .find(|d| d.role == role && d.embodiment == embodiment && d.task.as_deref() == task)
        .map(|d| dir.join(&d.path))
}

/// The stages after the benchmark exists (they read its manifest), in groups.
fn stages(args: &PipelineArgs, data: &Path, manifest: &Manifest) -> anyhow::Result<Vec<Group>> {
    let (out, preset) = (args.out.as_path(), format!("{:?}", args.preset).to_lowercase());
    let (lat, report) = (out.join("latents"), out.join("report"));
    let p = preset.as_str();
    let (mut train, mut evaluate, mut encode) = (Group::new(), Group::new(), Group::new());
    let (mut force, mut recordings) = (Vec::new(), Vec::new());
    for e in [Embodiment::Human, Embodiment::Robot] {
        let name = e.to_string();
        let encoder = out.join(format!("encoder_{name}"));
        train.push(training(
            &encoder,
            &["train-encoder", "--embodiment", &name, "--data", s(data), "--preset", p, "--out", s(&encoder)],
        ));
        if let Some(f) = find(manifest, data, "force", e, None) {
            evaluate.push(stage(
                report.join(format!("encoder_{name}.json")),
                &["eval-encoder", "--encoder", s(&encoder), "--dataset", s(&f), "--preset", p, "--report", s(&report)],
            ));
            force.extend([format!("--{name}-force"), s(&f).to_string()]);
            force.extend([format!("--{name}-encoder"), s(&encoder).to_string()]);
        }
        let alignment = find(manifest, data, "alignment", e, None)
            .with_context(|| format!("{} lists no alignment recording of the {name}", data.join(MANIFEST).display()))?;
        let latents = lat.join(format!("alignment_{name}.safetensors"));
        encode.push(stage(
            latents.clone(),
            &["encode", "--encoder", s(&encoder), "--dataset", s(&alignment), "--out", s(&latents)],
        ));
        recordings.push(alignment);
    }
    let [human, robot] = [&recordings[0], &recordings[1]];
    let (h_lat, r_lat) = (lat.join("alignment_human.safetensors"), lat.join("alignment_robot.safetensors"));
    let (mut pair, mut flow_training, mut flows) = (Group::new(), Group::new(), Vec::new());
    for (tag, oracle) in [("", false), ("_oracle", true)] {
        if oracle && !args.oracle {
            continue;
        }
        let (pairs, flow) = (out.join(format!("pairs{tag}.safetensors")), out.join(format!("flow{tag}")));
        let mut pair_args = vec!["pairs", "--human", s(human), "--robot", s(robot), "--out", s(&pairs)];
        if oracle {
            pair_args.push("--oracle");
        }
        pair.push(stage(pairs.clone(), &pair_args));
        let mut a = vec!["train-flow", "--human-latents", s(&h_lat), "--robot-latents", s(&r_lat)];
        a.extend(["--pairs", s(&pairs), "--preset", p, "--out", s(&flow)]);
        flow_training.push(training(&flow, &a));
        flows.push(flow);
    }
    let pairs = out.join("pairs.safetensors");
    let mut eval: Vec<&str> = vec!["eval-alignment", "--flow", s(&flows[0]), "--human-latents", s(&h_lat)];
    eval.extend(["--robot-latents", s(&r_lat), "--pairs", s(&pairs), "--report", s(&report)]);
    if args.preset == Preset::Tiny {
        // Exact EMD is cubic in the sample size: small samples keep tiny runs fast.
        eval.extend(["--samples", "200", "--seeds", "2"]);
    }
    if force.len() == 8 {
        eval.extend(force.iter().map(String::as_str));
        eval.extend(["--probe-preset", p]);
    }
    if let Some(oracle) = flows.get(1) {
        eval.extend(["--oracle-flow", s(oracle)]);
    }
    let mut list =
        vec![train, evaluate, encode, pair, flow_training, vec![stage(report.join("alignment.json"), &eval)]];
    if args.policies {
        list.extend(policy_stages(args, data, manifest, &flows[0]));
    }
    list.retain(|group| !group.is_empty());
    Ok(list)
}

/// Per task with co-training recordings: latents, aligned glove latents, the
/// variants (the four of the paper's Tables 1-2; for a task with human
/// demonstrations only, Table 3's three, rolled out with the robot encoder); then one
/// evaluation of them all.
fn policy_stages(args: &PipelineArgs, data: &Path, manifest: &Manifest, flow: &Path) -> Vec<Group> {
    let (out, preset) = (args.out.as_path(), format!("{:?}", args.preset).to_lowercase());
    let (lat, p) = (out.join("latents"), preset.as_str());
    let robot_encoder = out.join("encoder_robot");
    let mut tasks: Vec<&str> = Vec::new();
    for task in manifest.datasets.iter().filter(|d| d.role == "cotrain").filter_map(|d| d.task.as_deref()) {
        if !tasks.contains(&task) {
            tasks.push(task);
        }
    }
    let mut list = Vec::new();
    let mut evaluated: Vec<String> = vec!["eval-policy".into()];
    for task in tasks {
        let recording = |e| find(manifest, data, "cotrain", e, Some(task));
        let Some(human) = recording(Embodiment::Human) else { continue };
        let robot = recording(Embodiment::Robot);
        let latents = |tag: &str| lat.join(format!("cotrain_{task}_{tag}.safetensors"));
        let (h, r, g) = (latents("human"), latents("robot"), latents("human_aligned"));
        let mut encode = Group::new();
        for (e, dataset, file) in [("human", Some(&human), &h), ("robot", robot.as_ref(), &r)] {
            let Some(dataset) = dataset else { continue };
            let encoder = out.join(format!("encoder_{e}"));
            encode.push(stage(
                file.clone(),
                &["encode", "--encoder", s(&encoder), "--dataset", s(dataset), "--out", s(file)],
            ));
        }
        list.push(encode);
        list.push(vec![stage(g.clone(), &["align", "--flow", s(flow), "--latents", s(&h), "--out", s(&g)])]);
        // The robot's touch: its latents, or (no robot demonstrations) its encoder.
        let robot_touch = match robot {
            Some(_) => vec!["--robot-latents", s(&r)],
            None => vec!["--robot-encoder", s(&robot_encoder)],
        };
        let glove = |latents| [robot_touch.as_slice(), &["--human-latents", latents]].concat();
        let mut variants: Vec<(&str, Vec<&str>)> =
            vec![("no_tactile", vec![]), ("no_alignment", glove(s(&h))), ("full", glove(s(&g)))];
        if robot.is_some() {
            variants.insert(0, ("robot_only", robot_touch.clone()));
        }
        let mut policies = Group::new();
        for (variant, inputs) in variants {
            let run = out.join(format!("policy_{task}_{variant}"));
            let mut a = vec!["train-policy", "--data", s(data), "--task", task, "--variant", variant];
            a.extend(inputs);
            a.extend(["--preset", p, "--out", s(&run)]);
            policies.push(training(&run, &a));
            evaluated.extend(["--policy".into(), s(&run).to_string()]);
        }
        list.push(policies);
    }
    evaluated.extend(["--report".into(), s(&out.join("report")).to_string(), "--expert".into()]);
    let refs: Vec<&str> = evaluated.iter().map(String::as_str).collect();
    list.push(vec![stage(out.join("report/policy.json"), &refs)]);
    list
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

/// Runs every job at once, each as its own `tactalign` process printing into
/// its log; shows each log once all have ended; their times in seconds.
fn run_side_by_side(w: &mut impl Write, jobs: &[Job]) -> anyhow::Result<Vec<f64>> {
    let exe = std::env::current_exe().context("cannot find the tactalign executable to run stages side by side")?;
    for job in jobs {
        writeln!(w, "[{}] tactalign {} (side by side: {})", job.label, job.args.join(" "), job.log.display())?;
    }
    w.flush()?;
    let ended: Vec<std::io::Result<(ExitStatus, f64)>> = std::thread::scope(|scope| {
        let running: Vec<_> = jobs
            .iter()
            .map(|job| {
                scope.spawn(|| {
                    let log = File::create(&job.log)?;
                    let started = Instant::now();
                    let status = Command::new(&exe).args(&job.args).stdout(log.try_clone()?).stderr(log).status()?;
                    Ok((status, started.elapsed().as_secs_f64()))
                })
            })
            .collect();
        running.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(std::io::Error::other("panicked")))).collect()
    });
    let mut times = Vec::new();
    let mut failed = Vec::new();
    for (job, result) in jobs.iter().zip(ended) {
        match std::fs::read(&job.log) {
            Ok(bytes) => writeln!(w, "[{}] output:\n{}", job.label, String::from_utf8_lossy(&bytes).trim_end())?,
            Err(e) => writeln!(w, "[{}] cannot read its output {}: {e}", job.label, job.log.display())?,
        }
        match result {
            Ok((status, secs)) if status.success() => times.push(secs),
            Ok((status, _)) => failed.push(format!("stage {} ({status}; output in {})", job.label, job.log.display())),
            Err(e) => failed.push(format!("stage {} (cannot run it: {e})", job.label)),
        }
    }
    anyhow::ensure!(failed.is_empty(), "{} failed; fix it and rerun: finished stages are kept", failed.join(", "));
    Ok(times)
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
    if args.data.is_none() {
        let preset = format!("{:?}", args.preset).to_lowercase();
        let seed = args.seed.to_string();
        let synth =
            stage(args.out.join(MANIFEST), &["synth", "--preset", &preset, "--seed", &seed, "--out", s(&args.out)]);
        if let Some(a) = pending(w, "benchmark", &synth)? {
            add("synth", run_here(w, "benchmark", &a)?);
        }
    }
    let manifest = read_manifest(&data)?;
    let groups = stages(args, &data, &manifest)?;
    let total: usize = groups.iter().map(Vec::len).sum();
    let logs = args.out.join("logs");
    let mut number = 0;
    for group in &groups {
        let mut jobs = Vec::new();
        for st in group {
            number += 1;
            let label = format!("{number}/{total}");
            if let Some(a) = pending(w, &label, st)? {
                jobs.push(Job { label, log: logs.join(format!("{number:02}_{}.log", st.args[0])), args: a });
            }
        }
        for chunk in jobs.chunks(args.jobs.max(1)) {
            if let [job] = chunk {
                add(&job.args[0], run_here(w, &job.label, &job.args)?);
                continue;
            }
            std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
            for (job, secs) in chunk.iter().zip(run_side_by_side(w, chunk)?) {
                add(&job.args[0], secs);
            }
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
