//! The encoder commands: `train-encoder`, `encode`, `eval-encoder`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use tactalign_data::lerobot::read_dataset;
use tactalign_data::manifest::{MANIFEST, Role};
use tactalign_data::recording::Embodiment;
use tactalign_models::encoder::{Encoder, EncoderConfig, resume_spec, train_encoder};
use tactalign_models::eval::encoder::{EncoderEvalConfig, evaluate_encoder};
use tactalign_models::probe::ProbeConfig;
use tactalign_models::{Backend, device};
use tactalign_sim::synth::Preset;

use crate::args::RunArgs;
use crate::commands::read_manifest;

/// The `play` and `alignment` recordings of `embodiment` in a benchmark directory.
pub(crate) fn encoder_recordings(dir: &Path, embodiment: Embodiment) -> anyhow::Result<Vec<PathBuf>> {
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

/// `tactalign train-encoder`: one embodiment's tactile encoder on its play and
/// alignment recordings (or on `--dataset`).
pub(crate) fn train_encoder_command(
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

/// `tactalign encode`: the latents of every fingertip at every frame of a dataset.
pub(crate) fn encode_command(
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

/// `tactalign eval-encoder`: `report/encoder_<embodiment>.{json,md}`.
pub(crate) fn eval_encoder_command(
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
