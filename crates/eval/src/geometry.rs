//! Small SE(2) helpers shared by the metrics (private to the crate).

use radar_io::Pose2;

use crate::error::{EvalError, Result};

/// `T_0_k` for k = 0..=n from the relative poses `T_{k-1,k}`; the first is the identity.
///
/// (radar_io::se2::compose does the same on `RelativePose`s; this works on bare poses.)
pub(crate) fn compose(relative: &[Pose2]) -> Vec<Pose2> {
    let mut out = Vec::with_capacity(relative.len() + 1);
    let mut current = Pose2::identity();
    out.push(current);
    for r in relative {
        current *= r;
        out.push(current);
    }
    out
}

/// (x, y, yaw) of a pose, metres and radians, yaw in (-pi, pi].
pub(crate) fn xyyaw(pose: &Pose2) -> [f64; 3] {
    [
        pose.translation.x,
        pose.translation.y,
        pose.rotation.angle(),
    ]
}

/// `angle` wrapped into (-pi, pi].
pub(crate) fn wrap_angle(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let a = (angle + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if a <= -std::f64::consts::PI {
        a + two_pi
    } else {
        a
    }
}

/// Fails with [`EvalError::NonFinite`] naming the first pose holding NaN or infinity.
pub(crate) fn check_finite(poses: &[Pose2], what: &'static str) -> Result<()> {
    match poses.iter().position(|p| {
        !(p.translation.x.is_finite()
            && p.translation.y.is_finite()
            && p.rotation.re.is_finite()
            && p.rotation.im.is_finite())
    }) {
        Some(index) => Err(EvalError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Fails with [`EvalError::LengthMismatch`] unless both slices have the same length.
pub(crate) fn check_same_len<A, B>(gt: &[A], est: &[B], what: &'static str) -> Result<()> {
    if gt.len() != est.len() {
        return Err(EvalError::LengthMismatch {
            what,
            gt: gt.len(),
            est: est.len(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5 - 4.0 * PI) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn compose_chains_in_time_order() {
        let step = Pose2::new(nalgebra::Vector2::new(1.0, 0.0), PI / 2.0);
        let abs = compose(&[step, step]);
        assert_eq!(abs.len(), 3);
        // after two steps: forward 1, turn right 90 deg, forward 1 along +y
        assert!((abs[2].translation.vector - nalgebra::Vector2::new(1.0, 1.0)).norm() < 1e-12);
        assert!((abs[2].rotation.angle() - PI).abs() < 1e-12);
    }
}
