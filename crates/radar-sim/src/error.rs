//! Typed errors of the simulator.

use std::path::PathBuf;

/// Result alias for this crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

/// Everything that can go wrong configuring or running a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of its valid range (the message names the field).
    #[error("invalid simulation config: {0}")]
    Config(String),
    /// A route could not be built (e.g. a ground-truth CSV with too few poses).
    #[error("route: {0}")]
    Route(String),
    /// Reading or writing Oxford-format files failed.
    #[error(transparent)]
    Io(#[from] radar_io::IoError),
    /// Writing an auxiliary file (sim.json, labels) failed.
    #[error("{path}: {source}")]
    File {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A text file (e.g. `gt/world_poses.csv`) has a malformed line.
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// The file involved.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Serialising the run description failed.
    #[error("{path}: {reason}")]
    Json {
        /// The file involved.
        path: PathBuf,
        /// What serde said.
        reason: String,
    },
}

impl SimError {
    /// Wraps a `std::io::Error` with the path it concerns.
    pub fn file(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::File {
            path: path.into(),
            source,
        }
    }
}
