//! Coarse-to-fine registration of two frames: soft matching around a prior (Algorithm 1),
//! robust weighted SVD (Algorithm 2 + RANSAC/IRLS), repeated with shrinking search radii.

use nalgebra::{Matrix3, Point2};
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::{KeypointError, Result};
use crate::frame::Frame;
use crate::matching::{soft_matches, SearchRegion, SoftMatch};
use crate::motion::{velocity_of, ScanTiming, Sweep};
use crate::pose::{pose_covariance, robust_fit_from, FitQuality, RobustConfig};

/// One pass's fit and whether it moved the estimate by less than the tolerance.
struct RobustFit {
    fit: crate::pose::RobustFit,
    converged: bool,
}

/// Settings of [`register`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RegistrationConfig {
    /// Softmax temperature on cosine similarity. Default 0.01.
    pub temperature: f32,
    /// Search radius (metres) around the current estimate for each pass, coarse to fine.
    /// Default [4.0, 2.0, 1.0, 0.75, 0.75].
    pub search_radii_m: Vec<f64>,
    /// Outlier stage settings.
    pub robust: RobustConfig,
    /// A solution needs at least this many inliers. Default 30.
    pub min_inliers: usize,
    /// ... and at least this share of the match weight in inliers. Default 0.25.
    pub min_inlier_weight: f64,
    /// ... and an inlier RMS residual at most this (metres). Default 0.5.
    pub max_residual_m: f64,
    /// ... and at least this share of the source keypoints as inliers. Default 0.2.
    pub min_inlier_fraction: f64,
    /// Passes repeating the previous radius are skipped once a pass moved the estimate by
    /// less than this (metres). Default 0.0005.
    pub convergence_m: f64,
    /// ... and by less than this yaw (radians). Default 1e-5 (0.0006 deg).
    pub convergence_rad: f64,
    /// Factor on the least-squares covariance (soft matches are correlated). Default 20.0:
    /// at 4.0 the real Oxford tiny pairs gave a mean Mahalanobis d^2 of 14.4 against gt
    /// (3 when calibrated).
    pub covariance_inflation: f64,
}

impl Default for RegistrationConfig {
    fn default() -> Self {
        Self {
            temperature: 0.01,
            search_radii_m: vec![4.0, 2.0, 1.0, 0.75, 0.75],
            robust: RobustConfig::default(),
            min_inliers: 30,
            min_inlier_weight: 0.25,
            max_residual_m: 0.5,
            min_inlier_fraction: 0.2,
            covariance_inflation: 20.0,
            convergence_m: 0.0005,
            convergence_rad: 1e-5,
        }
    }
}

impl RegistrationConfig {
    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<()> {
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "temperature must be positive, got {}",
                self.temperature
            )));
        }
        if self.search_radii_m.is_empty()
            || self
                .search_radii_m
                .iter()
                .any(|r| !(r.is_finite() && *r > 0.0))
        {
            return Err(KeypointError::InvalidConfig(format!(
                "search_radii_m must be a non-empty list of positive radii, got {:?}",
                self.search_radii_m
            )));
        }
        if !(self.convergence_m >= 0.0 && self.convergence_rad >= 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "convergence_m and convergence_rad must be non-negative, got {} and {}",
                self.convergence_m, self.convergence_rad
            )));
        }
        if !(self.covariance_inflation.is_finite() && self.covariance_inflation > 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "covariance_inflation must be positive, got {}",
                self.covariance_inflation
            )));
        }
        self.robust.validate()
    }

    /// Whether a fit passes the quality checks (inlier count, weight share, residual,
    /// inlier share of the source keypoints).
    pub fn accepts(&self, q: &FitQuality) -> bool {
        q.inliers >= self.min_inliers
            && q.inliers as f64 >= self.min_inlier_fraction * q.source_points as f64
            && q.inlier_weight >= self.min_inlier_weight
            && q.residual_m <= self.max_residual_m
    }
}

/// A registration result: `T_dst_src` with covariance and quality figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// `T_dst_src`: pose of the source frame in the destination frame, metres/radians.
    pub pose: Pose2,
    /// Covariance of (x, y, yaw) of `pose`, metres and radians.
    pub covariance: Matrix3<f64>,
    /// Quality of the last pass.
    pub quality: FitQuality,
    /// Whether the quality passes [`RegistrationConfig::accepts`].
    pub accepted: bool,
}

/// Registers `source` into `destination` starting from `prior` (`T_dst_src`).
///
/// Returns the best fit even when it fails the quality checks (see `accepted`); errors only
/// when no fit is possible at all (too few matches).
pub fn register(
    source: &Frame,
    destination: &Frame,
    prior: &Pose2,
    config: &RegistrationConfig,
) -> Result<Registration> {
    register_with_timing(source, destination, prior, config, None)
}

