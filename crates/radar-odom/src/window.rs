//! Sliding-window fusion: scan k is matched against the keyframe, against the previous scan
//! and against the keyframe before the current one, and `T_{k-1,k}` is the robust fusion of
//! the three estimates (and, as a weak fourth voter, the constant-velocity prediction).
//!
//! Why: each match fails differently. A car alongside at the ego speed drags the
//! consecutive match (its peak sits next to the static world's) but not the keyframe match;
//! a vehicle that hides a wall from the keyframe does not hide it from the keyframe before;
//! and a keyframe match alone makes every increment the difference of two matches, noisier
//! than one consecutive match. Fused with a robust kernel, one bad match is outvoted and the
//! increment is about as good as the best of them.
//!
//! The window (CFEAR's `s50` window is the anchor: the scan registered jointly against the
//! last few keyframes, their poses held fixed): the poses of scan k-1, of the keyframe and
//! of the keyframe before it are the odometry's own earlier (fused) estimates and stay
//! fixed, so the optimisation has one free pose, scan k's, in the keyframe's frame. Each
//! match is an estimate of `T_{kf,k}` through the fixed poses, with a covariance that
//! carries theirs: the consecutive match `T_{kf,k-1} Z_{k-1,k}` with the fused covariance of
//! `T_{kf,k-1}` propagated, the older keyframe's `T_{older,kf}^-1 Z_{older,k}` with the
//! covariance `T_{older,kf}` had when it was fused. So the consecutive match weighs less
//! the farther the scan is from its keyframe, and the keyframe chain does not turn into a
//! random walk of consecutive matches. Holding the past poses as exact instead
//! ([`WindowConfig::exact_past_poses`]) was measured on the tuning drives (100 s, loop seed
//! 111 / route seed 222, drift % at 0 and 20 vehicles): exact 0.28 / 3.93 and 0.37 / 7.17
//! (3.07 deg/100 m), propagated 0.29 / 3.76 and 0.37 / 7.02 (2.54 deg/100 m), keyframes
//! alone 0.32 / 4.66 and 0.31 / 7.39 (2.32 deg/100 m) (window figures with `correlation`
//! 0.5, which the propagated covariances feed back into the weights). The cost is
//! `sum_i rho(r_i^T Sigma_i^-1 r_i)` with `r_i = (x, y, yaw) - z_i` (yaw wrapped) and
//! Cauchy's `rho(s) = c^2 ln(1 + s / c^2)`, minimised by iteratively reweighted least
//! squares started from every estimate (the lowest cost wins: a consistent pair beats an
//! outlier). The constant-velocity prediction votes too, with a wide covariance, to break
//! the tie when two matches disagree. The pose-graph crate's solver is not used: its
//! between-edge error lives in the measurement's frame and its sparse machinery is built
//! for thousands of poses, not one.
//!
//! Covariance: the matches share scan k's image, so their errors are correlated; with `n`
//! matches of robust weight `w_i` (`n = sum w_i`) the information-weighted fusion
//! `(sum w_i Sigma_i^-1)^-1` is inflated by `1 + (n - 1) rho` (`rho` =
//! [`WindowConfig::correlation`], equicorrelated errors). The step `T_{k-1,k}` gets the
//! fused covariance of `T_{kf,k}` turned into scan k-1's frame, as the keyframe match's
//! covariance is without the window.
//!
//! The keyframe track advances with the fused pose, so the steps still compose to the
//! keyframe-relative pose. The matcher's volume is left as the keyframe match's (the extra
//! matches run first), so calibration reads the keyframe match as without the window.
//!
//! Measured, and why it is off by default: on four held-out 100 s drives (loop seeds 707 /
//! 808, full_seq_1 route seeds 909 / 1010, world model v2) at 0 / 4 / 10 / 20 vehicles the
//! window is no better than keyframes alone: at 20 vehicles 6.59 -> 6.68 %, 15.71 -> 12.89
//! %, 2.62 -> 3.58 %, 1.67 -> 1.92 %; at 0-4 vehicles within +-0.25 % either way (e.g.
//! 0.19 -> 0.25 % on loop 707, 1.53 -> 1.78 % on route 909). All the matches share scan
//! k's image, and the simulator's labels say most of the traffic's damage is static
//! structure that the vehicles hide in that scan: a second and third reference outvote a
//! bad reference, not a bad scan. What it does fix is the noise of each step: the 10 real
//! tiny steps streamed through the odometry go from median / max 0.088 / 0.176 m to 0.081
//! / 0.140 m (0.076 / 0.123 m with [`WindowConfig::exact_past_poses`]), at about twice the
//! matching cost.

