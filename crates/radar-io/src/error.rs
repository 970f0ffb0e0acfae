//! Typed errors that name the file and what is wrong with it.

use std::path::PathBuf;

/// Result alias for this crate.
pub type Result<T, E = IoError> = std::result::Result<T, E>;

/// Everything that can go wrong reading or writing Oxford-format data.
///
/// Every variant names the file (or a description of the source when the data did not
/// come from a file) so a user can find the culprit.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system refused a read or write.
    // The OS message is part of the Display text, so it is not also exposed as `source()`:
    // reporters that print the whole chain (anyhow's `{:#}`) would repeat it.
    #[error("{path}: {cause}")]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// The file is not a decodable PNG (bad signature, truncated, corrupt).
    #[error("{path}: not a valid PNG: {reason}")]
    Png {
        /// The file involved.
        path: PathBuf,
        /// What the decoder said.
        reason: String,
    },
    /// The PNG decodes but is not an Oxford polar radar scan.
    #[error("{path}: not an Oxford polar radar scan: {reason}")]
    BadScan {
        /// The file involved.
        path: PathBuf,
        /// What is wrong (colour type, size, encoder, timestamps...).
        reason: String,
    },
    /// A text file (CSV, timestamps) has a malformed line.
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// The file involved.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A dataset folder is inconsistent (missing scans, gt referring to absent scans...).
    #[error("{path}: {reason}")]
    Dataset {
        /// The folder or file involved.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A request that does not fit the data (e.g. a grid too small, mismatched sizes).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

impl IoError {
    /// Wraps a `std::io::Error` with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        IoError::Io {
            path: path.into(),
            cause,
        }
    }
}
