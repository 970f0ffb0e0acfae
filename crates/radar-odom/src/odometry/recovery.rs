//! The health verdict of each match and the recovery of [`DenseOdometry`]: prediction over
//! unusable scans, the wide (any-rotation) search, and the reset after an implausible step
//! (see [`crate::health`] for the policy).

use nalgebra::{Matrix3, Vector2};
use ndarray::Array2;
use radar_io::Pose2;

use super::DenseOdometry;
use crate::error::OdomError;
use crate::fourier_mellin::{rotate_about_centre, FourierMellin, FourierMellinConfig};
use crate::health::{nonzero_pixels, FrameHealth, HealthReason};
use crate::matcher::MatchResult;
use crate::motion::{MotionCompensationConfig, Velocity};

/// `T_{k-1,k}` from a match against the last usable scan `u`, `T_{u,k}`, when `T_{u,k-1}`
/// is `bridge`; its covariance turned into scan k-1's frame (`bridge` taken as known).
fn unbridge_pose(bridge: &Pose2, pose: &Pose2, covariance: &Matrix3<f64>) -> (Pose2, Matrix3<f64>) {
    let (s, c) = (-bridge.rotation.angle()).sin_cos();
    let j = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    (bridge.inverse() * pose, j * covariance * j.transpose())
}

impl DenseOdometry {
    /// The velocity limits of a plausible step (the motion compensation's, or its
    /// defaults when compensation is off).
    pub(super) fn motion_limits(&self) -> MotionCompensationConfig {
        self.config.motion_compensation.unwrap_or_default()
    }

    /// Whether `T_{k-1,k}` over `dt_us` is a velocity a vehicle can have.
    pub(super) fn plausible(&self, pose: &Pose2, dt_us: i64) -> bool {
        dt_us > 0
            && Velocity::from_relative_pose(pose, dt_us as f64 * 1e-6)
                .is_plausible(&self.motion_limits())
    }

    /// Whether `T_{k-1,k}` over `dt_us` moves no faster than a vehicle (the speed limit of
    /// [`Self::plausible`] alone: a platform may pivot, but not jump).
    fn plausible_speed(&self, pose: &Pose2, dt_us: i64) -> bool {
        dt_us > 0
            && Velocity::from_relative_pose(pose, dt_us as f64 * 1e-6).speed()
                <= self.motion_limits().max_speed_mps
    }

    /// Too few returns in the masked image to register (`None` when enough).
    pub(super) fn returns_check(&self) -> Option<FrameHealth> {
        let h = &self.config.health;
        (h.enabled && nonzero_pixels(&self.image) < h.min_image_pixels)
            .then(|| FrameHealth::failed(HealthReason::TooFewReturns))
    }

    /// The constant-velocity prediction of `T_{k-1,k}` over `dt_us` (the last step scaled
    /// by the time ratio); `None` without a plausible last step or with the prior off.
    pub(super) fn predicted_step(&self, dt_us: i64) -> Option<Pose2> {
        if !self.config.constant_velocity_prior {
            return None;
        }
        self.last_motion.map(|(p, last_dt)| {
            let ratio = if last_dt > 0 && dt_us > 0 {
                dt_us as f64 / last_dt as f64
            } else {
                1.0
            };
            Pose2::new(p.translation.vector * ratio, p.rotation.angle() * ratio)
        })
    }

    /// The prior of a match against the last usable scan: `T_{u,k} = T_{u,k-1} step`.
    pub(super) fn bridged(&self, step: Option<&Pose2>) -> Option<Pose2> {
        step.map(|s| self.bridge * s)
    }

    /// A match against the last usable scan turned into `T_{k-1,k}`.
    pub(super) fn unbridge(&self, m: MatchResult) -> MatchResult {
        let (pose, covariance) = unbridge_pose(&self.bridge, &m.pose, &m.covariance);
        MatchResult {
            pose,
            covariance,
            ..m
        }
    }

    /// Scan k is unusable: its step is the prediction (identity without one) with the
    /// predicted covariance; the reference, the keyframe and the previous image stay those
    /// of the last usable scan, which the next match is bridged to.
    pub(super) fn skip_unusable(&mut self, step: Option<Pose2>) -> (Pose2, Matrix3<f64>) {
        let covariance = self.prediction_covariance(step.is_some());
        let step = step.unwrap_or_else(Pose2::identity);
        if self.config.keyframe.enabled && !self.dual() {
            self.keyframe.skip(&step);
        }
        self.bridge *= step;
        (step, covariance)
    }

