//! Masked FFT correlative radar odometry with calibrated covariance (Masking by Moving).
//!
//! Two consecutive scans become masked Cartesian images; for each candidate yaw the later
//! image is rotated about the sensor and FFT cross-correlated with the earlier one, giving a
//! [`CorrelationVolume`] over `(x, y, yaw)`. A softmax over the volume gives the pose
//! (soft-argmax) and its 3x3 covariance.
//!
//! - [`DenseOdometry`]: scans in, `T_{k-1,k}` with covariance out (gt convention), each scan
//!   matched against a keyframe a few metres back ([`keyframe`]).
//! - [`DenseMatcher`]: the matcher on Cartesian images, exact or fast.
//! - [`mask`]: raw, classical (k-strongest / CA-CFAR) and the learned-mask hook.
//! - [`calibration`]: the covariance temperature that makes Mahalanobis distances ~3.
//!
//! Frames (DESIGN.md section 2): x forward, y right, yaw positive = right turn; poses are
//! `T_{k-1,k}`, the later scan's pose in the earlier scan's frame; metres and radians.

pub mod calibration;
mod cartesian;
pub mod co_moving;
mod disk;
pub mod error;
mod fft2;
pub mod fourier_mellin;
pub mod health;
pub mod keyframe;
pub mod learned;
pub mod local_map;
pub mod mask;
pub mod matcher;
pub mod mode;
pub mod motion;
pub mod odometry;
pub mod reach;
mod shear;
pub mod volume;
pub mod window;

pub use calibration::{
    calibrate_beta_cov, mahalanobis_squared, BetaGrid, CalibrationFrame, CalibrationReport,
};
pub use co_moving::CoMovingConfig;
pub use error::OdomError;
pub use health::{FrameHealth, HealthConfig, HealthReason, Verdict};
pub use keyframe::{KeyframeConfig, KeyframeMatch};
pub use learned::LearnedMask;
pub use local_map::LocalMapConfig;
pub use mask::{CfarConfig, ClassicalMaskConfig, ImageMask, MaskConfig};
pub use matcher::{
    DenseMatcher, FastModeConfig, MatchMode, MatchResult, MatcherConfig, MatcherState,
    ReferenceSpectrum,
};
pub use mode::ModeSelectionConfig;
pub use odometry::{DenseOdometry, DenseOdometryConfig};
pub use reach::ReachConfig;
pub use volume::{Cell, CorrelationVolume, SoftmaxMoments, VolumeWindow};
pub use window::{FusedIncrement, WindowConfig, WindowMeasurement};
