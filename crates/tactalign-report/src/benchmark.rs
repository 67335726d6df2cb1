//! The benchmark's own report: what the generated data looks like, and proof that
//! the gap between the embodiments is real (naive transfer fails).
//!
//! Written by `tactalign synth` to `OUT/report/`: `benchmark.json`, `benchmark.md`,
//! `tactile_norms.png` (the paper's norm-histogram figure), `forces.png` (its
//! force-dataset figure) and `trajectories.png` (an alignment demonstration per task and embodiment).
//!
//! The naive-transfer check fits a linear force regressor on the robot's force-plate
//! frames from features both sensors share (the index fingertip's processed signal
//! summed per axis over its taxels, and its norm) and applies it unchanged to the
//! glove's frames.

use std::path::Path;

use serde::Serialize;
use tactalign_data::lerobot::read_dataset;
use tactalign_data::linalg::least_squares;
use tactalign_data::manifest::{Manifest, Role};
use tactalign_data::preprocess::{ProcessedEpisode, SignalConfig, process_episode};
use tactalign_data::recording::{Dataset, Embodiment};

pub use crate::ReportError;
use crate::plot::{HUMAN, HistPanel, ROBOT, Series, TimePanel, histograms, spans, timeseries};

/// Per-axis L1 error, newtons.
#[derive(Debug, Clone, Serialize)]
pub struct AxisL1 {
    /// Mean absolute error per axis (x, y, z).
    pub l1: [f64; 3],
    /// Frames evaluated.
    pub n: usize,
}

/// Distribution of the post-processed per-fingertip norm.
#[derive(Debug, Clone, Serialize)]
pub struct NormStats {
    /// Contact threshold, counts.
    pub threshold: f32,
    /// Share of fingertip-frames over the threshold.
    pub contact_share: f64,
    /// Median norm of non-contact fingertip-frames.
    pub median_non_contact: f32,
    /// 10th, 50th, 90th percentile of contact fingertip-frames.
    pub contact_p10_p50_p90: [f32; 3],
}

/// `benchmark.json`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchmarkReport {
    /// Post-processed tactile norms per embodiment (alignment and play data).
    pub norms: Vec<(Embodiment, NormStats)>,
    /// Robot force regressor on held-out robot force-plate frames (R -> R).
    pub force_r2r: AxisL1,
    /// The same regressor on glove force-plate frames (H -> R, naive transfer).
    pub force_h2r_naive: AxisL1,
    /// `force_h2r_naive / force_r2r` per axis.
    pub naive_error_ratio: [f64; 3],
}

fn load(out: &Path, manifest: &Manifest, role: Role, embodiment: Embodiment) -> Result<Dataset, ReportError> {
    let entry = manifest
        .datasets
        .iter()
        .find(|d| d.role == role && d.embodiment == embodiment)
        .ok_or_else(|| ReportError::Missing(format!("{role} {embodiment}")))?;
    Ok(read_dataset(&out.join(&entry.path))?)
}

fn processed(ds: &Dataset) -> Vec<ProcessedEpisode> {
    ds.episodes().iter().map(|e| process_episode(ds.spec(), e, &SignalConfig::default())).collect()
}

fn percentile(sorted: &[f32], p: f64) -> f32 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn norm_stats(norms: &[f32], threshold: f32) -> NormStats {
    let (mut contact, mut free): (Vec<f32>, Vec<f32>) = norms.iter().partition(|&&n| n >= threshold);
    contact.sort_by(f32::total_cmp);
    free.sort_by(f32::total_cmp);
    NormStats {
        threshold,
        contact_share: contact.len() as f64 / norms.len().max(1) as f64,
        median_non_contact: percentile(&free, 0.5),
        contact_p10_p50_p90: [0.1, 0.5, 0.9].map(|p| percentile(&contact, p)),
    }
}

/// Index-fingertip features `[sum_x, sum_y, sum_z, norm]` and force labels of the
/// frames in contact.
fn force_frames(ds: &Dataset, episodes: &[ProcessedEpisode]) -> (Vec<f64>, Vec<f64>) {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let per = ds.spec().sensor.values_per_finger();
    let slot = 1;
    for (episode, p) in ds.episodes().iter().zip(episodes) {
        for t in 0..p.len() {
            let (Some(row), Some(force)) = (p.tactile.row(t), episode.columns().force.row(t)) else { continue };
            let f = &force[3 * slot..3 * slot + 3];
            if !p.in_contact(t, slot) || f.iter().any(|v| !v.is_finite()) {
                continue;
            }
            let tip = &row[slot * per..(slot + 1) * per];
            let mut sums = [0.0_f64; 3];
            for (i, v) in tip.iter().enumerate() {
                sums[i % 3] += f64::from(*v);
            }
            let norm = tip.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
            x.extend([sums[0], sums[1], sums[2], norm]);
            y.extend(f.iter().map(|&v| f64::from(v)));
        }
    }
    (x, y)
}

