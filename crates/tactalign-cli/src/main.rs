//! `tactalign`: turn tactile-glove demonstrations into robot-hand policies.
//!
//! The binary is thin: this file parses the command line and dispatches each
//! subcommand to its handler in [`commands`], which loads its inputs, calls one
//! library stage and writes its outputs.

mod args;
mod commands;

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;
use tactalign_data::pairs::PairConfig;
use tactalign_models::eval::alignment::Subsamples;
use tactalign_sim::synth::SynthConfig;

use crate::args::{Cli, Command};
use crate::commands::{align, data, encoder, pipeline, policy, sensitivity, view};

/// Training allocates and frees activations of megabytes every step; mimalloc
/// reuses that memory where glibc's malloc maps and zeroes fresh pages each
/// time (about a tenth of a flow training step at batch 4,096).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn run(cli: Cli, w: &mut impl Write) -> anyhow::Result<()> {
    if cli.allow_outside_datasets {
        commands::OUTSIDE_DATASETS.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    match cli.command {
        Command::Pipeline { preset, out, data, seed, oracle, no_oracle, hardware, policies, policy_seeds, jobs } => {
            let oracle = !no_oracle && (oracle || data.is_none());
            let cores = std::thread::available_parallelism().map_or(1, usize::from);
            let jobs = jobs.map_or(cores.min(2), |j| usize::try_from(j).unwrap_or(usize::MAX));
            let args =
                pipeline::PipelineArgs { preset, out, data, seed, oracle, hardware, policies, policy_seeds, jobs };
            pipeline::pipeline_command(w, &args)
        }
        Command::Info { dir, json } => data::print_summary(w, &dir, json),
        Command::Synth { preset, seed, out, overwrite, object_pose_everywhere, hardware } => {
            let cfg = SynthConfig { object_pose_everywhere, hardware, ..SynthConfig::preset(preset) };
            data::synth_command(w, &cfg, preset, seed, &out, overwrite)
        }
        Command::Import { source, mapping, episodes, out, overwrite } => {
            data::import_command(w, &source, &mapping, episodes.as_deref(), &out, overwrite)
        }
        Command::Init { dir, overwrite } => data::init_command(w, &dir, overwrite),
        Command::Sample { embodiment, episodes, frames, seed, out, overwrite } => {
            data::sample_command(w, embodiment, (episodes, frames, seed), &out, overwrite)
        }
        Command::TrainEncoder { embodiment, data, dataset, run } => {
            encoder::train_encoder_command(w, embodiment, data, dataset, &run)
        }
        Command::Encode { encoder, dataset, out, device } => {
            encoder::encode_command(w, &encoder, &dataset, &out, device)
        }
        Command::Pairs { human, robot, out, lambda, n_nearest, delta, level_tolerance, oracle, seed } => {
            let cfg = PairConfig { lambda, n_nearest, delta, level_tolerance };
            align::pairs_command(w, [&human, &robot, &out], cfg, oracle.then_some(seed))
        }
        Command::TrainFlow { human_latents, robot_latents, pairs, hidden, run } => {
            align::train_flow_command(w, [&human_latents, &robot_latents, &pairs], hidden, &run)
        }
        Command::Reflow { flow, human_latents, run } => align::reflow_command(w, &flow, &human_latents, &run),
        Command::Align { flow, latents, out, steps, device } => {
            align::align_command(w, &flow, [&latents, &out], steps, device)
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
            let protocol = Subsamples { samples, seeds, embedding };
            align::eval_alignment_command(w, flows, inputs, &report, protocol, force, device)
        }
        Command::Sensitivity(args) => sensitivity::sensitivity_command(w, &args),
        Command::TrainPolicy(args) => policy::train_policy_command(w, &args),
        Command::View(args) => view::view_command(w, &args),
        Command::Replay { policy: path, robot_encoder, dataset, episode, out } => {
            policy::replay_command(w, &path, robot_encoder.as_deref(), &dataset, episode, &out)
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
            data,
            temporal_ensemble,
            device,
        } => {
            let rollouts =
                policy::Rollouts { count: rollouts, seed, expert, categories, open_loop, data, temporal_ensemble };
            policy::eval_policy_command(w, &policy, &report, &rollouts, robot_encoder.as_deref(), device)
        }
        Command::EvalEncoder { encoder, dataset, report, probe_preset, seeds, device } => {
            encoder::eval_encoder_command(w, &encoder, &dataset, report, probe_preset, seeds, device)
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
            // A message may quote what a file or the command line holds: its control
            // characters are escaped, so that it cannot drive the terminal.
            let text = format!("{err:#}");
            let lines: Vec<_> = text.lines().map(tactalign_data::summary::printable).collect();
            eprintln!("error: {}", lines.join("\n"));
            ExitCode::FAILURE
        }
    }
}
