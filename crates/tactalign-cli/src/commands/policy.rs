//! The policy commands: `train-policy`, `eval-policy` (closed loop, the scripted
//! demonstrator, open loop).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use tactalign_data::lerobot::read_dataset;
use tactalign_data::manifest::{MANIFEST, Role};
use tactalign_data::recording::{Dataset, Embodiment, ObjectCategory};
use tactalign_data::task::Task;
use tactalign_models::encoder::Encoder;
use tactalign_models::eval::policy::{ObjectResult, RolloutPlan, evaluate_expert, evaluate_policy, open_loop};
use tactalign_models::latents::Latents;
use tactalign_models::policy::data::Source;
use tactalign_models::policy::inputs::{GivenInputs, PlannedSource, plan_inputs};
use tactalign_models::policy::runner::PolicyRunner;
use tactalign_models::policy::{Policy, PolicyInputs, PolicySpec, train_policy};
use tactalign_models::{Backend, device};

use crate::args::TrainPolicyArgs;
use crate::commands::{read_latents, read_manifest};

/// The `cotrain` recording of `task` by `embodiment` a benchmark directory's
/// manifest lists, if any.
pub(crate) fn find_cotrain(dir: &Path, task: &str, embodiment: Embodiment) -> anyhow::Result<Option<PathBuf>> {
    Ok(read_manifest(dir)?
        .datasets
        .iter()
        .find(|d| d.role == Role::Cotrain && d.embodiment == embodiment && d.task.as_deref() == Some(task))
        .map(|d| dir.join(&d.path)))
}

/// The `cotrain` recording of `task` by `embodiment` in a benchmark directory.
pub(crate) fn cotrain_recording(dir: &Path, task: &str, embodiment: Embodiment) -> anyhow::Result<PathBuf> {
    find_cotrain(dir, task, embodiment)?.with_context(|| no_cotrain(dir, task, embodiment))
}

fn no_cotrain(dir: &Path, task: &str, embodiment: Embodiment) -> String {
    format!("{} lists no {task} co-training recording of the {embodiment}", dir.join(MANIFEST).display())
}

/// `tactalign train-policy`: one variant's policy for one task.
pub(crate) fn train_policy_command(w: &mut impl Write, args: &TrainPolicyArgs) -> anyhow::Result<()> {
    let (run, data, task, variant) = (&args.run, &args.data, args.task.as_str(), args.variant);
    let out = &run.out;
    let (cfg, fingers) = if run.resume {
        let (_, dir) = tactalign_models::checkpoint::last_checkpoint(out)?
            .with_context(|| format!("nothing to resume in {}: no checkpoints/last", out.display()))?;
        let spec: PolicySpec = tactalign_models::fs::read_json(&dir.join("pretrained_model/config.json"))?;
        (spec.policy, spec.fingers)
    } else {
        let mut cfg = args.config();
        run.apply(&mut cfg.train);
        (cfg, args.fingers())
    };
    let given = GivenInputs {
        manifest: data.join(MANIFEST),
        robot_recording: find_cotrain(data, task, Embodiment::Robot)?,
        human_recording: find_cotrain(data, task, Embodiment::Human)?,
        robot_latents: args.robot_latents.clone(),
        human_latents: args.human_latents.clone(),
        robot_encoder: args.robot_encoder.clone(),
    };
    let plan = plan_inputs(task, variant, cfg.tactile, given)
        .context("the inputs come from --data's manifest, --robot-latents, --human-latents and --robot-encoder")?;
    for i in &plan.ignored {
        eprintln!("note: ignoring --{}: {}", i.input.replace('_', "-"), i.why);
    }
    let robot = plan.robot.as_ref().map(Loaded::read).transpose()?;
    let human = plan.human.as_ref().map(Loaded::read).transpose()?;
    let inputs = PolicyInputs {
        robot: robot.as_ref().map(Loaded::source),
        human: human.as_ref().map(Loaded::source),
        robot_encoder: plan.robot_encoder.as_deref(),
    };
    // The task's spec: the benchmark's, or the manifest's timing and the demonstrations' action space.
    let Some(first) = inputs.robot.or(inputs.human) else { anyhow::bail!("no demonstrations of {task} to train on") };
    let task = read_manifest(data)?.task_spec(task, &first.dataset.spec().action_names);
    let started = std::time::Instant::now();
    let policy = train_policy(&inputs, &task, variant, &fingers, &cfg, out, run.resume, &device(run.device)?)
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

/// One embodiment's demonstrations, read as [`PlannedSource`] names them.
struct Loaded<'a> {
    planned: &'a PlannedSource,
    dataset: Dataset,
    latents: Option<Latents>,
}