use nalgebra::{Matrix3, Vector3};
use ndarray::Array2;
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::{require_non_negative, OdomError};
use crate::matcher::{DenseMatcher, ReferenceSpectrum};

/// Settings of sliding-window fusion (TOML section `[window]` of the dense odometry,
/// `[odometry.dense.window]` in the CLI's configuration). Used with keyframes on and a
/// single-input mask only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowConfig {
    /// Whether to fuse several matches per scan (default false; each extra match costs one
    /// more correlation, about as much as the keyframe match).
    pub enabled: bool,
    /// Also match against the previous scan when it is not the keyframe (default true).
    pub consecutive: bool,
    /// Also match against the keyframe before the current one (default true).
    pub older_keyframe: bool,
    /// Cauchy scale `c` on the whitened residual (default 2: a match 2 sigma from the
    /// others keeps half its weight, 6 sigma a tenth).
    pub cauchy_c: f64,
    /// Standard deviation of the constant-velocity prediction as a weak voter, metres
    /// (default 0.5; 0 leaves the prediction out). It breaks the tie when two matches
    /// disagree; against matches of a few centimetres it moves an agreed estimate by
    /// about 1 % of its difference from the prediction.
    pub prior_std_m: f64,
    /// The prediction's yaw standard deviation, degrees (default 1.5).
    pub prior_std_deg: f64,
    /// Correlation `rho` of the matches' errors (default 0: independent): the fused
    /// covariance is inflated by `1 + (n - 1) rho` for `n` fused matches (see the module
    /// docs). On two tuning drives (loop 111, route 222, 0 and 20 vehicles) 0.5 gave a mean
    /// d^2 of 0.74-1.68 against 0.92-2.94 without the window: the matches' covariances
    /// already carry the fixed poses' uncertainty, and the inflation double-counted.
    pub correlation: f64,
    /// Hold the window's past poses as exact (default false): their covariance is not
    /// propagated into the consecutive and older-keyframe estimates, so the consecutive
    /// match weighs as much far from the keyframe as next to it. On the 10 real tiny steps
    /// that is better (median / max 0.076 / 0.123 m against 0.082 / 0.151 m propagated), on
    /// the tuning drives about the same (see the module docs).
    pub exact_past_poses: bool,
}

impl Default for WindowConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            consecutive: true,
            older_keyframe: true,
            cauchy_c: 2.0,
            prior_std_m: 0.5,
            prior_std_deg: 1.5,
            correlation: 0.0,
            exact_past_poses: false,
        }
    }
}

impl WindowConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        if !(self.cauchy_c.is_finite() && self.cauchy_c > 0.0) {
            return Err(OdomError::Config(format!(
                "window.cauchy_c = {} must be positive",
                self.cauchy_c
            )));
        }
        require_non_negative(&[
            (self.prior_std_m, "window.prior_std_m"),
            (self.prior_std_deg, "window.prior_std_deg"),
        ])?;
        if (self.prior_std_m > 0.0) != (self.prior_std_deg > 0.0) {
            return Err(OdomError::Config(
                "window.prior_std_m and window.prior_std_deg must both be 0 or both positive"
                    .into(),
            ));
        }
        if !(0.0..=1.0).contains(&self.correlation) {
            return Err(OdomError::Config(format!(
                "window.correlation = {} must be within [0, 1]",
                self.correlation
            )));
        }
        Ok(())
    }
}

/// One estimate of `T_{k-1,k}` with the covariance of its `(x, y, yaw)` (metres, radians,
/// scan k-1's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowMeasurement {
    /// The estimate of `T_{k-1,k}`.
    pub pose: Pose2,
    /// Its 3x3 covariance, symmetric positive definite.
    pub covariance: Matrix3<f64>,
}

