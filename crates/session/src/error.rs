//! Typed errors of a session.

use std::path::PathBuf;

/// Everything that can stop a session. The Display text is what `radar-slam run` prints
/// after `error:` (with anyhow's `{:#}`, the causes follow).
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The dataset folder could not be opened or read.
    #[error(transparent)]
    Dataset(#[from] radar_io::IoError),
    /// A dataset folder without any scan.
    #[error("{}: no radar scans (radar/*.png)", .0.display())]
    NoScans(PathBuf),
    /// The pipeline failed for good (not a bad scan, which is skipped).
    #[error(transparent)]
    Slam(#[from] radar_slam::SlamError),
    /// An output could not be written, or a source or sink could not be set up; the
    /// message names the file or the option.
    #[error(transparent)]
    Output(#[from] anyhow::Error),
}

/// Result alias for this crate.
pub type Result<T, E = SessionError> = std::result::Result<T, E>;
