//! Frame-to-keyframe matching: each scan is matched against a keyframe a few metres back
//! instead of the scan just before it.
//!
//! Why: a vehicle driving alongside at the ego speed is nearly still between consecutive
//! scans, so its correlation peak sits ~1-2 m from the static world's and its tail drags the
//! estimate (mostly in yaw: a pull of `d / y` rad for a car `y` metres to the side). Against
//! a keyframe 6 m back the two peaks are far apart; and fewer independent matches per metre
//! means less random-walk drift. On the simulated 9 km route with traffic the odometry drift
//! fell from 1.93 % / 0.62 deg/100 m (consecutive scans) to 0.78 % / 0.24 deg/100 m.

use nalgebra::Matrix3;
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::{require_positive, OdomError};

/// Settings of frame-to-keyframe matching (TOML section `[keyframe]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeConfig {
    /// Match against a keyframe (default true); false matches consecutive scans. Dual-input
    /// learned masks always match consecutive scans (the pairs they were trained on).
    pub enabled: bool,
    /// A scan farther than this from the keyframe becomes the next keyframe, metres
    /// (default 6).
    pub max_distance_m: f64,
    /// ... or turned more than this from it, degrees (default 5; the fast mode's yaw window
    /// and the +-15 deg search must cover the turn since the keyframe).
    pub max_yaw_deg: f64,
    /// ... or this many scans after it (default 8, 2 s at 4 Hz).
    pub max_scans: usize,
    /// A keyframe match whose increment is farther than this from the constant-velocity
    /// prediction, metres, is redone against the previous scan (default 1.0; a gross
    /// failure, not a correction).
    pub gate_m: f64,
    /// The same gate in yaw, degrees (default 3).
    pub gate_deg: f64,
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_distance_m: 6.0,
            max_yaw_deg: 5.0,
            max_scans: 8,
            gate_m: 1.0,
            gate_deg: 3.0,
        }
    }
}

impl KeyframeConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        require_positive(&[
            (self.max_distance_m, "keyframe.max_distance_m"),
            (self.max_yaw_deg, "keyframe.max_yaw_deg"),
            (self.gate_m, "keyframe.gate_m"),
            (self.gate_deg, "keyframe.gate_deg"),
        ])?;
        if self.max_scans == 0 {
            return Err(OdomError::Config("keyframe.max_scans must be >= 1".into()));
        }
        Ok(())
    }
}

/// The last keyframe match, for calibration: `T_{kf,k}` as matched (the matcher's volume is
/// its volume) and `T_{kf,k-1}`, so that `T_{k-1,k} = T_{kf,k-1}^-1 T_{kf,k}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeMatch {
    /// `T_{kf,k}`, metres and radians.
    pub in_keyframe: Pose2,
    /// `T_{kf,k-1}` (identity when the keyframe was the previous scan).
    pub previous_in_keyframe: Pose2,
}

/// Where the scans stand relative to the current keyframe.
#[derive(Debug, Clone, Copy)]
pub(crate) struct KeyframeTrack {
    /// `T_{kf,k-1}`: the previous scan in the keyframe's frame (identity when the previous
    /// scan is the keyframe).
    previous_in_keyframe: Pose2,
    /// Scans matched against this keyframe so far.
    scans: usize,
}

impl Default for KeyframeTrack {
    fn default() -> Self {
        Self {
            previous_in_keyframe: Pose2::identity(),
            scans: 0,
        }
    }
}

impl KeyframeTrack {
    /// Whether the keyframe is the previous scan (a keyframe match is then a consecutive
    /// one).
    pub(crate) fn at_previous(&self) -> bool {
        self.scans == 0
    }

    /// The keyframe-relative prior `T_{kf,k}` for a predicted step `T_{k-1,k}`.
    pub(crate) fn prior(&self, step: Option<&Pose2>) -> Option<Pose2> {
        match step {
            Some(s) => Some(self.previous_in_keyframe * s),
            None if !self.at_previous() => Some(self.previous_in_keyframe),
            None => None,
        }
    }

    /// `T_{kf,k-1}`: the previous scan in the keyframe's frame.
    pub(crate) fn previous_in_keyframe(&self) -> Pose2 {
        self.previous_in_keyframe
    }

    /// `T_{k-1,k}` from the keyframe match `T_{kf,k}`.
    pub(crate) fn increment(&self, in_keyframe: &Pose2) -> Pose2 {
        self.previous_in_keyframe.inverse() * in_keyframe
    }

