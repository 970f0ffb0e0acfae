//! Pose from weighted correspondences (Under the Radar, Algorithm 2) with an outlier stage.
//!
//! - [`weighted_kabsch`]: weighted centroids, weighted cross-covariance `H`, SVD
//!   `H = U S V^T`, `R = V diag(1, det(V U^T)) U^T` (det correction), `t = q - R p`.
//! - [`robust_fit`]: RANSAC over the weighted matches (2-point samples drawn in proportion to
//!   weight, hypotheses scored by inlier weight), then iteratively reweighted least squares
//!   with a Cauchy kernel; returns the pose, which matches are inliers and quality figures.
//! - [`pose_covariance`]: the Gauss-Newton covariance of (x, y, yaw) from the inlier
//!   residuals.
//!
//! All solve `q = R p + t` for `source` p and `destination` q, i.e. `T_dst_src`.

use nalgebra::{Matrix2, Matrix3, Point2, Rotation2, Translation2, UnitComplex, Vector2, Vector3};
use radar_io::Pose2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::error::{KeypointError, Result};
use crate::matching::SoftMatch;

/// Weighted least-squares rigid transform `T_dst_src` (Kabsch with det correction).
///
/// `weights` scale each match's squared residual; `None` when the weights sum to zero or the
/// points are degenerate (all coincident).
pub fn weighted_kabsch(matches: &[SoftMatch], weights: &[f64]) -> Option<Pose2> {
    let total: f64 = weights.iter().sum();
    if total.is_nan() || total <= 0.0 || matches.len() < 2 {
        return None;
    }
    let mut ps = Vector2::zeros();
    let mut qs = Vector2::zeros();
    for (m, &w) in matches.iter().zip(weights) {
        ps += w * m.source.coords;
        qs += w * m.destination.coords;
    }
    ps /= total;
    qs /= total;
    let mut h = Matrix2::zeros();
    for (m, &w) in matches.iter().zip(weights) {
        h += w * (m.source.coords - ps) * (m.destination.coords - qs).transpose();
    }
    if h.norm() < 1e-12 {
        return None;
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix2::new(1.0, 0.0, 0.0, d) * u.transpose();
    let rot = Rotation2::from_matrix_unchecked(r);
    let t = qs - rot * ps;
    Some(Pose2::from_parts(
        Translation2::from(t),
        UnitComplex::from_rotation_matrix(&rot),
    ))
}

/// Settings of the outlier stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RobustConfig {
    /// RANSAC hypotheses (2-point samples). Default 100.
    pub ransac_iterations: usize,
    /// Residual (metres) under which a match is an inlier. Default 0.5 m.
    pub inlier_threshold_m: f64,
    /// IRLS iterations after RANSAC (Cauchy kernel, scale = half the threshold). Default 5.
    pub irls_iterations: usize,
    /// Seed of the sampler (results are deterministic). Default 7.
    pub seed: u64,
    /// RANSAC stops early once a hypothesis with inlier weight share `e` makes
    /// `(1 - e^2)^k <= 1 - confidence` after `k` samples (the chance that every sample so far
    /// missed an all-inlier pair). Default 0.999; 1.0 always draws `ransac_iterations`.
    pub confidence: f64,
    /// ... but never before this many samples. Default 10.
    pub min_ransac_iterations: usize,
}

impl Default for RobustConfig {
    fn default() -> Self {
        Self {
            ransac_iterations: 100,
            inlier_threshold_m: 0.5,
            irls_iterations: 5,
            seed: 7,
            confidence: 0.999,
            min_ransac_iterations: 10,
        }
    }
}

