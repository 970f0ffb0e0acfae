//! Covariance calibration: the softmax temperature `beta_cov` for which the mean squared
//! Mahalanobis distance of per-frame errors against ground truth is 3 (its expectation for a
//! calibrated 3-dof Gaussian). The pose keeps its own temperature `beta`.
//!
//! Each frame's `d^2` is tabulated on a [`BetaGrid`] as soon as its volume exists, so a
//! calibration over a whole drive holds a few hundred numbers per frame, not its cells; the
//! mean over frames is then interpolated between grid points (log-log, where `d^2` is close
//! to a power of `beta`).

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::error::OdomError;
use crate::volume::{cell_moments, Cell, CorrelationVolume};

/// Log-spaced covariance temperatures at which each frame's `d^2` is tabulated.
#[derive(Debug, Clone, PartialEq)]
pub struct BetaGrid {
    ln_betas: Vec<f64>,
}

impl BetaGrid {
    /// Default grid points per factor of 10 in `beta`: adjacent temperatures 4.7 % apart,
    /// close enough that log-log interpolation moves the calibrated `beta_cov` by under
    /// 0.05 % (checked against bisection on the cells themselves, 400 simulated frames).
    pub const POINTS_PER_DECADE: usize = 50;

    /// `points_per_decade` points per factor of 10 from `lo` to `hi` (both included).
    pub fn log_spaced(lo: f64, hi: f64, points_per_decade: usize) -> Result<Self, OdomError> {
        if !(lo > 0.0 && hi > lo && hi.is_finite() && points_per_decade > 0) {
            return Err(OdomError::Calibration(format!(
                "bad search range [{lo}, {hi}] or {points_per_decade} points per decade"
            )));
        }
        let (a, b) = (lo.ln(), hi.ln());
        let steps = (((b - a) / std::f64::consts::LN_10) * points_per_decade as f64).ceil();
        let steps = steps.max(1.0) as usize;
        let ln_betas = (0..=steps)
            .map(|i| a + (b - a) * i as f64 / steps as f64)
            .collect();
        Ok(Self { ln_betas })
    }

    /// The lowest temperature (the broadest softmax): volumes must keep every cell that can
    /// matter at this one.
    pub fn lowest(&self) -> f64 {
        self.ln_betas[0].exp()
    }

    /// The highest temperature.
    pub fn highest(&self) -> f64 {
        self.ln_betas[self.ln_betas.len() - 1].exp()
    }

    /// `values` (one per grid point, positive) at `beta`, interpolated log-log; `None`
    /// outside the grid or when a neighbouring value is not positive.
    fn interpolate(&self, values: &[f64], beta: f64) -> Option<f64> {
        let l = beta.ln();
        let (first, last) = (self.ln_betas[0], self.ln_betas[self.ln_betas.len() - 1]);
        if !(l >= first - 1e-12 && l <= last + 1e-12) {
            return None;
        }
        let j = self
            .ln_betas
            .partition_point(|&g| g <= l)
            .clamp(1, values.len() - 1);
        let (l0, l1) = (self.ln_betas[j - 1], self.ln_betas[j]);
        let (v0, v1) = (values[j - 1], values[j]);
        if !(v0 > 0.0 && v1 > 0.0) {
            return None;
        }
        let t = ((l - l0) / (l1 - l0)).clamp(0.0, 1.0);
        Some((v0.ln() + t * (v1.ln() - v0.ln())).exp())
    }
}

/// Cells below `exp(-GATE)` of the peak's weight are left out of a frame's moments: their
/// sum is under 1e-12 of the total even for 50,000 of them.
const GATE: f64 = 40.0;

/// One frame's material for calibration: its squared Mahalanobis distance at every
/// temperature of a [`BetaGrid`] (`NaN` where its covariance is singular).
#[derive(Debug, Clone)]
pub struct CalibrationFrame {
    d2: Vec<f64>,
}

