//! Covariance consistency: the Mahalanobis distance of per-frame errors.
//!
//! For each relative pose with covariance `S` (over x, y, yaw, metres and radians, as in the
//! CSV), `d^2 = e^T S^-1 e` with `e` the parameter difference estimate - ground truth
//! ([`crate::rpe::FrameError::delta_xyyaw`]). For calibrated Gaussian errors `d^2` is
//! chi-square with 3 degrees of freedom: mean 3, and 95 % of frames below 7.815.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::error::{EvalError, Result};
use crate::geometry::check_same_len;
use crate::rpe::FrameError;
use crate::stats::Summary;

/// The 95 % quantile of chi-square with 3 degrees of freedom.
pub const CHI2_3DOF_95: f64 = 7.814_727_903_251_178;

/// Mahalanobis consistency of a set of per-frame errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MahalanobisReport {
    /// Frames with a usable covariance.
    pub frames: usize,
    /// Frames skipped because their covariance was absent, non-finite or not positive
    /// definite.
    pub skipped: usize,
    /// Squared Mahalanobis distances `d^2` (mean ~3 when calibrated; `None` when no frame
    /// had a usable covariance).
    pub d2: Option<Summary>,
    /// Fraction of frames with `d^2` above [`CHI2_3DOF_95`] (0.05 when calibrated).
    pub fraction_above_chi2_95: Option<f64>,
}

/// `e^T S^-1 e`, or `None` when `S` is not finite and positive definite.
pub fn mahalanobis_squared(error: &Vector3<f64>, covariance: &Matrix3<f64>) -> Option<f64> {
    if !covariance.iter().all(|v| v.is_finite()) || !error.iter().all(|v| v.is_finite()) {
        return None;
    }
    let symmetric = 0.5 * (covariance + covariance.transpose());
    let cholesky = symmetric.cholesky()?;
    let d2 = error.dot(&cholesky.solve(error));
    d2.is_finite().then_some(d2)
}

/// Mahalanobis report of `errors[k]` under `covariances[k]` (`None` entries are skipped).
pub fn mean_mahalanobis(
    errors: &[FrameError],
    covariances: &[Option<Matrix3<f64>>],
) -> Result<MahalanobisReport> {
    check_same_len(errors, covariances, "errors and covariances")?;
    let mut d2 = Vec::with_capacity(errors.len());
    for (e, c) in errors.iter().zip(covariances) {
        if let Some(value) = c
            .as_ref()
            .and_then(|c| mahalanobis_squared(&Vector3::from(e.delta_xyyaw), c))
        {
            d2.push(value);
        }
    }
    let fraction = (!d2.is_empty())
        .then(|| d2.iter().filter(|&&v| v > CHI2_3DOF_95).count() as f64 / d2.len() as f64);
    Ok(MahalanobisReport {
        frames: d2.len(),
        skipped: errors.len() - d2.len(),
        d2: Summary::of(&d2),
        fraction_above_chi2_95: fraction,
    })
}

/// Mean `d^2` only, failing when no frame has a usable covariance.
pub fn mean_mahalanobis_d2(
    errors: &[FrameError],
    covariances: &[Option<Matrix3<f64>>],
) -> Result<f64> {
    mean_mahalanobis(errors, covariances)?
        .d2
        .map(|s| s.mean)
        .ok_or(EvalError::TooFew {
            what: "frames with a positive-definite covariance",
            needed: 1,
            got: 0,
        })
}
