//! Reports: PNG plots and JSON + Markdown summaries, one module per report.
//!
//! - [`plot`]: the plotting helpers every report uses.
//! - [`benchmark`]: what `tactalign synth` writes about the data it generated.
//! - [`encoder`]: what `tactalign eval-encoder` measures about a tactile encoder.
//! - [`alignment`]: what `tactalign eval-alignment` measures about the flow.
//! - [`policy`]: what `tactalign eval-policy` measures in closed-loop rollouts.

use std::path::PathBuf;

pub mod alignment;
pub mod benchmark;
pub mod encoder;
pub mod plot;
pub mod policy;

/// What can go wrong writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A dataset could not be read, or a report's JSON written.
    #[error(transparent)]
    Data(#[from] tactalign_data::DataError),
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// A file could not be read or written.
    #[error("reading or writing failed: {source} ({})", path.display())]
    Io {
        /// The error.
        source: std::io::Error,
        /// The file.
        path: PathBuf,
    },
    /// A model could not be loaded or evaluated.
    #[error(transparent)]
    Model(#[from] tactalign_models::ModelError),
    /// JSON metrics that do not parse.
    #[error("invalid JSON: {source} ({})", path.display())]
    Json {
        /// The error.
        source: serde_json::Error,
        /// The file.
        path: PathBuf,
    },
    /// The manifest lacks a dataset the report needs.
    #[error("the manifest lists no {0} dataset")]
    Missing(String),
}

/// Writes `value` as pretty JSON to `path`, atomically. Reports write it last:
/// a report whose JSON exists (what the pipeline checks) is complete.
fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), ReportError> {
    Ok(tactalign_data::files::write_json(path, value)?)
}