impl RobustConfig {
    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<()> {
        if !(self.inlier_threshold_m.is_finite() && self.inlier_threshold_m > 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "inlier_threshold_m must be positive, got {}",
                self.inlier_threshold_m
            )));
        }
        if !(self.confidence > 0.0 && self.confidence <= 1.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "confidence must be in (0, 1], got {}",
                self.confidence
            )));
        }
        if self.ransac_iterations == 0 {
            return Err(KeypointError::InvalidConfig(
                "ransac_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// How good a fitted pose is, so callers can reject bad solutions.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FitQuality {
    /// Source keypoints offered for matching (set by [`crate::register`]; equals
    /// `matches` when the fit is used directly).
    pub source_points: usize,
    /// Number of matches offered.
    pub matches: usize,
    /// Matches whose residual is under the inlier threshold.
    pub inliers: usize,
    /// Inlier share of the total match weight, in `[0, 1]`.
    pub inlier_weight: f64,
    /// Weighted RMS residual of the inliers, metres.
    pub residual_m: f64,
}

/// A robustly fitted pose.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustFit {
    /// `T_dst_src`.
    pub pose: Pose2,
    /// Whether each match is an inlier.
    pub inliers: Vec<bool>,
    /// Quality figures.
    pub quality: FitQuality,
}

/// Residual vector `q - T p` of one match.
fn residual(pose: &Pose2, m: &SoftMatch) -> Vector2<f64> {
    m.destination.coords - (pose * m.source).coords
}

/// RANSAC + IRLS fit of `T_dst_src` to weighted matches.
pub fn robust_fit(matches: &[SoftMatch], config: &RobustConfig) -> Result<RobustFit> {
    robust_fit_from(matches, config, None)
}

/// As [`robust_fit`], with `initial` (e.g. the previous pass's estimate) scored as the first
/// hypothesis: when it already explains most of the weight, RANSAC stops after
/// `min_ransac_iterations` samples.
pub fn robust_fit_from(
    matches: &[SoftMatch],
    config: &RobustConfig,
    initial: Option<&Pose2>,
) -> Result<RobustFit> {
    let n = matches.len();
    let weights: Vec<f64> = matches.iter().map(|m| m.weight).collect();
    let total: f64 = weights.iter().sum();
    if n < 3 || total.is_nan() || total <= 0.0 {
        return Err(KeypointError::NoConsensus(format!(
            "{n} matches with total weight {total:.3}: at least 3 weighted matches needed"
        )));
    }
    let thr2 = config.inlier_threshold_m.powi(2);
    let inlier_weight_of = |pose: &Pose2| -> f64 {
        matches
            .iter()
            .zip(&weights)
            .filter(|(m, _)| residual(pose, m).norm_squared() < thr2)
            .map(|(_, &w)| w)
            .sum()
    };
    // RANSAC: samples drawn in proportion to weight.
    let mut cumulative = Vec::with_capacity(n);
    let mut acc = 0.0;
    for &w in &weights {
        acc += w;
        cumulative.push(acc);
    }
    let draw = |rng: &mut Pcg64Mcg| -> usize {
        let x = rng.gen::<f64>() * acc;
        cumulative.partition_point(|&c| c < x).min(n - 1)
    };
    let mut rng = Pcg64Mcg::seed_from_u64(config.seed);
    let mut best: Option<(f64, Pose2)> = initial.map(|p| (inlier_weight_of(p), *p));
    let unit = [1.0, 1.0];
    let miss = (1.0 - config.confidence).max(0.0);
    for k in 0..config.ransac_iterations {
        if config.confidence < 1.0 && k >= config.min_ransac_iterations {
            if let Some((score, _)) = best {
                let e = (score / acc).clamp(0.0, 1.0);
                if (1.0 - e * e).powi(k as i32) <= miss {
                    break;
                }
            }
        }
        let a = draw(&mut rng);
        let b = draw(&mut rng);
        if a == b
            || (matches[a].source - matches[b].source).norm() < 2.0 * config.inlier_threshold_m
        {
            continue;
        }
        let Some(pose) = weighted_kabsch(&[matches[a], matches[b]], &unit) else {
            continue;
        };
        let score = inlier_weight_of(&pose);
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, pose));
        }
    }
    // Fall back to the all-weights solution when sampling found nothing usable.
    let mut pose = match best {
        Some((_, p)) => p,
        None => weighted_kabsch(matches, &weights).ok_or_else(|| {
            KeypointError::NoConsensus("matches are degenerate (all coincident)".into())
        })?,
    };
    // Refit on the inliers, then IRLS with a Cauchy kernel.
    let c2 = (0.5 * config.inlier_threshold_m).powi(2);
    for it in 0..=config.irls_iterations {
        let robust: Vec<f64> = matches
            .iter()
            .zip(&weights)
            .map(|(m, &w)| {
                let r2 = residual(&pose, m).norm_squared();
                if it == 0 {
                    if r2 < thr2 {
                        w
                    } else {
                        0.0
                    }
                } else if r2 < 4.0 * thr2 {
                    w / (1.0 + r2 / c2)
                } else {
                    0.0
                }
            })
            .collect();
        match weighted_kabsch(matches, &robust) {
            Some(p) => pose = p,
            None => break,
        }
    }
    let inliers: Vec<bool> = matches
        .iter()
        .map(|m| residual(&pose, m).norm_squared() < thr2)
        .collect();
    let (mut wi, mut wr2, mut count) = (0.0, 0.0, 0);
    for ((m, &w), &inl) in matches.iter().zip(&weights).zip(&inliers) {
        if inl {
            wi += w;
            wr2 += w * residual(&pose, m).norm_squared();
            count += 1;
        }
    }
    let quality = FitQuality {
        source_points: n,
        matches: n,
        inliers: count,
        inlier_weight: wi / total,
        residual_m: if wi > 0.0 {
            (wr2 / wi).sqrt()
        } else {
            f64::INFINITY
        },
    };
    Ok(RobustFit {
        pose,
        inliers,
        quality,
    })
}

