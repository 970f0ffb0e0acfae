//! Covariance calibration: the softmax temperature `beta_cov` for which the mean squared
//! Mahalanobis distance of per-frame errors against ground truth is 3 (its expectation for a
//! calibrated 3-dof Gaussian). The pose keeps its own temperature `beta`.

use nalgebra::{Matrix3, Vector3};

use crate::error::OdomError;
use crate::volume::{cell_moments, Cell, CorrelationVolume};

/// One frame's material for calibration.
#[derive(Debug, Clone)]
pub struct CalibrationFrame {
    /// The estimate `(x, y, yaw)` (from `beta`), metres and radians.
    pub estimate: Vector3<f64>,
    /// The ground truth `(x, y, yaw)` of the same relative pose.
    pub truth: Vector3<f64>,
    /// The volume's significant cells (see
    /// [`CorrelationVolume::significant_cells`](crate::CorrelationVolume::significant_cells)),
    /// gathered at a temperature at or below the lowest `beta_cov` searched.
    pub cells: Vec<Cell>,
}

impl CalibrationFrame {
    /// A frame from the matcher's last volume: the cells of weight above `exp(-tail)` of the
    /// peak at temperature `beta_min` (at most `max_cells`, the strongest kept), with the
    /// estimate and ground truth `(x, y, yaw)`.
    pub fn from_volume(
        volume: &CorrelationVolume,
        estimate: Vector3<f64>,
        truth: Vector3<f64>,
        beta_min: f64,
        tail: f64,
        max_cells: usize,
    ) -> Self {
        let cells = volume.significant_cells(beta_min, tail, max_cells);
        Self {
            estimate,
            truth,
            cells,
        }
    }
}

/// The outcome of [`calibrate_beta_cov`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationReport {
    /// Frames used.
    pub frames: usize,
    /// `beta_cov` before calibration.
    pub beta_cov_before: f64,
    /// Mean squared Mahalanobis distance with `beta_cov_before`.
    pub mean_d2_before: f64,
    /// The calibrated `beta_cov`.
    pub beta_cov_after: f64,
    /// Mean squared Mahalanobis distance with `beta_cov_after`.
    pub mean_d2_after: f64,
    /// Whether the target was bracketed (otherwise `beta_cov_after` is the nearest bound).
    pub converged: bool,
}

/// Squared Mahalanobis distance `e^T S^-1 e` of an `(x, y, yaw)` error; `None` when `S` is
/// not positive definite.
pub fn mahalanobis_squared(error: &Vector3<f64>, covariance: &Matrix3<f64>) -> Option<f64> {
    let chol = nalgebra::Cholesky::new(*covariance)?;
    let d2 = error.dot(&chol.solve(error));
    d2.is_finite().then_some(d2)
}

