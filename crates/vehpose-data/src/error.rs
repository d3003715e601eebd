//! The data crate's one error type: every variant names the file (and, where there is one,
//! the record) so a user can find what is wrong.

use std::path::PathBuf;

/// Errors of the data crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The Parquet/Arrow layer failed on a file.
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    /// A file's schema does not match what vehpose expects.
    #[error("{path}: wrong schema: {message}")]
    Schema { path: PathBuf, message: String },
    /// A record (row, frame, message) holds a bad value.
    #[error("{path}: record {record}: {message}")]
    Record {
        path: PathBuf,
        record: String,
        message: String,
    },
    /// A scene violates the scene model's invariants.
    #[error("scene {scene:?}: {message}")]
    Scene { scene: String, message: String },
    /// An argument or parameter is out of range.
    #[error("invalid parameter: {0}")]
    Invalid(String),
}

/// Result alias of the data crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// A bad record in `path`.
    pub fn record(
        path: impl Into<PathBuf>,
        record: impl ToString,
        message: impl Into<String>,
    ) -> Self {
        Error::Record {
            path: path.into(),
            record: record.to_string(),
            message: message.into(),
        }
    }

    /// A schema mismatch in `path`.
    pub fn schema(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Schema {
            path: path.into(),
            message: message.into(),
        }
    }
}