fn l1(w: &[f64], x: &[f64], y: &[f64]) -> AxisL1 {
    let n = y.len() / 3;
    let mut sum = [0.0; 3];
    for i in 0..n {
        for k in 0..3 {
            let pred: f64 = (0..4).map(|j| x[i * 4 + j] * w[j * 3 + k]).sum::<f64>() + w[4 * 3 + k];
            sum[k] += (pred - y[i * 3 + k]).abs();
        }
    }
    AxisL1 { l1: sum.map(|s| s / n.max(1) as f64), n }
}

/// Writes the benchmark report for the synth output `out` into `out/report/`.
pub fn benchmark_report(out: &Path, manifest: &Manifest) -> Result<BenchmarkReport, ReportError> {
    let dir = out.join("report");
    std::fs::create_dir_all(&dir).map_err(|source| ReportError::Io { source, path: dir.clone() })?;

    // Norm histograms over play + alignment data.
    let mut norms = Vec::new();
    let mut hist_panels_data = Vec::new();
    for embodiment in Embodiment::ALL {
        let mut values = Vec::new();
        let mut threshold = 0.0;
        for role in [Role::Play, Role::Alignment] {
            let ds = load(out, manifest, role, embodiment)?;
            threshold = ds.spec().sensor.contact_threshold;
            for p in processed(&ds) {
                values.extend_from_slice(p.tactile_norm.as_slice());
            }
        }
        norms.push((embodiment, norm_stats(&values, threshold)));
        hist_panels_data.push((embodiment, values, threshold));
    }
    let panels: Vec<HistPanel<'_>> = hist_panels_data
        .iter()
        .map(|(e, values, threshold)| HistPanel {
            title: format!("{e}: post-processed tactile norm per fingertip"),
            x_label: "norm [counts]".into(),
            series: vec![Series {
                label: e.to_string(),
                values,
                color: if *e == Embodiment::Human { HUMAN } else { ROBOT },
            }],
            log10: true,
            bins: 80,
            markers: vec![(*threshold, format!("contact threshold {threshold}"))],
        })
        .collect();
    histograms(&dir.join("tactile_norms.png"), &panels)?;

    // Force distributions and the naive transfer.
    let robot = load(out, manifest, Role::Force, Embodiment::Robot)?;
    let human = load(out, manifest, Role::Force, Embodiment::Human)?;
    let (rx, ry) = force_frames(&robot, &processed(&robot));
    let (hx, hy) = force_frames(&human, &processed(&human));
    // Robot split 24:1 (paper Sec. "Force prediction evaluation"): every 25th frame held out.
    let (mut train_x, mut train_y, mut test_x, mut test_y) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..ry.len() / 3 {
        let (x, y) = (&rx[i * 4..i * 4 + 4], &ry[i * 3..i * 3 + 3]);
        if i % 25 == 24 {
            test_x.extend_from_slice(x);
            test_y.extend_from_slice(y);
        } else {
            train_x.extend_from_slice(x);
            train_y.extend_from_slice(y);
        }
    }
    let w = least_squares(&train_x, 4, &train_y, 3, 1e-6);
    let force_r2r = l1(&w, &test_x, &test_y);
    let force_h2r_naive = l1(&w, &hx, &hy);
    let naive_error_ratio = [0, 1, 2].map(|k| force_h2r_naive.l1[k] / force_r2r.l1[k].max(1e-9));

    let axis = |y: &[f64], k: usize| -> Vec<f32> { y.chunks_exact(3).map(|f| f[k] as f32).collect() };
    let force_axes: Vec<(Vec<f32>, Vec<f32>)> = (0..3).map(|k| (axis(&hy, k), axis(&ry, k))).collect();
    let panels: Vec<HistPanel<'_>> = force_axes
        .iter()
        .zip(["Fx", "Fy", "Fz"])
        .map(|((h, r), name)| HistPanel {
            title: format!("force-plate set: {name} of the index fingertip in contact (sensor frame)"),
            x_label: format!("{name} [N]"),
            series: vec![
                Series { label: "human".into(), values: h, color: HUMAN },
                Series { label: "robot".into(), values: r, color: ROBOT },
            ],
            log10: false,
            bins: 60,
            markers: vec![],
        })
        .collect();
    histograms(&dir.join("forces.png"), &panels)?;

    // One alignment demonstration per task and embodiment.
    let mut panels = Vec::new();
    for embodiment in Embodiment::ALL {
        let ds = load(out, manifest, Role::Alignment, embodiment)?;
        let mut tasks: Vec<&str> = Vec::new();
        let firsts = ds.episodes().iter().filter(|e| {
            let new = !tasks.contains(&e.meta().task.as_str());
            if new {
                tasks.push(&e.meta().task);
            }
            new
        });
        for episode in firsts.collect::<Vec<_>>() {
            let p = process_episode(ds.spec(), episode, &SignalConfig::default());
            let fps = ds.spec().fps as f32;
            let t: Vec<f32> = (0..p.len()).map(|i| i as f32 / fps).collect();
            let contact: Vec<bool> = (0..p.len()).map(|i| p.in_contact(i, 1)).collect();
            let shaded = spans(&t, &contact);
            let col =
                |a: &tactalign_data::recording::FrameArray, c: usize| -> Vec<f32> { a.rows().map(|r| r[c]).collect() };
            let color = if embodiment == Embodiment::Human { HUMAN } else { ROBOT };
            let task = &episode.meta().task;
            panels.push(TimePanel {
                x_label: "time [s]".into(),
                title: format!("{embodiment} {task} on {}: index fingertip (contact shaded)", episode.meta().object),
                y_label: "position [m]".into(),
                t: t.clone(),
                lines: vec![
                    ("index x".into(), col(&p.fingertip_pos, 3), color),
                    ("index z".into(), col(&p.fingertip_pos, 5), plotters::style::RGBColor(90, 90, 90)),
                    ("object x".into(), col(&p.object_pose, 0), plotters::style::RGBColor(44, 160, 44)),
                    ("object z".into(), col(&p.object_pose, 2), plotters::style::RGBColor(148, 103, 189)),
                ],
                shaded: shaded.clone(),
            });
            panels.push(TimePanel {
                x_label: "time [s]".into(),
                title: format!("{embodiment} {task}: index fingertip tactile norm and object rotation"),
                y_label: "norm / threshold, rad".into(),
                t,
                lines: vec![
                    (
                        "tactile norm / threshold".into(),
                        p.tactile_norm.rows().map(|r| r[1] / ds.spec().sensor.contact_threshold).collect(),
                        color,
                    ),
                    ("object rotation y [rad]".into(), col(&p.object_pose, 4), plotters::style::RGBColor(44, 160, 44)),
                ],
                shaded,
            });
        }
    }
    timeseries(&dir.join("trajectories.png"), &panels)?;

    let report = BenchmarkReport { norms, force_r2r, force_h2r_naive, naive_error_ratio };
    let path = dir.join("benchmark.md");
    std::fs::write(&path, markdown(&report, manifest)).map_err(|source| ReportError::Io { source, path })?;
    super::write_json(&dir.join("benchmark.json"), &report)?;
    Ok(report)
}

