//! `tactalign pipeline`: the whole method, stage by stage, as the `tactalign`
//! commands a person would type (each printed before it runs):
//!
//! benchmark (unless `--data`) -> both encoders and their evaluation -> latents of
//! the alignment recordings -> pseudo-pairs -> flow -> (the oracle coupling and
//! its flow) -> alignment report; with `--policies`, per task: co-training
//! latents, aligned glove latents, the four policy variants, then the rollouts
//! and the policy report.
//!
//! A stage whose output exists is skipped (delete the output to run it again); a
//! training stage whose run has checkpoints resumes from the last one (a finished
//! run returns at once). Every stage writes its outputs atomically or as
//! checkpoints, so a crash loses only the stage that was running.

use std::io::Write;
use std::path::{Path, PathBuf};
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

/// The stages after the benchmark exists (they read its manifest).
fn stages(args: &PipelineArgs, data: &Path, manifest: &Manifest) -> anyhow::Result<Vec<Stage>> {
    let (out, preset) = (args.out.as_path(), format!("{:?}", args.preset).to_lowercase());
    let (lat, report) = (out.join("latents"), out.join("report"));
    let p = preset.as_str();
    let mut list = Vec::new();
    let mut force = Vec::new();
    for e in [Embodiment::Human, Embodiment::Robot] {
        let name = e.to_string();
        let encoder = out.join(format!("encoder_{name}"));
        list.push(training(
            &encoder,
            &["train-encoder", "--embodiment", &name, "--data", s(data), "--preset", p, "--out", s(&encoder)],
        ));
        if let Some(f) = find(manifest, data, "force", e, None) {
            list.push(stage(
                report.join(format!("encoder_{name}.json")),
                &["eval-encoder", "--encoder", s(&encoder), "--dataset", s(&f), "--preset", p, "--report", s(&report)],
            ));
            force.extend([format!("--{name}-force"), s(&f).to_string()]);
            force.extend([format!("--{name}-encoder"), s(&encoder).to_string()]);
        }
        let alignment = find(manifest, data, "alignment", e, None)
            .with_context(|| format!("{} lists no alignment recording of the {name}", data.join(MANIFEST).display()))?;
        let latents = lat.join(format!("alignment_{name}.safetensors"));
        list.push(stage(
            latents.clone(),
            &["encode", "--encoder", s(&encoder), "--dataset", s(&alignment), "--out", s(&latents)],
        ));
    }
    let recording = |e| find(manifest, data, "alignment", e, None).unwrap_or_default();
    let (human, robot) = (recording(Embodiment::Human), recording(Embodiment::Robot));
    let (h_lat, r_lat) = (lat.join("alignment_human.safetensors"), lat.join("alignment_robot.safetensors"));
    let mut flows = Vec::new();
    for (tag, oracle) in [("", false), ("_oracle", true)] {
        if oracle && !args.oracle {
            continue;
        }
        let (pairs, flow) = (out.join(format!("pairs{tag}.safetensors")), out.join(format!("flow{tag}")));
        let mut pair_args = vec!["pairs", "--human", s(&human), "--robot", s(&robot), "--out", s(&pairs)];
        if oracle {
            pair_args.push("--oracle");
        }
        list.push(stage(pairs.clone(), &pair_args));
        list.push(training(
            &flow,
            &[
                "train-flow",
                "--human-latents",
                s(&h_lat),
                "--robot-latents",
                s(&r_lat),
                "--pairs",
                s(&pairs),
                "--preset",
                p,
                "--out",
                s(&flow),
            ],
        ));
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
    list.push(stage(report.join("alignment.json"), &eval));
    if args.policies {
        list.extend(policy_stages(args, data, manifest, &flows[0])?);
    }
    Ok(list)
}

/// Per task with co-training recordings of both embodiments: latents, aligned
/// glove latents, the four variants; then one evaluation of them all.
fn policy_stages(args: &PipelineArgs, data: &Path, manifest: &Manifest, flow: &Path) -> anyhow::Result<Vec<Stage>> {
    let (out, preset) = (args.out.as_path(), format!("{:?}", args.preset).to_lowercase());
    let (lat, p) = (out.join("latents"), preset.as_str());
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
        let (Some(human), Some(robot)) = (recording(Embodiment::Human), recording(Embodiment::Robot)) else { continue };
        let latents = |tag: &str| lat.join(format!("cotrain_{task}_{tag}.safetensors"));
        let (h, r, g) = (latents("human"), latents("robot"), latents("human_aligned"));
        for (e, dataset, file) in [("human", &human, &h), ("robot", &robot, &r)] {
            let encoder = out.join(format!("encoder_{e}"));
            list.push(stage(
                file.clone(),
                &["encode", "--encoder", s(&encoder), "--dataset", s(dataset), "--out", s(file)],
            ));
        }
        list.push(stage(g.clone(), &["align", "--flow", s(flow), "--latents", s(&h), "--out", s(&g)]));
        let variants: [(&str, Vec<&str>); 4] = [
            ("robot_only", vec!["--robot-latents", s(&r)]),
            ("no_tactile", vec![]),
            ("no_alignment", vec!["--robot-latents", s(&r), "--human-latents", s(&h)]),
            ("full", vec!["--robot-latents", s(&r), "--human-latents", s(&g)]),
        ];
        for (variant, inputs) in variants {
            let run = out.join(format!("policy_{task}_{variant}"));
            let mut a = vec!["train-policy", "--data", s(data), "--task", task, "--variant", variant];
            a.extend(inputs);
            a.extend(["--preset", p, "--out", s(&run)]);
            list.push(training(&run, &a));
            evaluated.extend(["--policy".into(), s(&run).to_string()]);
        }
    }
    evaluated.extend(["--report".into(), s(&out.join("report")).to_string(), "--expert".into()]);
    let refs: Vec<&str> = evaluated.iter().map(String::as_str).collect();
    list.push(stage(out.join("report/policy.json"), &refs));
    Ok(list)
}

