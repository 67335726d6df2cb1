//! `report/alignment.{json,md}` and its plots: what `tactalign eval-alignment`
//! measured (see [`tactalign_models::eval::alignment`]).
//!
//! - `latents_2d.png`: the 2-D embedding of H, R and g(H), coloured by embodiment
//!   and, where force-labelled recordings were given, by normalised force; then
//!   the glove latents carried by each no-pair baseline, b(H), beside R.
//! - `flow_over_t.png`: the glove subsample carried through the flow, t = 0 .. 1.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use tactalign_models::eval::alignment::{
    AlignmentReport, Baselines, Embedded, ForceLatents, Sensitivity, SensitivityRow, TIE_MARGIN,
};
use tactalign_models::eval::embedding::Method;

use crate::plot::{Colors, HUMAN, ROBOT, ScatterLayer, ScatterPanel, THIRD, scatter};
use crate::{ReportError, write_json};

/// The paper's figures (TactAlign, Sec. "Tactile Alignment" and App.), for the
/// Markdown beside ours.
pub mod paper {
    /// EMD on the 2-D UMAP embedding before and after alignment, and the reduction.
    pub const EMD_2D: [f64; 3] = [0.091, 0.020, 0.78];
    /// Reduction of the H->R force error by alignment (Fx, Fy, Fz).
    pub const FORCE_REDUCTION: [f64; 3] = [0.98, 0.99, 0.93];
    /// EMD reduction for lambda in {0.8, 0.9, 1.0, 1.1, 1.2} (App. "Balancing Term").
    pub const LAMBDA: [(f64, f64); 5] = [(0.8, 0.805), (0.9, 0.825), (1.0, 0.832), (1.1, 0.806), (1.2, 0.792)];
    /// EMD reduction for delta in {1.5, .. 3.5} (App. "Pseudo-Pair Construction").
    pub const DELTA: [(f64, f64); 5] = [(1.5, 0.827), (2.0, 0.832), (2.5, 0.839), (3.0, 0.807), (3.5, 0.839)];
}

/// What the plots draw besides the report's numbers.
pub struct AlignmentPlots<'a> {
    /// The first subsample and how to embed it.
    pub embedded: &'a Embedded,
    /// The glove subsample along the flow: `(time, (n, d) latents)` per snapshot.
    pub path: &'a [(f32, Vec<f32>)],
    /// The force-probe latents, where force-labelled recordings were given.
    pub force: Option<&'a ForceLatents>,
}

fn points(flat: &[f32]) -> Vec<(f32, f32)> {
    flat.chunks_exact(2).map(|p| (p[0], p[1])).collect()
}

fn one(flat: &[f32], color: plotters::style::RGBColor, label: &str) -> ScatterLayer {
    ScatterLayer { points: points(flat), colors: Colors::One(color, label.into()) }
}

/// `|F|` scaled by the 99th percentile of `reference`, clamped to `[0, 1]`.
fn normalised(force: &[f32], reference: &[f32]) -> Vec<f32> {
    let mut sorted: Vec<f32> = reference.iter().copied().filter(|f| f.is_finite()).collect();
    sorted.sort_by(f32::total_cmp);
    let scale = sorted.get(sorted.len() * 99 / 100).copied().unwrap_or(1.0).max(1e-6);
    force.iter().map(|f| (f / scale).clamp(0.0, 1.0)).collect()
}

/// At most this many points of each force-plate set go into the force panels
/// (the embedding's neighbour search is quadratic in all the points it embeds).
const FORCE_POINTS: usize = 1000;

/// Every `ceil(n / FORCE_POINTS)`-th row of `(n, d)` latents and of their `(n,)` forces.
fn thinned(latents: &[f32], force: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (n, d) = (force.len(), latents.len() / force.len().max(1));
    let stride = n.div_ceil(FORCE_POINTS).max(1);
    let rows = (0..n).step_by(stride);
    (rows.clone().flat_map(|i| latents[i * d..(i + 1) * d].iter().copied()).collect(), rows.map(|i| force[i]).collect())
}