    /// The covariance of a predicted step: [`crate::HealthConfig::predicted_covariance`]
    /// with a prediction; without one (no plausible motion yet) anything within the
    /// matcher's reach: half its image width in x and y, pi in yaw.
    pub(super) fn prediction_covariance(&self, predicted: bool) -> Matrix3<f64> {
        if predicted {
            return self.config.health.predicted_covariance();
        }
        let half = 0.5 * self.matcher.width_px() as f64 * self.config.matcher.resolution_m;
        let pi2 = std::f64::consts::PI * std::f64::consts::PI;
        Matrix3::from_diagonal(&nalgebra::Vector3::new(half * half, half * half, pi2))
    }

    /// The health of the match `m` of a usable scan (`prior`: the predicted step, `dt_us`
    /// its time span) and the estimate to report: a weak, disagreeing or implausible match
    /// is redone with the wide search; what the wide search supports better replaces it
    /// (`recovered`); an implausible step nothing rescues becomes the prediction (`failed`),
    /// and scan k the new reference.
    pub(super) fn assess(
        &mut self,
        m: MatchResult,
        prior: Option<Pose2>,
        dt_us: i64,
    ) -> Result<(MatchResult, FrameHealth), OdomError> {
        let h = self.config.health;
        if !h.enabled {
            return Ok((m, FrameHealth::OK));
        }
        let implausible = !self.plausible(&m.pose, dt_us);
        // a peak at the edge of the yaw search is where a rotation beyond it lands
        let edge = self.config.matcher.theta_max_rad - h.yaw_edge_margin_deg.to_radians();
        let weak =
            m.peak_correlation < h.min_peak_correlation || m.pose.rotation.angle().abs() >= edge;
        let disagrees = prior.is_some_and(|p| {
            let d = p.inverse() * m.pose;
            d.translation.vector.norm() > h.prior_gate_m
                || d.rotation.angle().to_degrees().abs() > h.prior_gate_deg
        });
        // without a motion prior (the first match of a sequence) the local search's small
        // rotation is an assumption: check it once with the wide search
        let unverified = prior.is_none();
        // a match held to the prediction because nothing within reach peaks: traffic moving
        // with us, or the prediction is wrong because the platform turned beyond the local
        // yaw search (a pivot); the wide search tells which
        let predicted = self.predicted_in_reach;
        if !(implausible || weak || disagrees || unverified || predicted) {
            return Ok((m, FrameHealth::OK));
        }
        let reason = if implausible {
            HealthReason::ImplausibleMotion
        } else if disagrees {
            HealthReason::PriorDisagreement
        } else {
            HealthReason::WeakPeak
        };
        let trial = (h.wide_search && !self.dual()).then(|| self.matcher.save_state());
        let wide = match trial {
            Some(_) => self.wide_match()?,
            None => None,
        };
        if let Some(w) = wide {
            // a held match gives way only to a rotation the local search cannot see: beside
            // traffic the wide search finds the same vehicle's peak as the local one
            let beyond_local = w.pose.rotation.angle().abs() >= edge;
            let better = (implausible
                || w.peak_correlation > h.wide_min_peak_gain * m.peak_correlation)
                && (!self.held_to_reach || beyond_local);
            // the data decides, not the vehicle model: a platform can pivot (the step then
            // resets the motion prior, as every implausible one does)
            if better {
                self.restart_reference()?;
                self.held_to_reach = false;
                self.predicted_in_reach = false;
                let sigma_m = w.covariance[(0, 0)].max(w.covariance[(1, 1)]).sqrt();
                if !self.plausible_speed(&w.pose, dt_us)
                    || sigma_m.is_nan()
                    || sigma_m > h.lost_sigma_m
                {
                    // farther than any vehicle moves in the time, or a match the images
                    // hardly support (a kidnap, or a false match): where scan k is
                    // relative to k-1 is unknown. The step is the prediction, as for any
                    // implausible step (a vehicle does not jump, and an odometry-only user
                    // summing steps must not get a false 30 m one), with the covariance of
                    // a lost track that lets a loop closure re-localise a real teleport
                    let lost = MatchResult {
                        pose: prior.unwrap_or_else(Pose2::identity),
                        covariance: self.prediction_covariance(false),
                        ..w
                    };
                    return Ok((lost, FrameHealth::failed(HealthReason::ImplausibleMotion)));
                }
                return Ok((w, FrameHealth::doubtful(HealthReason::Recovered)));
            }
        }
        // the wide search was a trial: the reference (keyframe) and the volume are `m`'s
        // again, so the next match and calibration see the state the kept estimate left
        if let Some(state) = trial {
            self.matcher.restore_state(state);
        }
        if implausible {
            // nothing plausible: predict, and start again from this scan; the track is
            // lost (a kidnap looks like this), so the covariance is anything within reach
            self.restart_reference()?;
            let predicted = MatchResult {
                pose: prior.unwrap_or_else(Pose2::identity),
                covariance: self.prediction_covariance(false),
                ..m
            };
            return Ok((predicted, FrameHealth::failed(reason)));
        }
        if !(weak || disagrees) {
            // only unverified or held, and the wide search found nothing better
            return Ok((m, FrameHealth::OK));
        }
        Ok((m, FrameHealth::doubtful(reason)))
    }