/// Runs `st` unless it is done; its time in seconds (0 when skipped).
fn run_stage(w: &mut impl Write, label: &str, st: &Stage) -> anyhow::Result<f64> {
    let mut args = st.args.clone();
    let resume = st.training && st.output.exists();
    if st.output.exists() && !st.training {
        writeln!(w, "[{label}] skip (exists: {}; delete it to run again)", st.output.display())?;
        return Ok(0.0);
    }
    if resume {
        args.push("--resume".into());
    }
    writeln!(w, "[{label}] tactalign {}", args.join(" "))?;
    w.flush()?;
    let started = Instant::now();
    let cli = Cli::try_parse_from(std::iter::once("tactalign".to_string()).chain(args))
        .context("internal: a pipeline stage does not parse")?;
    run(cli, w).with_context(|| format!("stage {label} failed; fix it and rerun: finished stages are kept"))?;
    Ok(started.elapsed().as_secs_f64())
}

/// Runs every stage that is not done yet; prints each stage's time.
pub fn pipeline_command(w: &mut impl Write, args: &PipelineArgs) -> anyhow::Result<()> {
    for path in std::iter::once(&args.out).chain(&args.data) {
        anyhow::ensure!(path.to_str().is_some(), "{}: the pipeline needs UTF-8 paths", path.display());
    }
    let started = Instant::now();
    let data = args.data.clone().unwrap_or_else(|| args.out.clone());
    let mut times: Vec<(String, f64)> = Vec::new();
    if args.data.is_none() {
        let preset = format!("{:?}", args.preset).to_lowercase();
        let seed = args.seed.to_string();
        let synth =
            stage(args.out.join(MANIFEST), &["synth", "--preset", &preset, "--seed", &seed, "--out", s(&args.out)]);
        times.push(("synth".into(), run_stage(w, "benchmark", &synth)?));
    }
    let manifest = read_manifest(&data)?;
    let list = stages(args, &data, &manifest)?;
    for (i, st) in list.iter().enumerate() {
        let secs = run_stage(w, &format!("{}/{}", i + 1, list.len()), st)?;
        match times.iter_mut().find(|(name, _)| *name == st.args[0]) {
            Some((_, total)) => *total += secs,
            None => times.push((st.args[0].clone(), secs)),
        }
    }
    writeln!(
        w,
        "\npipeline done in {:.1} min; time per command (all its stages):",
        started.elapsed().as_secs_f64() / 60.0
    )?;
    for (name, secs) in &times {
        writeln!(w, "  {name:<16} {secs:>8.1} s")?;
    }
    writeln!(w, "reports: {}", args.out.join("report").display())?;
    Ok(())
}
