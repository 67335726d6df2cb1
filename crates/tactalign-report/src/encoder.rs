//! `report/encoder_<embodiment>.{json,md}` and `encoder_<embodiment>_training.png`:
//! what `tactalign eval-encoder` measured (see
//! [`tactalign_models::eval::encoder`]) and the encoder's training curves.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use tactalign_models::eval::encoder::EncoderReport;

use crate::plot::{HUMAN, ROBOT, TimePanel, timeseries};
use crate::{ReportError, write_json};

/// Writes the report files into `dir`; `metrics` is the encoder run's
/// `metrics.jsonl` (the training curves are drawn when it exists). Returns the
/// Markdown file's path.
pub fn encoder_report(dir: &Path, report: &EncoderReport, metrics: &Path) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { source, path: dir.into() })?;
    let stem = format!("encoder_{}", report.embodiment);
    let plot = metrics.is_file().then(|| format!("{stem}_training.png"));
    if let Some(plot) = &plot {
        training_curves(&dir.join(plot), metrics, &report.embodiment)?;
    }
    let path = dir.join(format!("{stem}.md"));
    std::fs::write(&path, markdown(report, plot.as_deref()))
        .map_err(|source| ReportError::Io { source, path: path.clone() })?;
    write_json(&dir.join(format!("{stem}.json")), report)?;
    Ok(path)
}

fn markdown(r: &EncoderReport, plot: Option<&str>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {} encoder: does the latent carry touch?\n", r.embodiment);
    let _ = writeln!(
        s,
        "Held-out force-labelled recording `{}`: {} probe training and {} test samples (fingertip x frame, \
         the last frames of each episode are the test set). Mean test force {:.2} N; {:.1} % of test samples in contact.\n",
        r.dataset.display(),
        r.n_train,
        r.n_test,
        r.mean_force_n,
        100.0 * r.contact_rate
    );
    let _ = writeln!(
        s,
        "Reconstruction from the {}-d latent: MSE {:.4} (normalised units) against a window variance of {:.4}, \
         {:.1} % of the variance explained.\n",
        r.latent_dim,
        r.recon_mse,
        r.window_variance,
        100.0 * r.recon_explained
    );
    let _ = writeln!(s, "Probe (MLP 2 x 64 ReLU), mean ± std over {} seeds:\n", r.seeds);
    let _ = writeln!(s, "| probe input | dim | Fx L1 [N] | Fy L1 [N] | Fz L1 [N] | contact accuracy |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    for p in &r.probes {
        let f = |a: usize| format!("{:.3} ± {:.3}", p.force_l1.mean[a], p.force_l1.std[a]);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} ± {:.3} |",
            p.input.replace('_', " "),
            p.dim,
            f(0),
            f(1),
            f(2),
            p.contact_accuracy.mean,
            p.contact_accuracy.std
        );
    }
    let _ =
        writeln!(s, "\nAlways guessing the majority class scores {:.3}.\n", r.contact_rate.max(1.0 - r.contact_rate));
    if let Some(plot) = plot {
        let _ = writeln!(s, "![training curves]({plot})");
    }
    s
}

/// Steps, JEPA losses and reconstruction losses of one split.
type Curves = (Vec<f32>, Vec<f32>, Vec<f32>);

/// Loss curves from `metrics.jsonl`: the JEPA and reconstruction losses, train
/// and validation.
fn training_curves(path: &Path, metrics: &Path, embodiment: &str) -> Result<(), ReportError> {
    let text = std::fs::read_to_string(metrics).map_err(|source| ReportError::Io { source, path: metrics.into() })?;
    let mut series: [Curves; 2] = Default::default();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|source| ReportError::Json { source, path: metrics.into() })?;
        let split = usize::from(v["split"] == "valid");
        let (steps, jepa, recon) = &mut series[split];
        steps.push(v["step"].as_f64().unwrap_or(f64::NAN) as f32);
        jepa.push(v["loss_jepa"].as_f64().unwrap_or(f64::NAN) as f32);
        recon.push(v["loss_recon"].as_f64().unwrap_or(f64::NAN) as f32);
    }
    let grey = RGBColor(120, 120, 120);
    let color = if embodiment == "human" { HUMAN } else { ROBOT };
    let panel = |title: &str, pick: fn(&Curves) -> &Vec<f32>| {
        // On the training steps' grid, the latest validation so far.
        let (train_steps, valid_steps) = (&series[0].0, &series[1].0);
        let valid_on_train: Vec<f32> = train_steps
            .iter()
            .map(|&s| match valid_steps.iter().rposition(|&v| v <= s) {
                Some(i) => pick(&series[1])[i],
                None => f32::NAN,
            })
            .collect();
        TimePanel {
            title: format!("{embodiment} encoder: {title}"),
            x_label: "step".into(),
            y_label: "loss".into(),
            t: train_steps.clone(),
            lines: vec![
                ("train".into(), pick(&series[0]).clone(), color),
                ("validation (latest)".into(), valid_on_train, grey),
            ],
            shaded: Vec::new(),
        }
    };
    timeseries(
        path,
        &[panel("JEPA loss (masked latent prediction)", |s| &s.1), panel("reconstruction loss", |s| &s.2)],
    )?;
    Ok(())
}
