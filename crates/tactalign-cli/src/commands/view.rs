//! `tactalign view`: a Rerun recording of a dataset episode (with a policy's
//! predicted chunks along it) or of a policy's rollout (`tactalign_view` logs).

use std::io::Write;

use crate::args::ViewArgs;

/// `tactalign view`.
#[cfg(feature = "view")]
pub(crate) fn view_command(w: &mut impl Write, args: &ViewArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    use tactalign_view::Sink;

    let sink = match (&args.out, &args.connect) {
        (Some(path), _) => Sink::File(path),
        (None, Some(url)) => Sink::Viewer(url.as_deref()),
        (None, None) => anyhow::bail!("view needs --out FILE.rrd or --connect"),
    };
    let shown = match (&args.rollout, &args.dataset) {
        (Some(object), _) => rollout(args, object, sink)?,
        (None, Some(dataset)) => episode(args, dataset, sink)?,
        (None, None) => anyhow::bail!("view needs --dataset DIR or --policy P --rollout OBJECT"),
    };
    writeln!(w, "{shown} into {sink}").context("cannot write to stdout")?;
    if let Sink::File(path) = sink {
        writeln!(w, "open it with: rerun {}", path.display())?;
    }
    Ok(())
}

/// Without the `view` feature: say how to get it.
#[cfg(not(feature = "view"))]
pub(crate) fn view_command(_: &mut impl Write, _: &ViewArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "this tactalign was built without Rerun support: rebuild it with `cargo install --path crates/tactalign-cli --features view`"
    )
}

#[cfg(feature = "view")]
fn episode(args: &ViewArgs, path: &std::path::Path, sink: tactalign_view::Sink<'_>) -> anyhow::Result<String> {
    use anyhow::Context;
    use tactalign_data::lerobot::read_dataset;
    use tactalign_data::preprocess::{SignalConfig, process_episode};
    use tactalign_data::recording::Embodiment;
    use tactalign_models::policy::runner::PolicyRunner;
    use tactalign_models::{Backend, device};
    use tactalign_view::Recording;

    let data = read_dataset(path).with_context(|| format!("cannot read dataset {}", path.display()))?;
    let spec = data.spec();
    let count = data.episodes().len();
    let recorded = data
        .episodes()
        .get(args.episode)
        .with_context(|| format!("{}: --episode {}, but it holds {count} episodes", path.display(), args.episode))?;
    let name = format!("{} episode {}", path.display(), args.episode);
    let mut rec = Recording::open(sink, &name, &spec.sensor, &spec.action_names, spec.fps)?;
    let processed = process_episode(spec, recorded, &SignalConfig::default());
    tactalign_view::episode(&mut rec, recorded, &processed.tactile)?;
    let mut shown = format!(
        "{} frames of episode {} ({}, {})",
        recorded.len(),
        args.episode,
        recorded.meta().task,
        recorded.meta().object
    );
    if let Some(policy_path) = &args.policy {
        anyhow::ensure!(
            spec.embodiment == Embodiment::Robot,
            "{}: a {} dataset; a policy runs on the robot's recordings",
            path.display(),
            spec.embodiment
        );
        let dev = device(Backend::Cpu)?;
        let (policy, encoder) =
            super::policy::load_policy_and_encoder(policy_path, args.robot_encoder.as_deref(), &dev)?;
        anyhow::ensure!(
            policy.spec.action_names == spec.action_names,
            "{}: its actions {:?} are not the dataset's {:?} ({})",
            policy_path.display(),
            policy.spec.action_names,
            spec.action_names,
            path.display()
        );
        let baseline = recorded.meta().session_baseline.as_deref().unwrap_or_default();
        let mut runner = PolicyRunner::new(&policy, encoder.as_ref(), baseline)?;
        let mut chunks = 0;
        for t in 0..recorded.len() {
            let frame = recorded.frame(t).context("frame out of range")?;
            runner.observe(&frame)?;
            if t % runner.stride() == 0 {
                rec.chunk(t, &runner.chunk()?)?;
                chunks += 1;
            }
        }
        shown += &format!(", with {chunks} chunks of {}", policy_path.display());
    }
    rec.finish()?;
    Ok(shown)
}

#[cfg(feature = "view")]
fn rollout(args: &ViewArgs, object: &str, sink: tactalign_view::Sink<'_>) -> anyhow::Result<String> {
    use anyhow::Context;
    use tactalign_data::preprocess::process_frame_in_place;
    use tactalign_data::recording::{Embodiment, SensorLayout};
    use tactalign_models::eval::policy::{Watch, benchmark_task, rollout_watched};
    use tactalign_models::{Backend, device};
    use tactalign_view::{Recording, ViewError};

    let path = args.policy.as_deref().context("--rollout needs --policy")?;
    let dev = device(Backend::Cpu)?;
    let (policy, encoder) = super::policy::load_policy_and_encoder(path, args.robot_encoder.as_deref(), &dev)?;
    let task = benchmark_task(&policy)?;
    let spec = tactalign_sim::objects::object(object).filter(|o| o.task == task).with_context(|| {
        let names: Vec<_> = tactalign_sim::objects::objects_of(task).map(|o| o.name).collect();
        format!("--rollout {object}: not an object of {task}, which has {}", names.join(", "))
    })?;
    let layout = policy.spec.robot_sensor.clone().unwrap_or_else(SensorLayout::skin);
    let name = format!("{} on {object}, seed {}", path.display(), args.seed);
    let mut rec = Recording::open(sink, &name, &layout, &policy.spec.action_names, policy.spec.robot_fps)?;
    let clamp = layout.clamp_abs;
    let mut failed: Option<ViewError> = None;
    let mut touch = Vec::new();
    let result = rollout_watched(&policy, encoder.as_ref(), spec, args.seed, None, &mut |watch| {
        let logged = match watch {
            Watch::Frame { t, frame, baseline } => {
                touch.clone_from(&frame.tactile);
                process_frame_in_place(Embodiment::Robot, clamp, &mut touch, baseline);
                rec.frame(t, frame, &touch)
            }
            Watch::Step { t, chunk, action } => rec.chunk(t, chunk).and_then(|()| rec.action(t, action)),
        };
        if let (Err(e), None) = (logged, &failed) {
            failed = Some(e);
        }
    })
    .with_context(|| format!("cannot roll out {}", path.display()))?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    rec.finish()?;
    let outcome = if result.success { "succeeded" } else { "failed" };
    Ok(format!("a {task} rollout on {object} (seed {}, {outcome})", args.seed))
}