fn draw(dir: &Path, plots: &AlignmentPlots<'_>) -> Result<Vec<String>, ReportError> {
    let e = plots.embedded;
    let std = |raw: &[f32]| e.standardizer.apply(raw);
    // The force-plate sets (robot, glove, aligned glove) embedded with the first
    // subsample, so that every panel shares one map.
    let force = plots.force.map(|f| {
        let (robot, robot_force) = thinned(&f.robot, &f.robot_force);
        let (human, human_force) = thinned(&f.human, &f.human_force);
        let (aligned, _) = thinned(&f.aligned, &f.human_force);
        ([std(&robot), std(&human), std(&aligned)], [robot_force, human_force], f)
    });
    let mut sets = vec![e.human.as_slice(), &e.robot, &e.aligned];
    if let Some((latents, ..)) = &force {
        sets.extend(latents.iter().map(Vec::as_slice));
    }
    sets.extend(e.baselines.iter().map(|(_, b)| b.as_slice()));
    let flat = e.embed(&sets);
    let mut panels = vec![
        ScatterPanel {
            title: "before: H and R".into(),
            layers: vec![one(&flat[1], ROBOT, "R"), one(&flat[0], HUMAN, "H")],
        },
        ScatterPanel {
            title: "after: g(H) and R".into(),
            layers: vec![one(&flat[1], ROBOT, "R"), one(&flat[2], THIRD, "g(H)")],
        },
        ScatterPanel {
            title: "all three".into(),
            layers: vec![one(&flat[0], HUMAN, "H"), one(&flat[1], ROBOT, "R"), one(&flat[2], THIRD, "g(H)")],
        },
    ];
    if let Some((_, [robot_force, human_force], f)) = &force {
        let viridis = |flat: &[f32], force: &[f32], reference: &[f32]| ScatterLayer {
            points: points(flat),
            colors: Colors::Viridis(normalised(force, reference)),
        };
        panels.extend([
            ScatterPanel {
                title: "force-plate R, by |F| / p99".into(),
                layers: vec![viridis(&flat[3], robot_force, &f.robot_force)],
            },
            ScatterPanel {
                title: "force-plate H, by |F| / p99".into(),
                layers: vec![viridis(&flat[4], human_force, &f.human_force)],
            },
            ScatterPanel {
                title: "force-plate g(H), by |F| / p99 (H)".into(),
                layers: vec![viridis(&flat[5], human_force, &f.human_force)],
            },
        ]);
    }
    // The baselines' sets come after the force panels' three, where those are drawn.
    let first_baseline = if force.is_some() { 6 } else { 3 };
    for ((kind, _), b) in e.baselines.iter().zip(&flat[first_baseline..]) {
        panels.push(ScatterPanel {
            title: format!("no pairs, {}: b(H) and R", kind.title()),
            layers: vec![one(&flat[1], ROBOT, "R"), one(b, THIRD, "b(H)")],
        });
    }
    scatter(&dir.join("latents_2d.png"), &panels, 3, false)?;
    // R and the glove subsample at every snapshot along the flow, embedded together.
    let snapshots: Vec<Vec<f32>> = plots.path.iter().map(|(_, latents)| std(latents)).collect();
    let mut sets = vec![e.robot.as_slice()];
    sets.extend(snapshots.iter().map(Vec::as_slice));
    let flat = e.embed(&sets);
    let flow: Vec<ScatterPanel> = plots
        .path
        .iter()
        .zip(&flat[1..])
        .map(|((t, _), snapshot)| ScatterPanel {
            title: format!("t = {t:.2}"),
            layers: vec![one(&flat[0], ROBOT, "R"), one(snapshot, THIRD, "glove along the flow")],
        })
        .collect();
    scatter(&dir.join("flow_over_t.png"), &flow, flow.len(), true)?;
    Ok(vec!["latents_2d.png".into(), "flow_over_t.png".into()])
}