/// Gauss-Newton covariance of (x, y, yaw) of `pose` from its inlier matches.
///
/// Each inlier contributes `w J^T J` with `J` the Jacobian of `T p` with respect to
/// (x, y, yaw); the per-axis residual variance is estimated from the weighted residuals
/// (`n - 3` degrees of freedom), and the result is multiplied by `inflation` (neighbouring
/// soft matches are not independent). `None` when fewer than 4 inliers or singular.
pub fn pose_covariance(
    matches: &[SoftMatch],
    inliers: &[bool],
    pose: &Pose2,
    inflation: f64,
) -> Option<Matrix3<f64>> {
    let theta = pose.rotation.angle();
    let (s, c) = theta.sin_cos();
    let mut info = Matrix3::zeros();
    let (mut sw, mut swr2, mut n) = (0.0, 0.0, 0usize);
    let mean_w = {
        let ws: Vec<f64> = matches
            .iter()
            .zip(inliers)
            .filter(|(_, &i)| i)
            .map(|(m, _)| m.weight)
            .collect();
        ws.iter().sum::<f64>() / ws.len().max(1) as f64
    };
    if mean_w.is_nan() || mean_w <= 0.0 {
        return None;
    }
    for (m, _) in matches.iter().zip(inliers).filter(|(_, &i)| i) {
        let w = m.weight / mean_w;
        let p = m.source;
        let jx = Vector3::new(1.0, 0.0, -s * p.x - c * p.y);
        let jy = Vector3::new(0.0, 1.0, c * p.x - s * p.y);
        info += w * (jx * jx.transpose() + jy * jy.transpose());
        sw += w;
        swr2 += w * residual(pose, m).norm_squared();
        n += 1;
    }
    if n < 4 || sw <= 0.0 {
        return None;
    }
    let sigma2 = (swr2 / (2.0 * n as f64 - 3.0)).max(1e-6);
    let cov = info.try_inverse()? * sigma2 * inflation;
    Some(cov)
}

