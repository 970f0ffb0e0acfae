//! The vehicle's reach: where scan k can be, given the constant-velocity prediction and how
//! hard a road vehicle can accelerate, and the match held to it.
//!
//! Why: a vehicle driving with us (a car ahead in a queue, a bus alongside) correlates with
//! itself at zero relative motion, and in heavy traffic its peak can outweigh the static
//! world's (the world's correlation falls to 0.3 against 0.5-0.7 for the traffic's on a
//! simulated 20-vehicle loop). The soft-argmax then reads 0-0.4 m for a 2.25 m step, for a
//! few frames in a row, each of them as confident as a good match (0.15-0.25 m standard
//! deviation); the keyframe gate only swaps in the consecutive match, which has the same
//! second peak. Scoring modes with a Gaussian prior cannot fix it at the matcher's
//! temperature (a 0.3 correlation gap is worth 120 in the log score, a 2 m offset at 0.5 m
//! about 8). But such a step is physically impossible: 2 m less than the last step in a
//! quarter of a second is 32 m/s^2, three times an emergency stop. So a match whose pose is
//! farther from the prediction than the vehicle can reach is re-read from the same volume,
//! over the cells within reach only ([`crate::DenseMatcher::estimate_within`]); the frame
//! is flagged `held_to_reach` (doubtful). A match within reach, i.e. every frame of a drive
//! without such traffic, is untouched.
//!
//! Reach: the constant-velocity step is wrong by at most `a dt^2` when the vehicle
//! accelerates at `a` over the step's `dt` (8 m/s^2, a full stop on dry tarmac: 0.5 m at
//! 4 Hz), plus [`ReachConfig::margin_m`] for the error of the last step the prediction
//! comes from.

use nalgebra::{Matrix3, Vector3};
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::{require_non_negative, require_positive, OdomError};
use crate::volume::VolumeWindow;

/// Settings of the reach window (TOML section `[reach]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReachConfig {
    /// Hold matches to the vehicle's reach (default true). Only a prediction from a match
    /// is held to: not after a lost track, a wide-search recovery or a clock jump (whose
    /// prediction is a guess: standing still, or the velocity before a pivot), and a held
    /// step that is the prediction (nothing peaks within reach) still gets the wide search,
    /// whose any-rotation answer replaces it when it is stronger and beyond the local yaw
    /// search (an abrupt pivot; `crates/cli/tests/faults_cli.rs`).
    pub enabled: bool,
    /// The largest acceleration of the vehicle along or across its path, m/s^2 (default
    /// 8: braking hard on dry tarmac).
    pub max_accel_mps2: f64,
    /// Added to the reach for the error of the prediction's own step, metres (default
    /// 0.25; a normal match's standard deviation is 0.02-0.2 m).
    pub margin_m: f64,
    /// The largest yaw acceleration of the vehicle, deg/s^2 (default 80; a car entering a
    /// simulated junction turn reaches 46, i.e. its yaw step changes by 2.9 deg within a
    /// scan); the reach in yaw is this times `dt^2` plus 1 deg.
    pub max_yaw_accel_dps2: f64,
    /// At most this many scans in a row are the prediction (no peak within reach); the
    /// next is the match as it is (default 8, 2 s at 4 Hz; the longest run on fifteen
    /// simulated drives at 10-20 vehicles was 6, and a limit of 2 cost 1.04 -> 2.51 % on
    /// one of them). A prediction does not feed the next one, so without a limit a wrong
    /// velocity would be repeated for as long as the scans say otherwise.
    pub max_predicted_scans: u32,
    /// The held estimate is the soft-argmax over the cells within this of the strongest
    /// peak within reach, which none of them exceeds, metres (default 0.75: about twice a
    /// static peak's width at the default smoothing).
    pub mode_radius_m: f64,
    /// A match within reach that is less certain than the prediction (a standard deviation
    /// above `prediction_std_m` in x or y, or above `prediction_std_deg` in yaw) is fused
    /// with the prediction, taken as a measurement with these standard deviations (metres,
    /// default 0.3, about the reach over 2.5; 0 turns the fusion off). Such a match is
    /// smeared between the static world and a vehicle moving with us, which the reach does
    /// not catch when the pull is partial (0.25 m and 3.4 deg read for 1.15 m and 6.0 deg
    /// in a junction turn with a queue, 2.4 deg standard deviation: simulated loop 7575 at
    /// 20 vehicles); a confident match is never touched. README "Traffic robustness".
    pub prediction_std_m: f64,
    /// See [`Self::prediction_std_m`], degrees (default 1.5, the yaw reach over 4).
    pub prediction_std_deg: f64,
}

