//! `tactalign sensitivity`: the paper's sensitivity tables, swept by
//! [`tactalign_models::eval::sensitivity`] (pairs files and flow runs under
//! `--out`, reused and resumed on a rerun), written to `REPORT/sensitivity.{json,md}`.

use std::io::Write;

use anyhow::Context;
use tactalign_data::pairs::PairConfig;
use tactalign_models::align::flow::FlowConfig;
use tactalign_models::device;
use tactalign_models::eval::alignment::{SensitivityRow, Subsamples};
use tactalign_models::eval::sensitivity::{Sweep, SweepInputs, run_sweep};

use crate::args::{RunArgs, SensitivityArgs};
use crate::commands::read_latents;

/// Runs every config not done yet ([`run_sweep`]) and writes
/// `REPORT/sensitivity.{json,md}`.
pub fn sensitivity_command(w: &mut impl Write, args: &SensitivityArgs) -> anyhow::Result<()> {
    let (h_path, r_path) = (&args.human_latents, &args.robot_latents);
    let (h, r) = (read_latents(h_path)?, read_latents(r_path)?);
    let mut flow = FlowConfig::preset(args.preset);
    let run = RunArgs {
        out: args.out.clone(),
        preset: args.preset,
        steps: args.steps,
        lr: None,
        seed: 0,
        resume: false,
        device: args.device,
    };
    run.apply(&mut flow.train);
    let sweep = Sweep {
        lambda: args.lambda.clone(),
        delta: args.delta.clone(),
        flow,
        protocol: Subsamples { samples: args.samples, seeds: args.seeds, embedding: args.embedding },
    };
    let inputs = SweepInputs { recordings: [&args.human, &args.robot], latents: [(&h, h_path), (&r, r_path)] };
    let mut printed: std::io::Result<()> = Ok(());
    let mut progress = |i: usize, n: usize, cfg: &PairConfig, row: Option<&SensitivityRow>| {
        if printed.is_err() {
            return;
        }
        printed = match row {
            None => writeln!(w, "[{}/{n}] lambda {}, delta {}", i + 1, cfg.lambda, cfg.delta),
            Some(row) => writeln!(
                w,
                "  {} pairs: EMD(g(H), R) {:.3}, reduction {:.1} %, gap closed {:.1} %, 2-D reduction {:.1} %",
                row.n_pairs,
                row.emd_after,
                100.0 * row.emd_reduction,
                100.0 * row.emd_gap_closed,
                100.0 * row.emd_2d_reduction
            ),
        };
    };
    let sensitivity = run_sweep(inputs, &sweep, &args.out, &device(args.device)?, &mut progress)
        .with_context(|| format!("sensitivity sweep in {}", args.out.display()))?;
    printed?;
    let md = tactalign_report::alignment::sensitivity_report(&args.report, &sensitivity)?;
    writeln!(w, "report: {}", md.display())?;
    Ok(())
}
