//! What the pipeline hands back: per-scan updates, loop closures, the final result.

use nalgebra::Matrix3;
use radar_io::{Pose2, RelativePose, StampedPose, TimestampUs};
use serde::Serialize;

/// A metric loop closure between two keyframes, found by place recognition and registration.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopClosure {
    /// Keyframe index of the current (later) scan.
    pub query_keyframe: usize,
    /// Keyframe index of the earlier scan it was matched to.
    pub match_keyframe: usize,
    /// Scan index (0-based, in processing order) of the query keyframe.
    pub query_frame: usize,
    /// Scan index of the matched keyframe.
    pub match_frame: usize,
    /// First-row timestamp (PNG name) of the query scan, us.
    pub query_radar_timestamp: TimestampUs,
    /// First-row timestamp of the matched scan, us.
    pub match_radar_timestamp: TimestampUs,
    /// `T_match_query`: the query keyframe's pose in the matched keyframe's frame, metres and
    /// radians (any rotation: revisits in the opposite direction are found too).
    pub pose: Pose2,
    /// Covariance of `pose`'s (x, y, yaw), metres and radians.
    pub covariance: Matrix3<f64>,
    /// Cosine similarity of the two place embeddings, in [-1, 1].
    pub similarity: f32,
    /// Registration support: summed inlier weight (for keypoints, the soft inlier count).
    pub inlier_weight: f64,
    /// Registration residual, metres (RMS over inliers).
    pub residual_m: f64,
    /// `T_match_query` as dead-reckoned odometry alone predicts it (chained keyframe edges),
    /// metres and radians: how far the closure corrects the odometry.
    pub odometry_prediction: Pose2,
    /// Odometry path length between the two keyframes, metres.
    pub path_between_m: f64,
}

/// Why a loop-closure candidate was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// Registration found too little support or too large a residual.
    Geometry,
    /// The registered offset is farther than the radar could overlap (`max_offset_m`), or a
    /// weak registration's farther than `weak_max_offset_m`.
    Distance,
    /// After optimisation the closure disagrees with the rest of the graph (chi-square test).
    Consistency,
}

/// The result of feeding one scan to [`crate::Slam::process`].
#[derive(Debug, Clone)]
pub struct Update {
    /// 0-based index of this scan among the scans the pipeline accepted.
    pub frame: usize,
    /// First-row timestamp (PNG name), us.
    pub radar_timestamp: TimestampUs,
    /// Scan mid-time, us.
    pub timestamp: TimestampUs,
    /// `T_{k-1,k}` from odometry with its covariance (gt convention); `None` for the first scan.
    pub odometry: Option<RelativePose>,
    /// Body twist `(vx, vy, omega)` over the scan's sweep (its odometry increment over the
    /// time since the previous scan): m/s, m/s, rad/s, sensor frame; zeros for the first scan.
    pub twist: [f64; 3],
    /// Dead-reckoned pose `T_0_k` (odometry chained from the first scan).
    pub odometry_pose: Pose2,
    /// How far the odometry estimate can be trusted, and why (`None` when the odometry
    /// does not judge its estimates). An unusable scan (blank, saturated, frozen, too few
    /// returns) is never a keyframe; a usable scan whose match failed with the covariance of
    /// a lost track (a kidnap) always is, so that a loop closure can re-localise it.
    pub health: Option<radar_odom::FrameHealth>,
    /// The current best (optimised) pose `T_map_k`, map frame = the first scan's frame.
    pub pose: Pose2,
    /// The keyframe index when this scan became a keyframe.
    pub keyframe: Option<usize>,
    /// Loop closures whose optimisation was applied at this scan (accepted ones only).
    pub loop_closures: Vec<LoopClosure>,
    /// True when a new optimisation result was applied at this scan: earlier poses of
    /// [`crate::Slam::trajectory`] may have moved.
    pub trajectory_updated: bool,
}

/// Counters and timings of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SlamStats {
    /// Scans accepted by `process`.
    pub scans: usize,
    /// Keyframes (pose-graph nodes).
    pub keyframes: usize,
    /// Keyframes queried for loop closures.
    pub loop_queries: usize,
    /// Keyframes whose loop query was skipped because the loop-detection queue was full
    /// (only when `threading.deterministic = false`).
    pub loop_queries_dropped: usize,
    /// Candidates returned by the place index and registered.
    pub loop_candidates: usize,
    /// Closures accepted into the graph (after every check).
    pub loop_closures_accepted: usize,
    /// Candidates rejected by the geometric checks.
    pub loop_rejected_geometry: usize,
    /// Candidates rejected because the registered offset was too far.
    pub loop_rejected_distance: usize,
    /// Closures removed again by the graph consistency check.
    pub loop_rejected_consistency: usize,
    /// Pose-graph optimisations run.
    pub optimisations: usize,
    /// Total odometry time on the caller's thread, seconds.
    pub odometry_s: f64,
    /// Total place-description + candidate registration time (background), seconds.
    pub loop_detection_s: f64,
    /// Total optimisation time (background), seconds.
    pub optimisation_s: f64,
    /// Total time `process` waited for background results (deterministic mode), seconds.
    pub waited_s: f64,
}

/// Everything a finished run produced.
#[derive(Debug, Clone)]
pub struct SlamResult {
    /// Odometry relative poses `T_{k-1,k}` with covariance, one per scan after the first.
    pub odometry: Vec<RelativePose>,
    /// Dead-reckoned trajectory `T_0_k`, one per scan.
    pub odometry_trajectory: Vec<StampedPose>,
    /// Final optimised trajectory `T_map_k`, one per scan.
    pub trajectory: Vec<StampedPose>,
    /// Final optimised keyframe poses, one per keyframe, with the scan index of each.
    pub keyframes: Vec<(usize, Pose2)>,
    /// Accepted loop closures, in the order they were found.
    pub loop_closures: Vec<LoopClosure>,
    /// Candidates that were rejected, with why.
    pub rejected_closures: Vec<(LoopClosure, Rejection)>,
    /// Counters and timings.
    pub stats: SlamStats,
}