/// Writes `alignment.json`, `alignment.md` and the plots into `dir`; returns the
/// Markdown path.
pub fn alignment_report(
    dir: &Path,
    report: &AlignmentReport,
    plots: &AlignmentPlots<'_>,
) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { source, path: dir.into() })?;
    let pngs = draw(dir, plots)?;
    let r = report;
    let mut s = String::new();
    let _ = writeln!(s, "# Tactile alignment\n");
    let _ = writeln!(
        s,
        "Exact EMD (W1, Euclidean) in the latent space standardised by the robot latents, {} points per side, \
         mean of {} seeded subsamples.\n",
        r.n_samples, r.n_seeds
    );
    let _ = writeln!(s, "| EMD(H, R) | EMD(g(H), R) | floor EMD(R_a, R_b) | reduction | gap closed |");
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|");
    let _ = writeln!(
        s,
        "| {:.3} | {:.3} | {:.3} | {:.1} % | {:.1} % |\n",
        r.emd_before,
        r.emd_after,
        r.emd_floor,
        100.0 * r.emd_reduction,
        100.0 * r.emd_gap_closed
    );
    let _ = writeln!(
        s,
        "{} pseudo-pairs; they use {:.1} % of the human latents and {:.1} % of the robot latents \
         (the aligned glove latents can only be as spread as the robot side of the pairs).\n",
        r.n_pairs,
        100.0 * r.pair_coverage.human,
        100.0 * r.pair_coverage.robot
    );
    if let Some(o) = &r.oracle {
        let _ = writeln!(
            s,
            "The ceiling: a flow trained the same way on the oracle coupling ({} pairs of glove and robot samples \
             of the same fingertip matched by ground-truth force, not by motion) reaches EMD(g(H), R) = {:.3}, \
             gap closed {:.1} % (ours: {:.1} %).\n",
            o.n_pairs,
            o.emd_after,
            100.0 * o.emd_gap_closed,
            100.0 * r.emd_gap_closed
        );
    }
    if !r.euler_steps.is_empty() {
        let _ = writeln!(s, "With fewer Euler steps (the real-time fast path), same subsamples:\n");
        let _ = writeln!(s, "| Euler steps | EMD(g(H), R) | reduction | gap closed |");
        let _ = writeln!(s, "|---:|---:|---:|---:|");
        for row in &r.euler_steps {
            let _ = writeln!(
                s,
                "| {} | {:.3} | {:.1} % | {:.1} % |",
                row.steps,
                row.emd_after,
                100.0 * row.emd_reduction,
                100.0 * row.emd_gap_closed
            );
        }
        let _ = writeln!(s);
    }
    let (e2, p) = (&r.emd_2d, paper::EMD_2D);
    let how = match e2.embedding {
        Method::Umap => {
            "UMAP of each subsample's H, g(H), R_a and R_b together: 15 neighbours, min_dist 0.1, \
                         500 seeded epochs from the PCA coordinates, as the paper's plots"
        }
        Method::Pca => {
            "the first two principal components of each subsample's H, g(H), R_a and R_b together; \
                        the paper embeds with UMAP"
        }
    };
    let _ = writeln!(s, "On the 2-D embedding of the plots ({how}; coordinates scaled to the unit box):\n");
    let _ = writeln!(s, "| | EMD(H, R) | EMD(g(H), R) | floor | reduction |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|");
    let _ =
        writeln!(s, "| ours | {:.4} | {:.4} | {:.4} | {:.1} % |", e2.before, e2.after, e2.floor, 100.0 * e2.reduction);
    let _ = writeln!(s, "| paper (UMAP) | {:.3} | {:.3} | | {:.0} % |\n", p[0], p[1], 100.0 * p[2]);
    if !e2.subsample_reductions.is_empty() {
        let each: Vec<String> = e2.subsample_reductions.iter().map(|x| format!("{:.1} %", 100.0 * x)).collect();
        let _ = writeln!(s, "The reduction of each seeded subsample on its own: {}.\n", each.join(", "));
    }
    if let Some(f) = &r.force_l1 {
        let _ = writeln!(
            s,
            "Force probe across embodiments (MLP 2 x 64 ReLU on frozen robot latents of the robot's force-plate \
             recording, {} training samples; R->R on {} held-out robot samples, H->R on all {} glove samples), \
             L1 error in newtons, mean ± std over seeds:\n",
            f.n_robot_train, f.n_robot_test, f.n_human
        );
        let _ = writeln!(s, "| | Fx | Fy | Fz |");
        let _ = writeln!(s, "|---|---:|---:|---:|");
        for (name, m) in [("R->R", &f.r2r), ("H->R raw", &f.h2r_raw), ("H->R aligned", &f.h2r_aligned)] {
            let cell = |a: usize| format!("{:.3} ± {:.3}", m.mean[a], m.std[a]);
            let _ = writeln!(s, "| {name} | {} | {} | {} |", cell(0), cell(1), cell(2));
        }
        if let Some(o) = r.oracle.as_ref().and_then(|o| o.force_l1.as_ref()) {
            let m = &o.h2r_aligned;
            let cell = |a: usize| format!("{:.3} ± {:.3}", m.mean[a], m.std[a]);
            let _ = writeln!(s, "| H->R through the oracle flow | {} | {} | {} |", cell(0), cell(1), cell(2));
        }
        let pct = |v: [f64; 3]| v.map(|x| format!("{:.0} %", 100.0 * x));
        let [a, b, c] = pct(f.h2r_reduction);
        let _ = writeln!(s, "| H->R cut by alignment | {a} | {b} | {c} |");
        let [a, b, c] = pct(paper::FORCE_REDUCTION);
        let _ = writeln!(s, "| paper: cut by alignment | {a} | {b} | {c} |\n");
    }
    if let Some(b) = &r.baselines {
        baselines_table(&mut s, r, b);
    }
    for png in pngs {
        let _ = writeln!(s, "![{png}]({png})\n");
    }
    let path = dir.join("alignment.md");
    std::fs::write(&path, s).map_err(|source| ReportError::Io { source, path: path.clone() })?;
    write_json(&dir.join("alignment.json"), report)?;
    Ok(path)
}

