//! Typed errors of the dense odometry.

/// Everything that can go wrong in masking, matching or calibration.
#[derive(Debug, thiserror::Error)]
pub enum OdomError {
    /// A configuration value is out of its valid range (the message names the field).
    #[error("invalid odometry configuration: {0}")]
    Config(String),
    /// An input (image, scan) does not fit what the matcher was built for.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A scan could not be read or converted.
    #[error(transparent)]
    Io(#[from] radar_io::IoError),
    /// The FFT library rejected a buffer (an internal size mismatch).
    #[error("FFT failed: {0}")]
    Fft(String),
    /// A feature that is configured but not available in this build.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// A learned mask could not be loaded or run (runtime missing, model does not fit).
    #[error("mask model: {0}")]
    Mask(String),
    /// Calibration could not be carried out (too few frames, no ground truth...).
    #[error("calibration failed: {0}")]
    Calibration(String),
}