impl CalibrationFrame {
    /// A frame from the matcher's last volume: the cells of weight above `exp(-tail)` of the
    /// peak at the grid's lowest temperature (at most `max_cells`, the strongest kept) give
    /// the covariance at each grid temperature, plus the floors `(min_std_xy_m,
    /// min_std_yaw_rad)` as the matcher adds them; `estimate` and `truth` are the `(x, y,
    /// yaw)` of the same relative pose, metres and radians.
    pub fn from_volume(
        volume: &CorrelationVolume,
        estimate: Vector3<f64>,
        truth: Vector3<f64>,
        grid: &BetaGrid,
        floors: (f64, f64),
        tail: f64,
        max_cells: usize,
    ) -> Self {
        let cells = volume.significant_cells(grid.lowest(), tail, max_cells);
        Self::from_cells(&cells, estimate, truth, grid, floors)
    }

    /// A frame from explicit cells (see [`CalibrationFrame::from_volume`]).
    pub fn from_cells(
        cells: &[Cell],
        estimate: Vector3<f64>,
        truth: Vector3<f64>,
        grid: &BetaGrid,
        floors: (f64, f64),
    ) -> Self {
        let error = pose_error(&estimate, &truth);
        // strongest first: at temperature beta only the cells within GATE / beta of the peak
        // carry weight, a short prefix at the high temperatures
        let mut sorted = cells.to_vec();
        sorted.sort_unstable_by(|a, b| b.ncc.total_cmp(&a.ncc));
        let peak = sorted.first().map_or(0.0, |c| c.ncc as f64);
        let d2 = grid
            .ln_betas
            .par_iter()
            .map(|l| {
                let beta = l.exp();
                let n = sorted.partition_point(|c| beta * (c.ncc as f64 - peak) >= -GATE);
                frame_covariance(&sorted[..n], &estimate, beta, floors)
                    .and_then(|c| mahalanobis_squared(&error, &c))
                    .unwrap_or(f64::NAN)
            })
            .collect();
        Self { d2 }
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

/// Covariance at temperature `beta_cov` of a frame's cells: the softmax spread about the
/// estimate plus the floors (`min_std_xy_m`, `min_std_yaw_rad`) as the matcher adds them.
pub fn frame_covariance(
    cells: &[Cell],
    estimate: &Vector3<f64>,
    beta_cov: f64,
    floors: (f64, f64),
) -> Option<Matrix3<f64>> {
    let m = cell_moments(cells, beta_cov)?;
    let mut c = m.spread_about(estimate);
    c[(0, 0)] += floors.0 * floors.0;
    c[(1, 1)] += floors.0 * floors.0;
    c[(2, 2)] += floors.1 * floors.1;
    Some(c)
}

/// Mean squared Mahalanobis distance over `frames` at each grid temperature (frames whose
/// covariance is singular there are skipped; `NaN` where none is usable).
fn mean_d2_table(frames: &[CalibrationFrame], points: usize) -> Vec<f64> {
    (0..points)
        .map(|j| {
            let (sum, n) = frames
                .iter()
                .map(|f| f.d2[j])
                .filter(|d| d.is_finite())
                .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
            if n > 0 {
                sum / n as f64
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// Finds `beta_cov` on the grid's range with mean squared Mahalanobis distance `target` (3
/// for calibrated 3-dof errors). The distance grows with the temperature as the softmax
/// narrows; the first grid interval that brackets the target is interpolated log-log.
pub fn calibrate_beta_cov(
    frames: &[CalibrationFrame],
    grid: &BetaGrid,
    beta_cov_before: f64,
    target: f64,
) -> Result<CalibrationReport, OdomError> {
    if frames.is_empty() {
        return Err(OdomError::Calibration("no frames with ground truth".into()));
    }
    let points = grid.ln_betas.len();
    if let Some(f) = frames.iter().find(|f| f.d2.len() != points) {
        return Err(OdomError::Calibration(format!(
            "a frame tabulated on {} temperatures, the grid has {points}",
            f.d2.len()
        )));
    }
    if !(target > 0.0 && target.is_finite()) {
        return Err(OdomError::Calibration(format!("bad target d^2 {target}")));
    }
    let mean = mean_d2_table(frames, points);
    let none = || OdomError::Calibration("no frame has a usable covariance".into());
    let before = grid.interpolate(&mean, beta_cov_before).ok_or_else(|| {
        OdomError::Calibration(format!(
            "beta_cov {beta_cov_before} is outside the grid [{}, {}] or has no usable covariance",
            grid.lowest(),
            grid.highest()
        ))
    })?;
    let usable: Vec<usize> = (0..points).filter(|&j| mean[j] > 0.0).collect();
    let (&first, &last) = usable.first().zip(usable.last()).ok_or_else(none)?;
    let beta_at = |j: usize| grid.ln_betas[j].exp();
    let (beta, converged) = if mean[first] >= target {
        (beta_at(first), false)
    } else if mean[last] <= target {
        (beta_at(last), false)
    } else {
        let j = usable
            .windows(2)
            .find(|w| mean[w[0]] < target && mean[w[1]] >= target)
            .map(|w| (w[0], w[1]))
            .ok_or_else(none)?;
        let (l0, l1) = (grid.ln_betas[j.0], grid.ln_betas[j.1]);
        let (v0, v1) = (mean[j.0].ln(), mean[j.1].ln());
        let t = (target.ln() - v0) / (v1 - v0);
        ((l0 + t * (l1 - l0)).exp(), true)
    };
    Ok(CalibrationReport {
        frames: frames.len(),
        beta_cov_before,
        mean_d2_before: before,
        beta_cov_after: beta,
        mean_d2_after: grid.interpolate(&mean, beta).ok_or_else(none)?,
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
        let grid = BetaGrid::log_spaced(1.0, 1000.0, BetaGrid::POINTS_PER_DECADE).unwrap();
        let frames: Vec<CalibrationFrame> = [0.2, -0.2, 0.2, -0.2]
            .iter()
            .map(|&e| {
                let truth = Vector3::new(e, 0.0, 0.0);
                CalibrationFrame::from_cells(&cells, Vector3::zeros(), truth, &grid, (0.1, 0.1))
            })
            .collect();
        // y has no spread: its floor (0.1) dominates, contributes 0. Target 1 -> var_x = 0.04.
        let r = calibrate_beta_cov(&frames, &grid, 1.0, 1.0).unwrap();
        assert!(r.converged);
        assert!((r.mean_d2_after - 1.0).abs() < 1e-3);
        // var_x = 1/beta + 0.01 = 0.04 -> beta ~ 33.3 (the grid and yaw leak a little)
        assert!((r.beta_cov_after - 33.3).abs() < 2.0, "{r:?}");
        assert!(r.mean_d2_before < 1.0);
        // the interpolated table agrees with d^2 computed directly at the answer
        let c = frame_covariance(&cells, &Vector3::zeros(), r.beta_cov_after, (0.1, 0.1));
        let direct = mahalanobis_squared(&Vector3::new(0.2, 0.0, 0.0), &c.unwrap()).unwrap();
        assert!((direct - 1.0).abs() < 1e-3, "direct d^2 {direct}");
        // a target beyond the range is reported as not reached, at the nearest bound
        let r = calibrate_beta_cov(&frames, &grid, 1.0, 1e6).unwrap();
        assert!(
            !r.converged && (r.beta_cov_after - 1000.0).abs() < 1e-6,
            "{r:?}"
        );
    }

    #[test]
    fn mahalanobis_of_unit_covariance_is_the_squared_norm() {
        let e = Vector3::new(1.0, 2.0, 2.0);
        assert!((mahalanobis_squared(&e, &Matrix3::identity()).unwrap() - 9.0).abs() < 1e-12);
        assert!(mahalanobis_squared(&e, &Matrix3::zeros()).is_none());
    }
}