impl<'a> Loaded<'a> {
    fn read(planned: &'a PlannedSource) -> anyhow::Result<Self> {
        let path = &planned.recording;
        let dataset = read_dataset(path).with_context(|| format!("cannot read dataset {}", path.display()))?;
        let latents = planned.latents.as_deref().map(read_latents).transpose()?;
        Ok(Self { planned, dataset, latents })
    }

    fn source(&self) -> Source<'_> {
        Source {
            dataset: &self.dataset,
            path: &self.planned.recording,
            latents: self.latents.as_ref().zip(self.planned.latents.as_deref()),
        }
    }
}

/// How `eval-policy` rolls out (or, with `open_loop`, replays `data` instead).
#[derive(Debug, Clone)]
pub(crate) struct Rollouts {
    pub(crate) count: usize,
    pub(crate) seed: u64,
    pub(crate) expert: bool,
    pub(crate) categories: Vec<ObjectCategory>,
    pub(crate) open_loop: bool,
    pub(crate) data: Option<PathBuf>,
    pub(crate) temporal_ensemble: Option<f32>,
}

pub(crate) fn progress_bar(message: String) -> indicatif::ProgressBar {
    let bar = tactalign_models::progress::bar(
        1,
        "{msg:<28} [{bar:30}] {pos}/{len} rollouts {elapsed}",
        "{msg}: {pos}/{len} rollouts ({elapsed} in, eta {eta})",
    );
    bar.set_message(message);
    bar
}

pub(crate) fn print_results(w: &mut impl Write, name: &str, objects: &[ObjectResult]) -> std::io::Result<()> {
    let successes: usize = objects.iter().map(|o| o.successes).sum();
    let total: usize = objects.iter().map(|o| o.rollouts).sum();
    writeln!(w, "{name:<22} {successes:>4}/{total:<4} successes")?;
    for o in objects {
        writeln!(w, "  {:<12} {:<15} {}/{}", o.object, o.category.name(), o.successes, o.rollouts)?;
    }
    Ok(())
}

/// `tactalign replay`: the actions a policy's real-time step commands on a recorded
/// robot episode, as JSON.
pub(crate) fn replay_command(
    w: &mut impl Write,
    path: &Path,
    robot_encoder: Option<&Path>,
    dataset: &Path,
    episode: usize,
    out: &Path,
) -> anyhow::Result<()> {
    let dev = device(Backend::Cpu)?;
    let (policy, encoder) = load_policy_and_encoder(path, robot_encoder, &dev)?;
    let data = read_dataset(dataset).with_context(|| format!("cannot read dataset {}", dataset.display()))?;
    anyhow::ensure!(
        data.spec().embodiment == Embodiment::Robot,
        "{}: a {} dataset; a policy runs on the robot's recordings",
        dataset.display(),
        data.spec().embodiment
    );
    let count = data.episodes().len();
    let recorded = data
        .episodes()
        .get(episode)
        .with_context(|| format!("{}: --episode {episode}, but it holds {count} episodes", dataset.display()))?;
    let baseline = recorded.meta().session_baseline.as_deref().unwrap_or_default();
    let mut runner = PolicyRunner::new(&policy, encoder.as_ref(), baseline)?;
    let actions =
        runner.replay(recorded).with_context(|| format!("cannot replay episode {episode} of {}", dataset.display()))?;
    let report = serde_json::json!({
        "policy": path,
        "dataset": dataset,
        "episode": episode,
        "control_hz": policy.spec.task.control_hz,
        "frames_per_step": runner.stride(),
        "action_names": policy.spec.action_names,
        "actions": actions,
    });
    tactalign_data::files::write_json(out, &report)?;
    writeln!(
        w,
        "{} actions at {} Hz from episode {episode} into {}",
        actions.len(),
        policy.spec.task.control_hz,
        out.display()
    )?;
    Ok(())
}