/// The `(x, y, yaw)` error `estimate - truth`, yaw wrapped to `(-pi, pi]`.
pub fn pose_error(estimate: &Vector3<f64>, truth: &Vector3<f64>) -> Vector3<f64> {
    let mut e = estimate - truth;
    e.z = (e.z + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    e
}

/// Covariance of a frame at temperature `beta_cov`: the softmax spread about the estimate
/// plus the floors (`min_std_xy_m`, `min_std_yaw_rad`) as the matcher adds them.
pub fn frame_covariance(
    frame: &CalibrationFrame,
    beta_cov: f64,
    floors: (f64, f64),
) -> Option<Matrix3<f64>> {
    let m = cell_moments(&frame.cells, beta_cov)?;
    let mut c = m.spread_about(&frame.estimate);
    c[(0, 0)] += floors.0 * floors.0;
    c[(1, 1)] += floors.0 * floors.0;
    c[(2, 2)] += floors.1 * floors.1;
    Some(c)
}

/// Mean squared Mahalanobis distance over `frames` at `beta_cov` (frames whose covariance
/// is singular are skipped).
pub fn mean_d2(frames: &[CalibrationFrame], beta_cov: f64, floors: (f64, f64)) -> Option<f64> {
    let (sum, n) = frames
        .iter()
        .filter_map(|f| {
            let c = frame_covariance(f, beta_cov, floors)?;
            mahalanobis_squared(&pose_error(&f.estimate, &f.truth), &c)
        })
        .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Finds `beta_cov` in `[beta_lo, beta_hi]` with mean squared Mahalanobis distance `target`
/// (3 for calibrated 3-dof errors) by bisection on `log beta` (the distance grows with the
/// temperature as the softmax narrows).
pub fn calibrate_beta_cov(
    frames: &[CalibrationFrame],
    beta_cov_before: f64,
    (beta_lo, beta_hi): (f64, f64),
    floors: (f64, f64),
    target: f64,
) -> Result<CalibrationReport, OdomError> {
    if frames.is_empty() {
        return Err(OdomError::Calibration("no frames with ground truth".into()));
    }
    if !(beta_lo > 0.0 && beta_hi > beta_lo) {
        return Err(OdomError::Calibration(format!(
            "bad search range [{beta_lo}, {beta_hi}]"
        )));
    }
    let f = |b: f64| mean_d2(frames, b, floors);
    let none = || OdomError::Calibration("no frame has a usable covariance".into());
    let before = f(beta_cov_before).ok_or_else(none)?;
    let (mut lo, mut hi) = (beta_lo.ln(), beta_hi.ln());
    let f_lo = f(beta_lo).ok_or_else(none)?;
    let f_hi = f(beta_hi).ok_or_else(none)?;
    let (beta, converged) = if f_lo >= target {
        (beta_lo, false)
    } else if f_hi <= target {
        (beta_hi, false)
    } else {
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            match f(mid.exp()) {
                Some(v) if v < target => lo = mid,
                _ => hi = mid,
            }
            if hi - lo < 1e-4 {
                break;
            }
        }
        ((0.5 * (lo + hi)).exp(), true)
    };
    Ok(CalibrationReport {
        frames: frames.len(),
        beta_cov_before,
        mean_d2_before: before,
        beta_cov_after: beta,
        mean_d2_after: f(beta).ok_or_else(none)?,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1-D Gaussian softmax in x of known spread: calibrating against errors of known size
    /// must find the temperature whose spread matches them.
    #[test]
    fn calibration_recovers_the_temperature_matching_the_errors() {
        // cells: C = -x^2 / 2 over a fine x grid; softmax at beta has variance 1 / beta in x.
        let cells: Vec<Cell> = (-400..=400)
            .flat_map(|i| {
                let x = i as f64 * 0.01;
                [-0.02, 0.0, 0.02].map(|yaw| Cell {
                    ncc: (-(x * x) / 2.0 - 50.0 * yaw * yaw) as f32,
                    pose: Vector3::new(x, 0.0, yaw),
                })
            })
            .collect();
        // errors of sd 0.2 in x; y and yaw errors tiny relative to their spreads
        let frames: Vec<CalibrationFrame> = [0.2, -0.2, 0.2, -0.2]
            .iter()
            .map(|&e| CalibrationFrame {
                estimate: Vector3::zeros(),
                truth: Vector3::new(e, 0.0, 0.0),
                cells: cells.clone(),
            })
            .collect();
        // y has no spread: its floor (0.1) dominates, contributes 0. Target 1 -> var_x = 0.04.
        let r = calibrate_beta_cov(&frames, 1.0, (1.0, 1000.0), (0.1, 0.1), 1.0).unwrap();
        assert!(r.converged);
        assert!((r.mean_d2_after - 1.0).abs() < 1e-3);
        // var_x = 1/beta + 0.01 = 0.04 -> beta ~ 33.3 (the grid and yaw leak a little)
        assert!((r.beta_cov_after - 33.3).abs() < 2.0, "{r:?}");
        assert!(r.mean_d2_before < 1.0);
    }

    #[test]
    fn mahalanobis_of_unit_covariance_is_the_squared_norm() {
        let e = Vector3::new(1.0, 2.0, 2.0);
        assert!((mahalanobis_squared(&e, &Matrix3::identity()).unwrap() - 9.0).abs() < 1e-12);
        assert!(mahalanobis_squared(&e, &Matrix3::zeros()).is_none());
    }
}