/// The outcome of [`fuse`].
#[derive(Debug, Clone, PartialEq)]
pub struct FusedIncrement {
    /// The fused `T_{k-1,k}`.
    pub pose: Pose2,
    /// Its covariance (inflated for correlated matches, see [`WindowConfig::correlation`]).
    pub covariance: Matrix3<f64>,
    /// The robust weight of each match at the solution, in the order given (1: fully
    /// trusted, near 0: outvoted).
    pub weights: Vec<f64>,
}

fn to_vector(p: &Pose2) -> Vector3<f64> {
    Vector3::new(p.translation.x, p.translation.y, p.rotation.angle())
}

/// `z - v` with the yaw difference wrapped to `(-pi, pi]`.
fn difference(z: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let mut d = z - v;
    d.z = (d.z + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    d
}

/// Robust fusion of `matches` (every one an estimate of the same pose, with covariances in
/// one frame) and, when given, the `prediction` as a weak voter (it is not counted in the
/// correlation inflation). `None` when `matches` is empty or a covariance is not
/// invertible.
pub fn fuse(
    matches: &[WindowMeasurement],
    prediction: Option<&WindowMeasurement>,
    config: &WindowConfig,
) -> Option<FusedIncrement> {
    let mut z: Vec<Vector3<f64>> = matches.iter().map(|m| to_vector(&m.pose)).collect();
    let mut info: Vec<Matrix3<f64>> = Vec::with_capacity(matches.len() + 1);
    for m in matches {
        info.push(m.covariance.try_inverse()?);
    }
    if z.is_empty() {
        return None;
    }
    if let Some(p) = prediction {
        z.push(to_vector(&p.pose));
        info.push(p.covariance.try_inverse()?);
    }
    let c2 = config.cauchy_c * config.cauchy_c;
    let chi2 = |v: &Vector3<f64>, i: usize| {
        let d = difference(&z[i], v);
        (d.transpose() * info[i] * d)[0].max(0.0)
    };
    let cost = |v: &Vector3<f64>| {
        (0..z.len())
            .map(|i| c2 * (chi2(v, i) / c2).ln_1p())
            .sum::<f64>()
    };
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for start in 0..matches.len() {
        let mut v = z[start];
        for _ in 0..30 {
            let mut h = Matrix3::zeros();
            let mut b = Vector3::zeros();
            for i in 0..z.len() {
                let w = 1.0 / (1.0 + chi2(&v, i) / c2);
                h += w * info[i];
                b += w * info[i] * difference(&z[i], &v);
            }
            let Some(step) = h.try_inverse().map(|hi| hi * b) else {
                break;
            };
            v += step;
            if step.xy().norm() < 1e-7 && step.z.abs() < 1e-9 {
                break;
            }
        }
        let c = cost(&v);
        if best.is_none_or(|(bc, _)| c < bc) {
            best = Some((c, v));
        }
    }
    let (_, v) = best?;
    let weights: Vec<f64> = (0..z.len())
        .map(|i| 1.0 / (1.0 + chi2(&v, i) / c2))
        .collect();
    let mut h = Matrix3::zeros();
    for (w, i) in weights.iter().zip(&info) {
        h += *w * i;
    }
    let n: f64 = weights[..matches.len()].iter().sum();
    let inflation = 1.0 + (n - 1.0).max(0.0) * config.correlation;
    let covariance = h.try_inverse()? * inflation;
    let covariance = 0.5 * (covariance + covariance.transpose());
    let yaw = v.z.sin().atan2(v.z.cos());
    Some(FusedIncrement {
        pose: Pose2::new(v.xy(), yaw),
        covariance,
        weights: weights[..matches.len()].to_vec(),
    })
}

/// `a b` with the covariance of its `(x, y, yaw)` from those of `a` and `b` (independent,
/// first order; each in its own parent frame).
pub(crate) fn compose(
    a: &Pose2,
    cov_a: &Matrix3<f64>,
    b: &Pose2,
    cov_b: &Matrix3<f64>,
) -> (Pose2, Matrix3<f64>) {
    let (s, c) = a.rotation.angle().sin_cos();
    let arm = a.rotation * b.translation.vector;
    let ja = Matrix3::new(1.0, 0.0, -arm.y, 0.0, 1.0, arm.x, 0.0, 0.0, 1.0);
    let jb = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    (
        a * b,
        ja * cov_a * ja.transpose() + jb * cov_b * jb.transpose(),
    )
}

/// `a^-1` with its covariance (first order).
pub(crate) fn inverse(a: &Pose2, cov_a: &Matrix3<f64>) -> (Pose2, Matrix3<f64>) {
    let (s, c) = a.rotation.angle().sin_cos();
    let t = a.translation.vector;
    let j = Matrix3::new(
        -c,
        -s,
        s * t.x - c * t.y,
        s,
        -c,
        c * t.x + s * t.y,
        0.0,
        0.0,
        -1.0,
    );
    (a.inverse(), j * cov_a * j.transpose())
}

/// The window's references besides the keyframe: the previous scan's spectrum (when it is
/// not the keyframe) with the covariance of `T_{kf,k-1}`, and the keyframe before the
/// current one with `T_{older,kf}` and its covariance.
#[derive(Default)]
pub(crate) struct WindowTrack {
    previous: Option<ReferenceSpectrum>,
    /// Covariance of the fused `T_{kf,k-1}` (zero when scan k-1 is the keyframe).
    previous_covariance: Matrix3<f64>,
    older: Option<(ReferenceSpectrum, Pose2, Matrix3<f64>)>,
    /// Whether the previous scan became the keyframe through [`Self::record`] (otherwise a
    /// keyframe at the previous scan means the track was restarted: the older keyframe no
    /// longer chains to it).
    promoted_last: bool,
}

impl WindowTrack {
    /// Matches scan k's `image` against the previous scan (when `consecutive_ok`: the
    /// keyframe is not the previous scan and no unusable scan came between) and the older
    /// keyframe, and returns them as estimates of `T_{kf,k}` with covariances in the
    /// keyframe's frame (the uncertainty of the fixed poses they go through included);
    /// `previous_in_keyframe` is `T_{kf,k-1}`, `step` the predicted `T_{k-1,k}`. The
    /// matcher's reference is the keyframe's again afterwards.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn measure(
        &mut self,
        config: &WindowConfig,
        matcher: &mut DenseMatcher,
        image: &Array2<f32>,
        previous_in_keyframe: &Pose2,
        keyframe_at_previous: bool,
        consecutive_ok: bool,
        step: Option<&Pose2>,
    ) -> Result<Vec<WindowMeasurement>, OdomError> {
        if keyframe_at_previous {
            self.previous_covariance = Matrix3::zeros();
            if !self.promoted_last {
                self.older = None;
            }
        }
        let previous = self.previous.take();
        let exact = config.exact_past_poses;
        let known = |c: &Matrix3<f64>| if exact { Matrix3::zeros() } else { *c };
        let mut out = Vec::with_capacity(2);
        let consecutive = previous.filter(|_| config.consecutive && consecutive_ok);
        let older = self.older.as_ref().filter(|_| config.older_keyframe);
        if consecutive.is_none() && older.is_none() {
            return Ok(out);
        }
        let keyframe = matcher.reference_spectrum();
        if let Some(p) = &consecutive {
            matcher.use_reference(p)?;
            let m = matcher.match_to_reference(image, step)?;
            let (pose, covariance) = compose(
                previous_in_keyframe,
                &known(&self.previous_covariance),
                &m.pose,
                &m.covariance,
            );
            out.push(WindowMeasurement { pose, covariance });
        }
        if let Some((spectrum, older_to_keyframe, older_covariance)) = older {
            let previous_in_older = older_to_keyframe * previous_in_keyframe;
            let prior = step.map_or(previous_in_older, |s| previous_in_older * s);
            matcher.use_reference(spectrum)?;
            let m = matcher.match_to_reference(image, Some(&prior))?;
            let (back, back_cov) = inverse(older_to_keyframe, &known(older_covariance));
            let (pose, covariance) = compose(&back, &back_cov, &m.pose, &m.covariance);
            out.push(WindowMeasurement { pose, covariance });
        }
        if let Some(k) = &keyframe {
            matcher.use_reference(k)?;
        }
        Ok(out)
    }

    /// The constant-velocity prediction of `T_{kf,k}` as a weak voter (`None` without a
    /// prediction or with [`WindowConfig::prior_std_m`] 0).
    pub(crate) fn prediction(
        &self,
        config: &WindowConfig,
        previous_in_keyframe: &Pose2,
        step: Option<&Pose2>,
    ) -> Option<WindowMeasurement> {
        let step = step.filter(|_| config.prior_std_m > 0.0)?;
        let (sm, sy) = (
            config.prior_std_m.powi(2),
            config.prior_std_deg.to_radians().powi(2),
        );
        let (pose, covariance) = compose(
            previous_in_keyframe,
            &self.previous_covariance,
            step,
            &Matrix3::from_diagonal(&Vector3::new(sm, sm, sy)),
        );
        Some(WindowMeasurement { pose, covariance })
    }

    /// After scan k's keyframe match: `in_keyframe` is the fused `T_{kf,k}` with its
    /// `covariance`; `promoted` says scan k became the keyframe (`keyframe` is then the
    /// spectrum of the keyframe it replaces), else scan k's spectrum (the last match's later
    /// image) is the next consecutive reference.
    pub(crate) fn record(
        &mut self,
        matcher: &DenseMatcher,
        keyframe: Option<ReferenceSpectrum>,
        promoted: bool,
        in_keyframe: &Pose2,
        covariance: &Matrix3<f64>,
    ) {
        if promoted {
            self.older = keyframe.map(|s| (s, *in_keyframe, *covariance));
            self.previous = None;
            self.previous_covariance = Matrix3::zeros();
        } else {
            self.previous = matcher.later_spectrum();
            self.previous_covariance = *covariance;
        }
        self.promoted_last = promoted;
    }

    /// Forgets the window (a new sequence or a failed keyframe match).
    pub(crate) fn clear(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn measurement(x: f64, y: f64, yaw_deg: f64, std_m: f64, std_deg: f64) -> WindowMeasurement {
        let (sm, sy) = (std_m * std_m, std_deg.to_radians().powi(2));
        WindowMeasurement {
            pose: Pose2::new(Vector2::new(x, y), yaw_deg.to_radians()),
            covariance: Matrix3::from_diagonal(&Vector3::new(sm, sm, sy)),
        }
    }

    fn error(p: &Pose2, truth: &Pose2) -> (f64, f64) {
        let d = truth.inverse() * p;
        (
            d.translation.vector.norm(),
            d.rotation.angle().to_degrees().abs(),
        )
    }

    #[test]
    fn one_wrong_match_is_outvoted() {
        // a car alongside drags the consecutive match 0.8 m back and 1.5 deg, with a sharp
        // (confident) peak; the keyframe and older keyframe matches agree on the truth
        let truth = Pose2::new(Vector2::new(2.2, 0.05), 0.3f64.to_radians());
        let keyframe = measurement(2.23, 0.04, 0.32, 0.05, 0.1);
        let older = measurement(2.18, 0.07, 0.27, 0.07, 0.12);
        let wrong = measurement(1.4, 0.1, 1.8, 0.03, 0.06);
        let config = WindowConfig::default();
        let prediction = measurement(2.1, 0.0, 0.2, 0.5, 1.5);
        // whichever position the wrong match takes, it is outvoted
        for order in [
            [wrong, keyframe, older],
            [keyframe, wrong, older],
            [keyframe, older, wrong],
        ] {
            let f = fuse(&order, Some(&prediction), &config).expect("fused");
            let (dt, dyaw) = error(&f.pose, &truth);
            assert!(dt < 0.04 && dyaw < 0.05, "fused error {dt} m {dyaw} deg");
            let w = order.iter().position(|m| *m == wrong).unwrap();
            assert!(f.weights[w] < 0.05, "weights {:?}", f.weights);
            for (i, &wi) in f.weights.iter().enumerate() {
                if i != w {
                    assert!(wi > 0.5, "weights {:?}", f.weights);
                }
            }
        }
        // and without the wrong match the fusion is at least as good as the better one
        let f = fuse(&[keyframe, older], None, &config).unwrap();
        let best = error(&keyframe.pose, &truth)
            .0
            .min(error(&older.pose, &truth).0);
        assert!(error(&f.pose, &truth).0 <= best + 1e-3);
        // a plain mean would have been dragged: the robust kernel is what outvotes it
        let plain = WindowConfig {
            cauchy_c: 1e6,
            ..config
        };
        let f = fuse(&[wrong, keyframe, older], Some(&prediction), &plain).unwrap();
        assert!(error(&f.pose, &truth).0 > 0.3);
    }

    #[test]
    fn the_prediction_breaks_a_tie_between_two_matches() {
        let truth = Pose2::new(Vector2::new(2.0, 0.0), 0.0);
        let good = measurement(2.01, 0.0, 0.02, 0.05, 0.1);
        let wrong = measurement(2.9, 0.0, -1.0, 0.05, 0.1);
        let config = WindowConfig::default();
        let prediction = measurement(2.05, 0.02, 0.1, 0.5, 1.5);
        for pair in [[good, wrong], [wrong, good]] {
            let f = fuse(&pair, Some(&prediction), &config).unwrap();
            assert!(error(&f.pose, &truth).0 < 0.03, "{:?}", f.pose);
        }
    }

    #[test]
    fn agreeing_matches_shrink_the_covariance_by_the_correlated_count() {
        let a = measurement(1.0, 0.0, 0.0, 0.1, 0.2);
        let config = WindowConfig {
            prior_std_m: 0.0,
            prior_std_deg: 0.0,
            ..Default::default()
        };
        // three independent identical matches (the default): information x3
        let f = fuse(&[a, a, a], None, &config).unwrap();
        assert!((f.covariance - a.covariance / 3.0).abs().max() < 1e-12);
        // correlated at 0.5: inflated by 1 + 2 * 0.5 = 2
        let config = WindowConfig {
            correlation: 0.5,
            ..config
        };
        let f = fuse(&[a, a, a], None, &config).unwrap();
        let expected = a.covariance * (2.0 / 3.0);
        assert!(
            (f.covariance - expected).abs().max() < 1e-12,
            "{}",
            f.covariance
        );
        let one = fuse(&[a], None, &config).unwrap();
        assert!((one.covariance - a.covariance).abs().max() < 1e-15);
        assert!(error(&one.pose, &a.pose).0 < 1e-12);
    }

    #[test]
    fn yaw_is_fused_across_the_wrap() {
        let a = measurement(0.0, 0.0, 179.8, 0.1, 0.2);
        let b = measurement(0.0, 0.0, -179.8, 0.1, 0.2);
        let f = fuse(&[a, b], None, &WindowConfig::default()).unwrap();
        assert!((f.pose.rotation.angle().abs() - std::f64::consts::PI).abs() < 1e-6);
    }

    #[test]
    fn composed_covariances_match_sampled_ones() {
        use rand::{Rng, SeedableRng};
        let a = Pose2::new(Vector2::new(9.0, 1.0), 80f64.to_radians());
        let b = Pose2::new(Vector2::new(2.0, 0.3), 0.05);
        let ca = Matrix3::from_diagonal(&Vector3::new(0.04, 0.01, 1e-4));
        let cb = Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 4e-5));
        let (_, c) = compose(&a, &ca, &b, &cb);
        let (_, ci) = inverse(&a, &ca);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        // Box-Muller standard normals
        let normal = |rng: &mut rand_pcg::Pcg64| {
            let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let draw = |p: &Pose2, cov: &Matrix3<f64>, rng: &mut rand_pcg::Pcg64| {
            let e = Vector3::new(normal(rng), normal(rng), normal(rng));
            let d = cov.map(|v| v.max(0.0).sqrt()).diagonal().component_mul(&e);
            Pose2::new(p.translation.vector + d.xy(), p.rotation.angle() + d.z)
        };
        let (mut sc, mut si) = (Matrix3::zeros(), Matrix3::zeros());
        let samples = 20000;
        for _ in 0..samples {
            let (pa, pb) = (draw(&a, &ca, &mut rng), draw(&b, &cb, &mut rng));
            let v = to_vector(&(pa * pb)) - to_vector(&(a * b));
            sc += v * v.transpose();
            let v = to_vector(&pa.inverse()) - to_vector(&a.inverse());
            si += v * v.transpose();
        }
        sc /= samples as f64;
        si /= samples as f64;
        for (analytic, sampled) in [(c, sc), (ci, si)] {
            for k in 0..3 {
                let r = sampled[(k, k)] / analytic[(k, k)];
                assert!((0.9..1.1).contains(&r), "{analytic}\n{sampled}");
            }
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let c = WindowConfig {
            correlation: 1.5,
            ..Default::default()
        };
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("window.correlation"));
        let c = WindowConfig {
            prior_std_m: 0.0,
            ..Default::default()
        };
        assert!(c.validate().is_err());
    }
}