pub(crate) fn load_policy_and_encoder(
    path: &Path,
    robot_encoder: Option<&Path>,
    dev: &tactalign_models::Device,
) -> anyhow::Result<(Policy, Option<Encoder>)> {
    let policy = Policy::load(path, dev).with_context(|| format!("cannot load the policy {}", path.display()))?;
    let encoder = match (
        policy.network().uses_tactile(),
        robot_encoder.map(Path::to_path_buf).or_else(|| policy.robot_encoder()),
    ) {
        (false, _) => None,
        (true, Some(e)) => {
            Some(Encoder::load(&e, dev).with_context(|| format!("cannot load the robot encoder {}", e.display()))?)
        }
        (true, None) => anyhow::bail!("{} does not name its robot encoder; pass --robot-encoder", path.display()),
    };
    Ok((policy, encoder))
}

/// `tactalign eval-policy`: closed-loop rollouts (or the scripted demonstrator, or
/// the open-loop action error) into `report/policy.{json,md}`.
pub(crate) fn eval_policy_command(
    w: &mut impl Write,
    policies: &[PathBuf],
    report: &Path,
    rollouts: &Rollouts,
    robot_encoder: Option<&Path>,
    backend: Backend,
) -> anyhow::Result<()> {
    let dev = device(backend)?;
    let loaded = policies
        .iter()
        .map(|path| Ok((path.as_path(), load_policy_and_encoder(path, robot_encoder, &dev)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    // Closed loops exist for the benchmark's tasks only; the others are measured open loop.
    let none_rolls_out = loaded.iter().all(|(_, (p, _))| p.spec.task.benchmark().is_none());
    if let Some(data) = rollouts.data.as_deref().filter(|_| rollouts.open_loop || none_rolls_out) {
        if !rollouts.open_loop {
            writeln!(
                w,
                "note: no benchmark task among these policies, so nothing to roll out: measuring their open-loop \
                 action error on {} instead",
                data.display()
            )?;
        }
        return open_loop_command(w, &loaded, data, report);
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
    for (path, (policy, encoder)) in &loaded {
        let bar = progress_bar(format!("{} {}", policy.spec.task, policy.spec.variant));
        let eval = evaluate_policy(policy, encoder.as_ref(), plan, &mut |done, total| {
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

/// `eval-policy --open-loop`: recorded robot demonstrations replayed through each
/// loaded policy's runner, into `report/open_loop.{json,md}`.
fn open_loop_command(
    w: &mut impl Write,
    policies: &[(&Path, (Policy, Option<Encoder>))],
    data: &Path,
    report: &Path,
) -> anyhow::Result<()> {
    let mut results = Vec::new();
    for (path, (policy, encoder)) in policies {
        let task = &policy.spec.task;
        let recording = cotrain_recording(data, &task.name, Embodiment::Robot)?;
        let dataset =
            read_dataset(&recording).with_context(|| format!("cannot read dataset {}", recording.display()))?;
        let r = open_loop(policy, encoder.as_ref(), &dataset, &recording)
            .with_context(|| format!("cannot replay {} through {}", recording.display(), path.display()))?;
        let last = r.executed.saturating_sub(1);
        // Millimetres for positions; the action's own units otherwise.
        let at = |e: &tactalign_models::eval::policy::StepErrors| match e.distance.get(last) {
            Some(d) => format!("{d:.4}"),
            None => format!("{:.2} mm", e.position_mm.get(last).copied().unwrap_or(f64::NAN)),
        };
        writeln!(
            w,
            "{task} {:<13} step {}: {} (holding still {}); in contact {} ({})",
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