/// How the two scans of a registration were swept, for motion compensation.
#[derive(Debug, Clone, Copy)]
pub enum SweepMotion<'a> {
    /// Consecutive scans (odometry): both swept at the constant twist the current estimate
    /// implies over the time between their mid-times.
    Consecutive {
        /// Row timing of the source scan.
        source: &'a ScanTiming,
        /// Row timing of the destination scan.
        destination: &'a ScanTiming,
    },
    /// Each scan swept at its own known twist (a loop closure or a map keyframe, at any
    /// relative rotation and time apart).
    Known {
        /// Sweep of the source scan.
        source: &'a Sweep,
        /// Sweep of the destination scan.
        destination: &'a Sweep,
    },
}

impl SweepMotion<'_> {
    /// `m` with both points moved into their scan's mid-time frame, given the current
    /// estimate `pose` (`T_dst_src`).
    fn compensate(&self, m: SoftMatch, pose: &Pose2) -> SoftMatch {
        match *self {
            SweepMotion::Consecutive {
                source,
                destination,
            } => {
                let v = velocity_of(pose, (source.mid - destination.mid) as f64 * 1e-6);
                SoftMatch {
                    source: source.compensate(&m.source, &v),
                    destination: destination.compensate(&m.destination, &v),
                    ..m
                }
            }
            SweepMotion::Known {
                source,
                destination,
            } => SoftMatch {
                source: source.compensate(&m.source),
                destination: destination.compensate(&m.destination),
                ..m
            },
        }
    }
}

/// As [`register`], with motion compensation when `motion` says how the scans were swept:
/// matched points are moved into their scan's mid-time frame before each fit, so the result
/// is the mid-time to mid-time pose the ground truth uses.
pub fn register_with_timing(
    source: &Frame,
    destination: &Frame,
    prior: &Pose2,
    config: &RegistrationConfig,
    motion: Option<SweepMotion<'_>>,
) -> Result<Registration> {
    if source.dim() != destination.dim() {
        return Err(KeypointError::InvalidInput(format!(
            "descriptor lengths differ: source {}, destination {}",
            source.dim(),
            destination.dim()
        )));
    }
    let mut pose = *prior;
    let mut last: Option<(Vec<SoftMatch>, RobustFit)> = None;
    let mut previous_radius = f64::NAN;
    for &radius_m in &config.search_radii_m {
        // Repeated passes at one radius only let the soft matches converge: stop once a
        // pass moved the estimate by less than the convergence tolerance.
        if radius_m == previous_radius {
            if let Some((_, fit)) = &last {
                if fit.converged {
                    break;
                }
            }
        }
        previous_radius = radius_m;
        // Known sweeps can move a point by up to half a sweep's travel relative to the other
        // scan (a revisit the other way): search where each point lands once both are
        // compensated, not where the raw point would.
        let centres: Vec<Point2<f64>>;
        let region = match &motion {
            Some(SweepMotion::Known {
                source: s,
                destination: d,
            }) => {
                centres = source
                    .keypoints()
                    .points
                    .iter()
                    .map(|p| d.distort(&(pose * s.compensate(p))))
                    .collect();
                SearchRegion::Predicted {
                    centres: &centres,
                    radius_m,
                }
            }
            _ => SearchRegion::Around {
                prior: pose,
                radius_m,
            },
        };
        let matches = soft_matches(source.keypoints(), destination, region, config.temperature);
        let matches = match &motion {
            Some(motion) => matches
                .into_iter()
                .map(|m| motion.compensate(m, &pose))
                .collect(),
            None => matches,
        };
        let fit = robust_fit_from(&matches, &config.robust, Some(&pose))?;
        let step = pose.inverse() * fit.pose;
        let converged = step.translation.vector.norm() < config.convergence_m
            && step.rotation.angle().abs() < config.convergence_rad;
        pose = fit.pose;
        let mut fit = RobustFit { converged, fit };
        fit.fit.quality.source_points = source.keypoints().len();
        last = Some((matches, fit));
    }
    let (matches, RobustFit { fit, .. }) = last.expect("at least one pass");
    let floor = Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-4, 1e-4, 1e-6));
    let covariance = pose_covariance(&matches, &fit.inliers, &pose, config.covariance_inflation)
        .map(|c| c + floor)
        .unwrap_or_else(|| Matrix3::from_diagonal(&nalgebra::Vector3::new(1e2, 1e2, 1.0)));
    Ok(Registration {
        pose,
        covariance,
        quality: fit.quality,
        accepted: config.accepts(&fit.quality),
    })
}
