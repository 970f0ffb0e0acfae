//! Typed errors of the keypoint front end.

/// Everything that can go wrong detecting, matching or registering radar keypoints.
#[derive(Debug, thiserror::Error)]
pub enum KeypointError {
    /// A configuration value is out of range; the message names the field and the value.
    #[error("invalid keypoint configuration: {0}")]
    InvalidConfig(String),
    /// An input (scan, image, network output) does not fit what was expected.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// Registration found no solution that passes the quality checks; the message gives the
    /// quality figures so a caller can see how far off it was.
    #[error("no consistent registration: {0}")]
    NoConsensus(String),
    /// Reading or converting radar data failed.
    #[error(transparent)]
    Io(#[from] radar_io::IoError),
}

/// Result alias for this crate.
pub type Result<T, E = KeypointError> = std::result::Result<T, E>;
