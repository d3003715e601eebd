//! The one error type of the crate: every message names the file (or run folder) and what is
//! wrong, so a user can fix the input without reading the code.

use std::path::{Path, PathBuf};

/// Errors of training, evaluation, prediction and model files.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Reading sample sets or scenes failed.
    #[error(transparent)]
    Data(#[from] vehpose_data::Error),
    /// A configuration is invalid or inconsistent with the data.
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
    /// Weights or optimizer state could not be saved or loaded.
    #[error("{path}: {message}")]
    Weights { path: PathBuf, message: String },
    /// The training loss became NaN or infinite.
    #[error(
        "the training loss became {value} at epoch {epoch}, batch {batch}; the run stopped and \
         its last good checkpoint ({last_good}) is intact. Lower the learning rate or check the \
         samples, then resume"
    )]
    NonFiniteLoss {
        epoch: usize,
        batch: usize,
        value: f32,
        last_good: String,
    },
    /// A training session of a new run failed; the message says what became of the run
    /// folder (kept for `--resume`, removed, or the earlier run left unchanged).
    #[error("{message}")]
    Session {
        message: String,
        #[source]
        source: Box<Error>,
    },
    /// The chosen backend is not compiled into this build.
    #[error(
        "the {backend} backend is not compiled into this vehpose (it has: {compiled}); build \
         it with `--features {backend}`"
    )]
    BackendMissing {
        backend: &'static str,
        compiled: String,
    },
    /// A frame given to the streaming forecaster cannot be used (out of order, a duplicate
    /// id, a value that is not finite).
    #[error("stream frame at {timestamp_us} µs: {message}")]
    Frame { timestamp_us: i64, message: String },
    /// An input (JSON observation, sample) does not have the shape the model needs.
    #[error("{path}: {record}: {message}")]
    Input {
        path: PathBuf,
        record: String,
        message: String,
    },
}

/// A configuration value that cannot be used: the field, as a configuration file names it
/// (`trpe.theta`, `learning_rate`), and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ConfigError {
    pub field: &'static str,
    pub message: String,
}

impl ConfigError {
    pub(crate) fn new(field: &'static str, message: impl Into<String>) -> Self {
        ConfigError {
            field,
            message: message.into(),
        }
    }
}

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn config(path: &Path, message: impl Into<String>) -> Self {
        Error::Config {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    pub(crate) fn weights(path: &Path, message: impl std::fmt::Display) -> Self {
        Error::Weights {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }

    pub(crate) fn input(
        path: &Path,
        record: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Input {
            path: path.to_path_buf(),
            record: record.into(),
            message: message.into(),
        }
    }
}
