//! SE(2) vocabulary shared by all crates.
//!
//! Frames: x forward, y right (z down); yaw positive turns x towards y (a right turn).
//! `T_a_b` is the pose of frame b in frame a: `p_a = T_a_b * p_b`.

use nalgebra::{Isometry2, Matrix3, Vector2};

/// UNIX time in microseconds.
pub type TimestampUs = i64;

/// A rigid SE(2) transform, metres and radians (`T_a_b`: pose of b in a).
pub type Pose2 = Isometry2<f64>;

/// The scan mid-time used by the ground truth: `ceil((first_row + last_row) / 2)`, in us.
pub fn mid_timestamp(first_row: TimestampUs, last_row: TimestampUs) -> TimestampUs {
    // in i128: the sum of two i64 may overflow, the rounded-up half never does
    let sum = first_row as i128 + last_row as i128;
    (sum.div_euclid(2) + sum.rem_euclid(2)) as i64
}

/// A relative pose between two consecutive scans, as in `gt/radar_odometry.csv`.
///
/// `source` is the later scan k, `destination` the earlier scan k-1, and `pose` is
/// `T_{k-1,k}`: the pose of the later scan's frame in the earlier scan's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativePose {
    /// Mid-time of the later scan (us).
    pub source_timestamp: TimestampUs,
    /// Mid-time of the earlier scan (us).
    pub destination_timestamp: TimestampUs,
    /// First-row timestamp (PNG name) of the later scan (us).
    pub source_radar_timestamp: TimestampUs,
    /// First-row timestamp (PNG name) of the earlier scan (us).
    pub destination_radar_timestamp: TimestampUs,
    /// `T_{k-1,k}`, metres and radians.
    pub pose: Pose2,
    /// Covariance of (x, y, yaw) of `pose`, metres and radians, when known.
    pub covariance: Option<Matrix3<f64>>,
}

/// An absolute pose at a time, e.g. `T_0_k` of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose {
    /// First-row timestamp (PNG name) of the scan this pose belongs to (us).
    pub radar_timestamp: TimestampUs,
    /// Scan mid-time (us).
    pub timestamp: TimestampUs,
    /// The pose, metres and radians.
    pub pose: Pose2,
    /// Covariance of (x, y, yaw), when known.
    pub covariance: Option<Matrix3<f64>>,
}

/// Builds a pose from (x, y, yaw): translation in metres, yaw in radians (positive turns x
/// towards y). `p_a = R(yaw) * p_b + [x, y]` for the returned `T_a_b`.
pub fn pose_from_xyyaw(x: f64, y: f64, yaw: f64) -> Pose2 {
    Isometry2::new(Vector2::new(x, y), yaw)
}

/// The (x, y, yaw) of a pose: metres, metres, radians with yaw in `(-pi, pi]`.
pub fn pose_to_xyyaw(pose: &Pose2) -> [f64; 3] {
    [
        pose.translation.vector.x,
        pose.translation.vector.y,
        pose.rotation.angle(),
    ]
}

/// Chains relative poses `T_{k-1,k}` in time order into absolute poses `T_0_k`.
///
/// The result has `relative.len() + 1` poses; the first is the identity (scan 0), and
/// `T_0_k = T_0_{k-1} * T_{k-1,k}` (DESIGN.md section 2). No check is made that the
/// relative poses form a chain (each destination the previous source); see
/// [`crate::gt::chain_breaks`] for that.
pub fn compose(relative: &[RelativePose]) -> Vec<Pose2> {
    let mut out = Vec::with_capacity(relative.len() + 1);
    let mut current = Pose2::identity();
    out.push(current);
    for r in relative {
        current *= r.pose;
        out.push(current);
    }
    out
}

/// Length of the path through the positions of `poses`, metres (sum of the straight-line
/// distances between consecutive translations).
pub fn path_length(poses: &[Pose2]) -> f64 {
    poses
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mid_timestamp_rounds_up_like_the_gt() {
        // scan 1547131046353776 of the tiny set: first/last rows from golden/scans_summary.csv
        assert_eq!(
            mid_timestamp(1547131046353776, 1547131046606292),
            1547131046480034
        );
        assert_eq!(mid_timestamp(1, 2), 2);
        assert_eq!(mid_timestamp(2, 2), 2);
        assert_eq!(mid_timestamp(-3, 0), -1);
        assert_eq!(mid_timestamp(i64::MAX, i64::MAX), i64::MAX);
        assert_eq!(mid_timestamp(i64::MIN, i64::MIN), i64::MIN);
        assert_eq!(mid_timestamp(i64::MAX - 1, i64::MAX), i64::MAX);
    }

    fn rel(x: f64, y: f64, yaw: f64) -> RelativePose {
        RelativePose {
            source_timestamp: 0,
            destination_timestamp: 0,
            source_radar_timestamp: 0,
            destination_radar_timestamp: 0,
            pose: pose_from_xyyaw(x, y, yaw),
            covariance: None,
        }
    }

    #[test]
    fn xyyaw_round_trips_and_follows_the_gt_convention() {
        let p = pose_from_xyyaw(2.40255, -0.022744, -0.011546);
        let [x, y, yaw] = pose_to_xyyaw(&p);
        assert!((x - 2.40255).abs() < 1e-15 && (y + 0.022744).abs() < 1e-15);
        assert!((yaw + 0.011546).abs() < 1e-15);
        // p_dst = R(yaw) p_src + t: a point 1 m ahead of the later scan, yaw = +90 deg (right turn)
        let q = pose_from_xyyaw(1.0, 0.0, std::f64::consts::FRAC_PI_2)
            * nalgebra::Point2::new(1.0, 0.0);
        assert!((q.x - 1.0).abs() < 1e-12 && (q.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn compose_chains_in_time_order() {
        // forward 1 m, turn right 90 deg, forward 1 m: ends at (1, 1) heading +y
        let poses = compose(&[
            rel(1.0, 0.0, std::f64::consts::FRAC_PI_2),
            rel(1.0, 0.0, 0.0),
        ]);
        assert_eq!(poses.len(), 3);
        assert_eq!(poses[0], Pose2::identity());
        let [x, y, yaw] = pose_to_xyyaw(&poses[2]);
        assert!(
            (x - 1.0).abs() < 1e-12 && (y - 1.0).abs() < 1e-12,
            "{x} {y}"
        );
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((path_length(&poses) - 2.0).abs() < 1e-12);
        assert_eq!(compose(&[]), vec![Pose2::identity()]);
    }
}
