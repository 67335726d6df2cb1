//! `report/alignment.{json,md}`: what `tactalign eval-alignment` measured (see
//! [`tactalign_models::eval::alignment`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use tactalign_models::eval::alignment::AlignmentReport;

use crate::ReportError;

/// Writes `alignment.json` and `alignment.md` into `dir`; returns the Markdown path.
pub fn alignment_report(dir: &Path, report: &AlignmentReport) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { source, path: dir.into() })?;
    let path = dir.join("alignment.json");
    let json =
        serde_json::to_string_pretty(report).map_err(|source| ReportError::Json { source, path: path.clone() })?;
    std::fs::write(&path, json + "\n").map_err(|source| ReportError::Io { source, path })?;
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
         (the aligned glove latents can only be as spread as the robot side of the pairs).",
        r.n_pairs,
        100.0 * r.pair_coverage.human,
        100.0 * r.pair_coverage.robot
    );
    let path = dir.join("alignment.md");
    std::fs::write(&path, s).map_err(|source| ReportError::Io { source, path: path.clone() })?;
    Ok(path)
}