/// The flow beside the maps that use no pairs, and every figure on which one of
/// them matches or beats it.
fn baselines_table(s: &mut String, r: &AlignmentReport, b: &Baselines) {
    let _ = writeln!(
        s,
        "Beside maps that use no pairs (SPEC 1.7), fitted on the same latents, on the same subsamples and \
         probes; each 2-D figure embeds its map's subsamples as the flow's are:\n"
    );
    let force = r.force_l1.as_ref().map(|f| f.h2r_aligned.mean);
    let axes = |m: Option<[f64; 3]>| m.map_or(" | | ".into(), |m| format!("{:.3} | {:.3} | {:.3}", m[0], m[1], m[2]));
    let _ = writeln!(s, "| map | EMD(g(H), R) | gap closed | 2-D reduction | force L1 Fx | Fy | Fz (N) |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|");
    let _ = writeln!(
        s,
        "| the flow (pairs) | {:.3} | {:.1} % | {:.1} % | {} |",
        r.emd_after,
        100.0 * r.emd_gap_closed,
        100.0 * r.emd_2d.reduction,
        axes(force)
    );
    for (kind, f) in b.all() {
        let _ = writeln!(
            s,
            "| {} (no pairs) | {:.3} | {:.1} % | {:.1} % | {} |",
            kind.title(),
            f.emd_after,
            100.0 * f.emd_gap_closed,
            100.0 * f.emd_2d.reduction,
            axes(f.force_l1.as_ref().map(|m| m.mean))
        );
    }
    let _ = writeln!(s);
    let ties: Vec<String> = b
        .all()
        .iter()
        .filter(|(_, f)| !f.matches_flow.is_empty())
        .map(|(kind, f)| format!("{} on {}", kind.title(), f.matches_flow.join(", ")))
        .collect();
    let margin = 100.0 * TIE_MARGIN;
    let _ = if ties.is_empty() {
        writeln!(s, "The flow beats both baselines on every figure by more than {margin:.0} %.\n")
    } else {
        writeln!(
            s,
            "**A map without pairs matches or beats the flow** (within {margin:.0} %): {}. There the pairs add \
             nothing an affine map does not.\n",
            ties.join("; ")
        )
    };
}