/// Helper for tests and callers: a match from two points with weight 1.
pub fn unit_match(source: Point2<f64>, destination: Point2<f64>) -> SoftMatch {
    SoftMatch {
        source,
        destination,
        weight: 1.0,
        spread_m: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, yaw: f64) -> Pose2 {
        Pose2::new(Vector2::new(x, y), yaw)
    }

    fn synthetic(truth: &Pose2, n: usize, outliers: usize) -> Vec<SoftMatch> {
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        (0..n)
            .map(|i| {
                let p = Point2::new(rng.gen_range(-40.0..40.0), rng.gen_range(-40.0..40.0));
                let mut q = truth * p;
                if i < outliers {
                    q.x += rng.gen_range(5.0..20.0);
                    q.y -= rng.gen_range(5.0..20.0);
                } else {
                    q.x += rng.gen_range(-0.05..0.05);
                    q.y += rng.gen_range(-0.05..0.05);
                }
                SoftMatch {
                    source: p,
                    destination: q,
                    weight: rng.gen_range(0.2..1.0),
                    spread_m: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn kabsch_recovers_any_rotation_exactly() {
        for yaw in [0.0, 0.3, -1.2, 3.1, -3.1] {
            let truth = pose(4.0, -2.5, yaw);
            let m = synthetic(&truth, 20, 0)
                .into_iter()
                .map(|m| unit_match(m.source, truth * m.source))
                .collect::<Vec<_>>();
            let w = vec![1.0; m.len()];
            let est = weighted_kabsch(&m, &w).unwrap();
            assert!((est.translation.vector - truth.translation.vector).norm() < 1e-9);
            assert!(
                (est.rotation.angle() - truth.rotation.angle()).abs() < 1e-9,
                "yaw {yaw}"
            );
        }
    }

    #[test]
    fn kabsch_never_returns_a_reflection() {
        // Mirror-image correspondences: the best proper rotation, not a reflection.
        let m: Vec<_> = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -2.0)]
            .iter()
            .map(|&(x, y)| unit_match(Point2::new(x, y), Point2::new(x, -y)))
            .collect();
        let est = weighted_kabsch(&m, &[1.0; 4]).unwrap();
        let r = est.rotation.to_rotation_matrix();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn degenerate_inputs_give_none_or_errors() {
        let p = Point2::new(1.0, 1.0);
        assert!(weighted_kabsch(&[unit_match(p, p), unit_match(p, p)], &[1.0, 1.0]).is_none());
        assert!(weighted_kabsch(&[unit_match(p, p)], &[0.0]).is_none());
        assert!(robust_fit(&[], &RobustConfig::default()).is_err());
    }

    #[test]
    fn ransac_rejects_forty_percent_outliers() {
        let truth = pose(2.0, 0.3, -0.2);
        let m = synthetic(&truth, 200, 80);
        let fit = robust_fit(&m, &RobustConfig::default()).unwrap();
        assert!((fit.pose.translation.vector - truth.translation.vector).norm() < 0.02);
        assert!((fit.pose.rotation.angle() - truth.rotation.angle()).abs() < 1e-3);
        assert_eq!(fit.inliers.iter().filter(|&&i| i).count(), 120);
        assert!(fit.quality.inlier_weight > 0.4 && fit.quality.inlier_weight < 0.8);
        assert!(fit.quality.residual_m < 0.06);
        // Plain least squares on the same data is far off: the outlier stage matters.
        let w: Vec<f64> = m.iter().map(|m| m.weight).collect();
        let naive = weighted_kabsch(&m, &w).unwrap();
        assert!((naive.translation.vector - truth.translation.vector).norm() > 1.0);
    }

    #[test]
    fn covariance_shrinks_with_more_points_and_matches_the_noise() {
        let truth = pose(1.0, 0.0, 0.05);
        let cov_of = |n| {
            let m = synthetic(&truth, n, 0);
            let fit = robust_fit(&m, &RobustConfig::default()).unwrap();
            pose_covariance(&m, &fit.inliers, &fit.pose, 1.0).unwrap()
        };
        let small = cov_of(50);
        let large = cov_of(800);
        assert!(large[(0, 0)] < small[(0, 0)] / 5.0);
        // Uniform noise +-5 cm per axis: sigma = 0.1 / sqrt(12) = 2.9 cm; x std ~ sigma / sqrt(n).
        let expected = 0.0289 / (800f64).sqrt();
        let got = large[(0, 0)].sqrt();
        assert!(
            got > 0.5 * expected && got < 2.0 * expected,
            "{got} vs {expected}"
        );
    }
}