    /// The covariance of [`Self::increment`] from the match's: the translation block turned
    /// into the previous scan's frame (the keyframe-relative pose of the previous scan is
    /// taken as known; its error is shared with the scans before).
    pub(crate) fn increment_covariance(&self, covariance: &Matrix3<f64>) -> Matrix3<f64> {
        let (s, c) = (-self.previous_in_keyframe.rotation.angle()).sin_cos();
        let j = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        j * covariance * j.transpose()
    }

    /// Whether `increment` is within the gate of the `predicted` step (always, without a
    /// prediction or when the keyframe is the previous scan).
    pub(crate) fn passes_gate(
        &self,
        config: &KeyframeConfig,
        increment: &Pose2,
        predicted: Option<&Pose2>,
    ) -> bool {
        let Some(p) = predicted else { return true };
        if self.at_previous() {
            return true;
        }
        let d = p.inverse() * increment;
        d.translation.vector.norm() <= config.gate_m
            && d.rotation.angle().to_degrees().abs() <= config.gate_deg
    }

    /// Records the match `T_{kf,k}`; returns whether scan k becomes the keyframe.
    pub(crate) fn advance(&mut self, config: &KeyframeConfig, in_keyframe: &Pose2) -> bool {
        self.scans += 1;
        let far = in_keyframe.translation.vector.norm() > config.max_distance_m
            || in_keyframe.rotation.angle().to_degrees().abs() > config.max_yaw_deg
            || self.scans >= config.max_scans;
        if far {
            self.restart();
        } else {
            self.previous_in_keyframe = *in_keyframe;
        }
        far
    }

    /// Scan k is unusable (it is neither matched nor a keyframe candidate): `T_{kf,k}` is
    /// `T_{kf,k-1}` advanced by its predicted `step`, so the next scan's increment is still
    /// relative to scan k.
    pub(crate) fn skip(&mut self, step: &Pose2) {
        self.previous_in_keyframe *= step;
    }

    /// The previous scan is the keyframe.
    pub(crate) fn restart(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn increments_compose_back_to_the_keyframe_match() {
        let config = KeyframeConfig::default();
        let mut track = KeyframeTrack::default();
        let steps = [
            Pose2::new(Vector2::new(1.5, 0.1), 0.02),
            Pose2::new(Vector2::new(1.6, -0.05), 0.03),
            Pose2::new(Vector2::new(1.4, 0.0), -0.01),
        ];
        let mut in_kf = Pose2::identity();
        for s in &steps {
            in_kf *= s;
            let inc = track.increment(&in_kf);
            let d = s.inverse() * inc;
            assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle().abs() < 1e-12);
            assert!(!track.advance(&config, &in_kf));
        }
        // 6 m from the keyframe: the fourth scan becomes the keyframe
        in_kf *= Pose2::new(Vector2::new(1.6, 0.0), 0.0);
        assert!(track.advance(&config, &in_kf));
        assert!(track.at_previous());
    }

    #[test]
    fn the_gate_rejects_a_match_far_from_the_prediction() {
        let config = KeyframeConfig::default();
        let mut track = KeyframeTrack::default();
        let step = Pose2::new(Vector2::new(1.5, 0.0), 0.0);
        assert!(!track.advance(&config, &step));
        let good = Pose2::new(Vector2::new(1.7, 0.1), 0.01);
        let bad = Pose2::new(Vector2::new(4.0, 0.0), 0.0);
        assert!(track.passes_gate(&config, &good, Some(&step)));
        assert!(!track.passes_gate(&config, &bad, Some(&step)));
        assert!(track.passes_gate(&config, &bad, None));
    }

    #[test]
    fn the_increment_covariance_turns_with_the_previous_scan() {
        let config = KeyframeConfig {
            max_yaw_deg: 180.0,
            ..Default::default()
        };
        let mut track = KeyframeTrack::default();
        assert!(!track.advance(
            &config,
            &Pose2::new(Vector2::new(1.0, 0.0), 90f64.to_radians())
        ));
        // x uncertainty in the keyframe frame is y uncertainty in the previous scan's frame
        let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(4.0, 1.0, 0.5));
        let c = track.increment_covariance(&cov);
        assert!((c[(0, 0)] - 1.0).abs() < 1e-12 && (c[(1, 1)] - 4.0).abs() < 1e-12);
        assert!((c[(2, 2)] - 0.5).abs() < 1e-12);
    }
}