/// Writes `sensitivity.json` and `sensitivity.md` into `dir`; returns the
/// Markdown path.
pub fn sensitivity_report(dir: &Path, report: &Sensitivity) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { source, path: dir.into() })?;
    let r = report;
    let mut s = String::new();
    let _ = writeln!(s, "# Sensitivity of the alignment to lambda and delta\n");
    let _ = writeln!(
        s,
        "Each config: pseudo-pairs, a flow trained {} steps, and the latent-space EMD (robot-standardised, {} \
         points per side, mean of {} seeded subsamples; EMD(H, R) {:.3}, floor {:.3}). One parameter moves, the \
         other stays at lambda = {}, delta = {}. The paper's row is its UMAP-plot EMD reduction.\n",
        r.flow_steps, r.n_samples, r.n_seeds, r.emd_before, r.emd_floor, r.base_lambda, r.base_delta
    );
    // (parameter, its values, the paper's reductions, whether it is lambda)
    let tables = [
        ("lambda", r.lambda.as_slice(), paper::LAMBDA.as_slice(), true),
        ("delta", r.delta.as_slice(), paper::DELTA.as_slice(), false),
    ];
    for (name, values, paper, is_lambda) in tables {
        if values.is_empty() {
            continue;
        }
        let rows: Vec<Option<&SensitivityRow>> =
            values.iter().map(|&v| if is_lambda { r.row(v, r.base_delta) } else { r.row(r.base_lambda, v) }).collect();
        let cells = |f: &dyn Fn(&SensitivityRow) -> String| {
            rows.iter().map(|x| x.map_or("".into(), f)).collect::<Vec<_>>().join(" | ")
        };
        let _ = writeln!(s, "| {name} | {} |", values.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(s, "|---|{}", "---:|".repeat(values.len()));
        let _ = writeln!(s, "| pseudo-pairs | {} |", cells(&|x| x.n_pairs.to_string()));
        let _ = writeln!(s, "| EMD(g(H), R) | {} |", cells(&|x| format!("{:.3}", x.emd_after)));
        let _ = writeln!(s, "| EMD reduction | {} |", cells(&|x| format!("{:.1} %", 100.0 * x.emd_reduction)));
        let _ = writeln!(s, "| gap closed | {} |", cells(&|x| format!("{:.1} %", 100.0 * x.emd_gap_closed)));
        let _ = writeln!(s, "| 2-D EMD reduction | {} |", cells(&|x| format!("{:.1} %", 100.0 * x.emd_2d_reduction)));
        let paper_cells: Vec<String> = values
            .iter()
            .map(|v| paper.iter().find(|(p, _)| p == v).map_or("".into(), |(_, red)| format!("{:.1} %", 100.0 * red)))
            .collect();
        let _ = writeln!(s, "| paper: EMD reduction (UMAP) | {} |\n", paper_cells.join(" | "));
    }
    let path = dir.join("sensitivity.md");
    std::fs::write(&path, s).map_err(|source| ReportError::Io { source, path: path.clone() })?;
    write_json(&dir.join("sensitivity.json"), report)?;
    Ok(path)
}