    /// Scan k (in [`Self::last_image`]) becomes the reference and the keyframe.
    fn restart_reference(&mut self) -> Result<(), OdomError> {
        self.keyframe.restart();
        self.last_keyframe_match = None;
        self.matcher.set_reference(&self.image)?;
        self.previous_image.assign(&self.image);
        self.co_moving_keyframe();
        Ok(())
    }

    /// The wide search: Fourier-Mellin registration of scan k against the last usable scan
    /// at any rotation, then the local matcher on scan k's image turned back by that yaw
    /// (so the local search is about the right rotation); `T_{k-1,k}` with the local
    /// matcher's covariance. `None` when the rotation is ambiguous or the images are
    /// featureless.
    fn wide_match(&mut self) -> Result<Option<MatchResult>, OdomError> {
        let w = self.matcher.width_px();
        let res = self.config.matcher.resolution_m;
        if self.wide.is_none() {
            let fm = FourierMellin::new(FourierMellinConfig::default(), w)
                .map_err(|e| OdomError::Config(format!("wide search: {e}")))?;
            self.wide = Some(fm);
        }
        let Some(fm) = self.wide.as_ref() else {
            return Ok(None);
        };
        // Fourier-Mellin's rotation, and the same turned by quarter turns: street scenes
        // are close to 90-degree symmetric in the magnitude spectrum, and the 180-degree
        // flip is its known ambiguity; the local matcher's peak decides between them
        let (yaw0, t0) = match fm.register(&self.previous_image, &self.image, res) {
            Ok(r) if r.rotation_confidence >= self.config.health.wide_min_rotation_confidence => {
                (r.pose.rotation.angle(), r.pose.translation.vector)
            }
            _ => (0.0, Vector2::zeros()),
        };
        let flat = self.image.as_standard_layout().to_owned();
        let flat = flat
            .as_slice()
            .ok_or_else(|| OdomError::InvalidInput("image is not contiguous".into()))?;
        let quarter = std::f64::consts::FRAC_PI_2;
        let mut best: Option<MatchResult> = None;
        for turn in [0.0, quarter, 2.0 * quarter, -quarter] {
            let yaw = yaw0 + turn;
            let turned = Array2::from_shape_vec((w, w), rotate_about_centre(flat, w, yaw))
                .map_err(|e| OdomError::InvalidInput(e.to_string()))?;
            // turned back by `yaw`, scan k is at `T_{u,J} = (t, 0)`, `T_{u,k} = T_{u,J} R(yaw)`
            let (c, s) = (turn.cos(), turn.sin());
            let t = Vector2::new(c * t0.x - s * t0.y, s * t0.x + c * t0.y);
            let prior = Pose2::new(if turn == 0.0 { t0 } else { t }, 0.0);
            let m = self
                .matcher
                .match_images(&self.previous_image, &turned, Some(&prior))?;
            let in_u = m.pose * Pose2::new(Vector2::zeros(), yaw);
            if best.is_none_or(|b| m.peak_correlation > b.peak_correlation) {
                best = Some(MatchResult { pose: in_u, ..m });
            }
        }
        Ok(best.map(|m| self.unbridge(m)))
    }
}
