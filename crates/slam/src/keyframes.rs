//! Keyframe selection by distance and rotation travelled.

use nalgebra::Matrix3;
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::uncertainty::compose_with_covariance;

/// When a scan becomes a keyframe (a pose-graph node and a loop-closure query).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeyframeConfig {
    /// A new keyframe once the path since the last one is at least this long, metres.
    /// Default 2.0.
    pub min_distance_m: f64,
    /// ... or once the absolute yaw change since the last one is at least this, degrees.
    /// Default 10.0.
    pub min_rotation_deg: f64,
    /// ... or once this many scans have passed since the last one (bounds the odometry edge
    /// length when standing still; 0 disables). Default 40 (10 s at 4 Hz).
    pub max_scans_between: usize,
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        KeyframeConfig {
            min_distance_m: 2.0,
            min_rotation_deg: 10.0,
            max_scans_between: 40,
        }
    }
}

impl KeyframeConfig {
    /// Checks the values, naming the offending key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.min_distance_m.is_finite() && self.min_distance_m >= 0.0) {
            return Err(format!(
                "keyframes.min_distance_m must be >= 0, got {}",
                self.min_distance_m
            ));
        }
        if !(self.min_rotation_deg.is_finite() && self.min_rotation_deg >= 0.0) {
            return Err(format!(
                "keyframes.min_rotation_deg must be >= 0, got {}",
                self.min_rotation_deg
            ));
        }
        Ok(())
    }
}

/// The motion accumulated since the last keyframe.
#[derive(Debug, Clone)]
pub(crate) struct KeyframeSelector {
    config: KeyframeConfig,
    /// `T_{kf, current}`.
    since_keyframe: Pose2,
    /// Covariance of `since_keyframe`'s (x, y, yaw).
    covariance: Matrix3<f64>,
    path_m: f64,
    scans: usize,
}

/// The odometry edge from the previous keyframe to a new one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct KeyframeEdge {
    /// `T_{previous keyframe, new keyframe}`.
    pub measurement: Pose2,
    /// Covariance of the measurement's (x, y, yaw).
    pub covariance: Matrix3<f64>,
}

impl KeyframeSelector {
    pub(crate) fn new(config: KeyframeConfig) -> Self {
        KeyframeSelector {
            config,
            since_keyframe: Pose2::identity(),
            covariance: Matrix3::zeros(),
            path_m: 0.0,
            scans: 0,
        }
    }

    /// Adds the next relative pose `T_{k-1,k}`; returns the edge when scan k is a keyframe.
    /// An unusable scan (`usable` false: blank, saturated, frozen...) only accumulates: it is
    /// never a keyframe, the next usable scan is. A usable scan whose step is `lost` (the
    /// odometry lost track: a kidnap) is always a keyframe, so that a loop closure can place
    /// it and the scans after it.
    pub(crate) fn push(
        &mut self,
        relative: &Pose2,
        covariance: &Matrix3<f64>,
        usable: bool,
        lost: bool,
    ) -> Option<KeyframeEdge> {
        let (pose, cov) =
            compose_with_covariance(&self.since_keyframe, &self.covariance, relative, covariance);
        self.since_keyframe = pose;
        self.covariance = cov;
        self.path_m += relative.translation.vector.norm();
        self.scans += 1;
        let rotation_deg = pose.rotation.angle().abs().to_degrees();
        let due = self.path_m >= self.config.min_distance_m
            || rotation_deg >= self.config.min_rotation_deg
            || (self.config.max_scans_between > 0 && self.scans >= self.config.max_scans_between)
            || lost;
        if !due || !usable {
            return None;
        }
        let edge = KeyframeEdge {
            measurement: self.since_keyframe,
            covariance: self.covariance,
        };
        self.since_keyframe = Pose2::identity();
        self.covariance = Matrix3::zeros();
        self.path_m = 0.0;
        self.scans = 0;
        Some(edge)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_io::pose_from_xyyaw;

    #[test]
    fn keyframe_every_two_metres() {
        let mut s = KeyframeSelector::new(KeyframeConfig::default());
        let step = pose_from_xyyaw(0.5, 0.0, 0.0);
        let cov = Matrix3::from_diagonal_element(1e-4);
        let kfs: Vec<usize> = (1..=12)
            .filter(|_| s.push(&step, &cov, true, false).is_some())
            .collect();
        assert_eq!(kfs.len(), 3);
        let mut s = KeyframeSelector::new(KeyframeConfig::default());
        for _ in 0..3 {
            assert!(s.push(&step, &cov, true, false).is_none());
        }
        let e = s.push(&step, &cov, true, false).unwrap();
        assert!((e.measurement.translation.vector.x - 2.0).abs() < 1e-12);
        assert!((e.covariance[(0, 0)] - 4e-4).abs() < 1e-12);
    }

    #[test]
    fn rotation_in_place_and_standing_still_make_keyframes() {
        let mut s = KeyframeSelector::new(KeyframeConfig::default());
        let turn = pose_from_xyyaw(0.0, 0.0, 6f64.to_radians());
        assert!(s.push(&turn, &Matrix3::zeros(), true, false).is_none());
        assert!(s.push(&turn, &Matrix3::zeros(), true, false).is_some());
        let mut s = KeyframeSelector::new(KeyframeConfig::default());
        let still = Pose2::identity();
        let n = (0..80)
            .filter(|_| s.push(&still, &Matrix3::zeros(), true, false).is_some())
            .count();
        assert_eq!(n, 2);
    }

    #[test]
    fn bad_values_are_named() {
        let c = KeyframeConfig {
            min_distance_m: -1.0,
            ..Default::default()
        };
        assert!(c
            .validate()
            .unwrap_err()
            .contains("keyframes.min_distance_m"));
    }
}