fn markdown(r: &BenchmarkReport, m: &Manifest) -> String {
    let (preset, seed) = (m.preset.as_deref().unwrap_or("unknown"), m.seed.map_or("unknown".into(), |s| s.to_string()));
    let mut s = format!("# Benchmark report (preset `{preset}`, seed {seed})\n\n## Datasets\n\n");
    s += "| dataset | role | episodes | frames |\n|---|---|---:|---:|\n";
    for d in &m.datasets {
        let count = |n: Option<usize>| n.map_or_else(String::new, |n| n.to_string());
        s += &format!("| `{}` | {} | {} | {} |\n", d.path, d.role, count(d.episodes), count(d.frames));
    }
    s += "\n## Demonstrator success (failures are dropped)\n\n| task | object | embodiment | kept / attempts |\n|---|---|---|---:|\n";
    for d in &m.demonstrator_success {
        s += &format!("| {} | {} | {} | {} / {} |\n", d.task, d.object, d.embodiment, d.successes, d.attempts);
    }
    s += "\n## Tactile norms after post-processing\n\n![norms](tactile_norms.png)\n\n";
    s += "| embodiment | threshold | contact share | median non-contact | contact p10 / p50 / p90 |\n|---|---:|---:|---:|---:|\n";
    for (e, n) in &r.norms {
        let [a, b, c] = n.contact_p10_p50_p90;
        s += &format!(
            "| {e} | {} | {:.1} % | {:.1} | {a:.0} / {b:.0} / {c:.0} |\n",
            n.threshold,
            100.0 * n.contact_share,
            n.median_non_contact
        );
    }
    s += "\n## The gap: naive force transfer\n\nA linear force regressor on the index fingertip's per-axis sums and norm, fitted on robot force-plate frames (24:1 split), applied unchanged to the glove:\n\n";
    s += "| | Fx L1 [N] | Fy L1 [N] | Fz L1 [N] | frames |\n|---|---:|---:|---:|---:|\n";
    for (name, a) in [("R -> R (held out)", &r.force_r2r), ("H -> R (naive)", &r.force_h2r_naive)] {
        s += &format!("| {name} | {:.3} | {:.3} | {:.3} | {} |\n", a.l1[0], a.l1[1], a.l1[2], a.n);
    }
    let [x, y, z] = r.naive_error_ratio;
    s += &format!("\nNaive transfer multiplies the error by {x:.1} / {y:.1} / {z:.1} (Fx / Fy / Fz).\n\n");
    s += "![forces](forces.png)\n\n![trajectories](trajectories.png)\n";
    s
}