impl Default for ReachConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_accel_mps2: 8.0,
            margin_m: 0.25,
            max_yaw_accel_dps2: 80.0,
            max_predicted_scans: 8,
            mode_radius_m: 0.75,
            prediction_std_m: 0.3,
            prediction_std_deg: 1.5,
        }
    }
}

impl ReachConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        require_positive(&[
            (self.max_accel_mps2, "reach.max_accel_mps2"),
            (self.margin_m, "reach.margin_m"),
            (self.max_yaw_accel_dps2, "reach.max_yaw_accel_dps2"),
            (self.mode_radius_m, "reach.mode_radius_m"),
        ])?;
        require_non_negative(&[
            (self.prediction_std_m, "reach.prediction_std_m"),
            (self.prediction_std_deg, "reach.prediction_std_deg"),
        ])?;
        Ok(())
    }

    /// The match `pose` with `covariance` (x, y, yaw in the match's frame), fused with the
    /// prediction `predicted` when the match is less certain than it
    /// ([`Self::prediction_std_m`]); `None` when it is not, or the fusion is off.
    pub fn fuse_uncertain(
        &self,
        pose: &Pose2,
        covariance: &Matrix3<f64>,
        predicted: &Pose2,
    ) -> Option<(Pose2, Matrix3<f64>)> {
        let (sm, sd) = (self.prediction_std_m, self.prediction_std_deg.to_radians());
        if !self.enabled || sm <= 0.0 || sd <= 0.0 {
            return None;
        }
        let c = covariance;
        if !(c[(0, 0)] > sm * sm || c[(1, 1)] > sm * sm || c[(2, 2)] > sd * sd) {
            return None;
        }
        // isotropic in x and y, so the same in any frame
        let q_inv = Matrix3::from_diagonal(&Vector3::new(
            1.0 / (sm * sm),
            1.0 / (sm * sm),
            1.0 / (sd * sd),
        ));
        let c_inv = c.try_inverse()?;
        let fused = (c_inv + q_inv).try_inverse()?;
        let p = Vector3::new(
            predicted.translation.x,
            predicted.translation.y,
            predicted.rotation.angle(),
        );
        // the match's yaw next to the prediction's (no wrap between them)
        let dyaw = (pose.rotation.angle() - p.z + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let z = Vector3::new(pose.translation.x, pose.translation.y, p.z + dyaw);
        let f = fused * (c_inv * z + q_inv * p);
        Some((
            Pose2::new(nalgebra::Vector2::new(f.x, f.y), f.z),
            0.5 * (fused + fused.transpose()),
        ))
    }

    /// The poses scan k can have in the match's frame when `predicted` is its prediction
    /// there and `dt_s` the predicted step's time span, seconds; `None` when off.
    pub fn window(&self, predicted: &Pose2, dt_s: f64) -> Option<VolumeWindow> {
        self.enabled.then(|| VolumeWindow {
            centre: Vector3::new(
                predicted.translation.x,
                predicted.translation.y,
                predicted.rotation.angle(),
            ),
            radius_m: self.max_accel_mps2 * dt_s * dt_s + self.margin_m,
            radius_rad: (self.max_yaw_accel_dps2 * dt_s * dt_s + 1.0).to_radians(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mode::tests::two_peaks;
    use nalgebra::Vector2;

    /// A volume with the static world's peak at (6, 0.5) m and a car's stronger one at
    /// (0, 3) m: within the reach of a prediction near the world's peak, the estimate is
    /// the world's; a reach that holds only the car's flank has no peak of its own.
    #[test]
    fn within_reach_the_world_peak_wins_over_a_stronger_car_and_a_flank_is_no_peak() {
        let v = two_peaks(0.30, 0.55);
        let beta = 400.0;
        let all = v.softmax_moments(beta, None).unwrap();
        assert!(
            all.mean.x < 1.0,
            "whole volume: the car's peak {:?}",
            all.mean
        );
        let c = ReachConfig {
            enabled: true,
            ..ReachConfig::default()
        };
        let reach = c
            .window(&Pose2::new(Vector2::new(6.3, 0.2), 0.0), 0.25)
            .unwrap();
        let peak = v
            .peak_within(&reach, c.mode_radius_m)
            .expect("the world's peak");
        assert!(
            (peak.x - 6.0).abs() < 0.3 && (peak.y - 0.5).abs() < 0.3,
            "{peak:?}"
        );
        let about = VolumeWindow {
            centre: peak,
            radius_m: c.mode_radius_m,
            radius_rad: reach.radius_rad,
        };
        let m = v.softmax_moments_within(beta, None, Some(&about)).unwrap();
        assert!(
            (m.mean.x - 6.0).abs() < 0.2 && (m.mean.y - 0.5).abs() < 0.2,
            "{:?}",
            m.mean
        );
        // on the car's flank, 1.5-2.5 m from it: rising towards the car, no peak
        let flank = c
            .window(&Pose2::new(Vector2::new(0.0, 5.0), 0.0), 0.25)
            .unwrap();
        assert_eq!(v.peak_within(&flank, c.mode_radius_m), None);
    }

    /// A smeared match (0.25 m, 3.4 deg with 2.4 deg and 0.5 m standard deviations) for a
    /// predicted 0.83 m, 5.4 deg is pulled most of the way to the prediction; a confident
    /// match is left alone, and so is any match with the fusion off.
    #[test]
    fn an_uncertain_match_is_fused_with_the_prediction_and_a_confident_one_is_not() {
        let c = ReachConfig::default();
        let predicted = Pose2::new(Vector2::new(0.83, 0.0), 5.44f64.to_radians());
        let smeared = Pose2::new(Vector2::new(0.25, 0.05), 3.43f64.to_radians());
        let wide = Matrix3::from_diagonal(&Vector3::new(0.25, 0.04, 2.37f64.to_radians().powi(2)));
        let (pose, cov) = c
            .fuse_uncertain(&smeared, &wide, &predicted)
            .expect("fused");
        let yaw = pose.rotation.angle().to_degrees();
        assert!(yaw > 4.5 && yaw < 5.44, "{yaw}");
        assert!(
            pose.translation.x > 0.6 && pose.translation.x < 0.83,
            "{pose:?}"
        );
        assert!(cov[(2, 2)] < wide[(2, 2)] && cov[(0, 0)] < wide[(0, 0)]);
        let sharp = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.3f64.to_radians().powi(2)));
        assert!(c.fuse_uncertain(&smeared, &sharp, &predicted).is_none());
        let off = ReachConfig {
            prediction_std_m: 0.0,
            ..c
        };
        assert!(off.fuse_uncertain(&smeared, &wide, &predicted).is_none());
        // across the yaw wrap the fusion stays between the two
        let a = Pose2::new(Vector2::zeros(), 179f64.to_radians());
        let b = Pose2::new(Vector2::zeros(), -179f64.to_radians());
        let (f, _) = c.fuse_uncertain(&a, &wide, &b).unwrap();
        assert!(
            f.rotation.angle().abs() > 178f64.to_radians(),
            "{:?}",
            f.rotation.angle()
        );
    }

    #[test]
    fn reach_grows_with_the_time_step_and_is_off_when_disabled() {
        let c = ReachConfig {
            enabled: true,
            ..ReachConfig::default()
        };
        let p = Pose2::new(Vector2::new(2.25, 0.0), 0.01);
        let w = c.window(&p, 0.25).unwrap();
        assert!((w.radius_m - 0.75).abs() < 1e-12, "{}", w.radius_m);
        assert!(w.contains(&Vector3::new(2.8, 0.3, 0.02)));
        // the co-moving lock: 0.37 m read for a predicted 2.25 m
        assert!(!w.contains(&Vector3::new(0.37, 0.0, 0.01)));
        assert!(c.window(&p, 0.5).unwrap().radius_m > 2.0);
        let off = ReachConfig {
            enabled: false,
            ..c
        };
        assert!(off.window(&p, 0.25).is_none());
        assert!(ReachConfig {
            prediction_std_m: -1.0,
            ..c
        }
        .validate()
        .is_err());
        assert!(ReachConfig { margin_m: 0.0, ..c }.validate().is_err());
    }
}
