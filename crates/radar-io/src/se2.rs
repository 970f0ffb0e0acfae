//! SE(2) vocabulary shared by all crates.
//!
//! Frames: x forward, y right (z down); yaw positive turns x towards y (a right turn).
//! `T_a_b` is the pose of frame b in frame a: `p_a = T_a_b * p_b`.

use nalgebra::{Isometry2, Matrix3};

/// UNIX time in microseconds.
pub type TimestampUs = i64;

/// A rigid SE(2) transform, metres and radians (`T_a_b`: pose of b in a).
pub type Pose2 = Isometry2<f64>;

/// The scan mid-time used by the ground truth: `ceil((first_row + last_row) / 2)`, in us.
pub fn mid_timestamp(first_row: TimestampUs, last_row: TimestampUs) -> TimestampUs {
    let sum = first_row + last_row;
    sum.div_euclid(2) + sum.rem_euclid(2)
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
    }
}
