//! The alignment commands: `pairs`, `train-flow`, `reflow`, `align`, `eval-alignment`.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use tactalign_data::lerobot::read_dataset;
use tactalign_data::pairs::PairConfig;
use tactalign_models::align::flow::{Flow, FlowConfig, train_flow, train_reflow};
use tactalign_models::align::pairs::{load_pairs, oracle_recordings, pair_recordings, save_pairs};
use tactalign_models::encoder::Encoder;
use tactalign_models::eval::alignment::{
    AlignmentMeasured, AlignmentReport, Baselines, ForceProbe, ForceSet, Subsamples, measure_alignment,
};
use tactalign_models::eval::encoder::EncoderEvalConfig;
use tactalign_models::probe::ProbeConfig;
use tactalign_models::{Backend, device};
use tactalign_report::alignment::AlignmentPlots;
use tactalign_sim::synth::Preset;

use crate::args::RunArgs;
use crate::commands::read_latents;

/// `tactalign pairs`: pseudo-pairs (or the oracle coupling) between the two alignment
/// recordings, with how many candidates survive each filter.
pub(crate) fn pairs_command(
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
        if let Some(tol) = cfg.level_tolerance {
            writeln!(w, "  level within {tol:<9} {:>9}", c.contact_consistent - c.level_rejected)?;
        }
    }
    for term in &pairs.skipped_terms {
        writeln!(w, "note: {term} does not vary in the robot's demonstrations, so S leaves it out")?;
    }
    writeln!(w, "wrote {}", out.display())?;
    Ok(())
}

/// `tactalign train-flow`: the rectified flow on pseudo-pairs.
pub(crate) fn train_flow_command(
    w: &mut impl Write,
    [human, robot, pairs_path]: [&Path; 3],
    hidden: Option<usize>,
    run: &RunArgs,
) -> anyhow::Result<()> {
    let out = &run.out;
    let (h, r) = (read_latents(human)?, read_latents(robot)?);
    let pairs = load_pairs(pairs_path).with_context(|| format!("cannot read pairs {}", pairs_path.display()))?;
    let mut cfg = FlowConfig::preset(run.preset);
    cfg.hidden = hidden.unwrap_or(cfg.hidden);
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

/// `tactalign reflow`: a second flow on a trained flow's own coupling.
pub(crate) fn reflow_command(
    w: &mut impl Write,
    teacher_path: &Path,
    human: &Path,
    run: &RunArgs,
) -> anyhow::Result<()> {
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

/// `tactalign align`: glove latents carried into the robot's latent space.
pub(crate) fn align_command(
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

/// `tactalign eval-alignment`: `report/alignment.{json,md}` and its plots.
pub(crate) fn eval_alignment_command(
    w: &mut impl Write,
    (flow, oracle_flow): (&Path, Option<&Path>),
    [human, robot, pairs_path]: [&Path; 3],
    report: &Path,
    protocol: Subsamples,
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
    // The force probe's inputs: the encoders and force-labelled recordings of both sides.
    let load =
        |path: &Path| Encoder::load(path, &dev).with_context(|| format!("cannot load the encoder {}", path.display()));
    let read = |path: &Path| read_dataset(path).with_context(|| format!("cannot read dataset {}", path.display()));
    let force = force
        .map(|(paths @ [robot_force, human_force, robot_encoder, human_encoder], preset)| -> anyhow::Result<_> {
            let encoders = [load(robot_encoder)?, load(human_encoder)?];
            Ok((encoders, [read(robot_force)?, read(human_force)?], paths, preset))
        })
        .transpose()?;
    let work = report.join("force_probes");
    let probe =
        force.as_ref().map(|([robot, human], [robot_data, human_data], [robot_path, human_path, ..], preset)| {
            ForceProbe {
                robot: ForceSet { encoder: robot, dataset: robot_data, path: robot_path },
                human: ForceSet { encoder: human, dataset: human_data, path: human_path },
                config: EncoderEvalConfig {
                    probe: ProbeConfig::preset(*preset),
                    seeds: protocol.seeds,
                    test_share: 0.2,
                },
                work: &work,
            }
        });
    let measured = measure_alignment(&h, &r, &pairs, &model, oracle.as_ref(), protocol, probe.as_ref())
        .with_context(|| format!("cannot evaluate the flow {}", flow.display()))?;
    let AlignmentMeasured { report: result, embedded, force, path } = measured;
    let plots = AlignmentPlots { embedded: &embedded, path: &path, force: force.as_ref() };
    let md = tactalign_report::alignment::alignment_report(report, &result, &plots)?;
    print_alignment(w, &result)?;
    writeln!(w, "report: {}", md.display())?;
    Ok(())
}

/// The headline figures of an alignment report.
pub(crate) fn print_alignment(w: &mut impl Write, result: &AlignmentReport) -> anyhow::Result<()> {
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
