//! Typed errors of the map store, map building and localisation.

use std::path::PathBuf;

/// Result alias for this crate.
pub type Result<T, E = MapError> = std::result::Result<T, E>;

/// Everything that can go wrong with a map; file errors name the file.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// SQLite refused an operation on the map file.
    #[error("{path}: {context}: {source}")]
    Sqlite {
        /// The map file.
        path: PathBuf,
        /// What was being done.
        context: String,
        /// What SQLite said.
        #[source]
        source: rusqlite::Error,
    },
    /// A file could not be read, written or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a radar map, or its contents are inconsistent.
    #[error("{path}: {reason}")]
    Format {
        /// The map file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The map was written with a newer schema than this build reads.
    #[error("{path}: map schema version {found}, this build reads up to {supported}")]
    Version {
        /// The map file.
        path: PathBuf,
        /// Schema version in the file.
        found: i64,
        /// Newest schema version this build reads.
        supported: i64,
    },
    /// A save was interrupted by its progress callback; the previous map is untouched.
    #[error("{path}: save interrupted after {keyframes} keyframes; the previous map is intact")]
    Interrupted {
        /// The map file.
        path: PathBuf,
        /// Keyframes written to the temporary file before the interruption.
        keyframes: usize,
    },
    /// Invalid input to map building or localisation (the message says which).
    #[error("{0}")]
    Invalid(String),
    /// The SLAM pipeline, place recognition or registration failed.
    #[error(transparent)]
    Slam(#[from] radar_slam::SlamError),
    /// Reading radar data failed.
    #[error(transparent)]
    RadarIo(#[from] radar_io::IoError),
    /// Writing the map picture failed.
    #[error("{path}: {reason}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What the encoder said.
        reason: String,
    },
}

impl MapError {
    pub(crate) fn sqlite(path: &std::path::Path, context: &str, source: rusqlite::Error) -> Self {
        MapError::Sqlite {
            path: path.to_path_buf(),
            context: context.to_string(),
            source,
        }
    }

    pub(crate) fn format(path: &std::path::Path, reason: impl Into<String>) -> Self {
        MapError::Format {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        MapError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
