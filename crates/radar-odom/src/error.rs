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

/// `Ok` when every `(value, name)` is finite and above 0; otherwise the error naming the
/// first that is not (the configs' `validate`).
pub(crate) fn require_positive(fields: &[(f64, &str)]) -> Result<(), OdomError> {
    match fields.iter().find(|(v, _)| !(v.is_finite() && *v > 0.0)) {
        Some((v, name)) => Err(OdomError::Config(format!("{name} = {v} must be positive"))),
        None => Ok(()),
    }
}

/// `Ok` when every `(value, name)` is finite and at least 0; otherwise the error naming the
/// first that is not.
pub(crate) fn require_non_negative(fields: &[(f64, &str)]) -> Result<(), OdomError> {
    match fields.iter().find(|(v, _)| !(v.is_finite() && *v >= 0.0)) {
        Some((v, name)) => Err(OdomError::Config(format!("{name} = {v} must be >= 0"))),
        None => Ok(()),
    }
}
