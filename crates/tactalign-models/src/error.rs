//! The models crate's one error type.
//!
//! Messages name the field or file involved, with the path last.

use std::path::PathBuf;

/// Everything that can go wrong building, training, saving or loading a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A config value that cannot work.
    #[error("invalid config: {field} = {value}: {reason}")]
    Config {
        /// Dotted name of the field (`encoder.n_heads`).
        field: String,
        /// The value found, as written.
        value: String,
        /// Why it was refused.
        reason: String,
    },

    /// Input data that does not fit the model.
    #[error("{reason} ({})", path.display())]
    Input {
        /// What is wrong, naming the field.
        reason: String,
        /// The file or directory it came from.
        path: PathBuf,
    },

    /// The operating system refused a read, write or rename.
    #[error("{action} failed: {source} ({})", path.display())]
    Io {
        /// What was being done.
        action: &'static str,
        /// The underlying error.
        source: std::io::Error,
        /// The file or directory involved.
        path: PathBuf,
    },

    /// A JSON file that does not parse into its schema.
    #[error("invalid JSON: {source} ({})", path.display())]
    Json {
        /// The underlying error, with line and column.
        source: serde_json::Error,
        /// The JSON file.
        path: PathBuf,
    },

    /// Weights or training state that could not be stored or restored.
    #[error("{reason} ({})", path.display())]
    Record {
        /// What went wrong, as the storage layer reported it.
        reason: String,
        /// The file involved.
        path: PathBuf,
    },

    /// A run-time observation that does not fit the policy.
    #[error("observation {field}: {reason}")]
    Observation {
        /// The observation's field (`tactile`, `fingertip_pos`, `wrist_pose`).
        field: &'static str,
        /// What is wrong.
        reason: String,
    },

    /// An error of the data layer (reading datasets, windows).
    #[error(transparent)]
    Data(#[from] tactalign_data::DataError),
}

/// Result with [`ModelError`].
pub type Result<T, E = ModelError> = std::result::Result<T, E>;

impl ModelError {
    /// A [`ModelError::Config`] for `field = value`.
    pub fn config(field: impl Into<String>, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        Self::Config { field: field.into(), value: value.to_string(), reason: reason.into() }
    }

    /// A closure mapping an I/O error on `path` while doing `action`.
    pub fn io(action: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { action, source, path }
    }
}
