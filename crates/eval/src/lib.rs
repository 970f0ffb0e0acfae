//! Trajectory evaluation as in the literature (DESIGN.md section 4).
//!
//! - [`drift`]: KITTI odometry drift over 100..800 m segments, pooled (KITTI devkit) and as
//!   the mean of per-sequence averages (pyboreas); % and deg/100 m, deg/m.
//! - [`ate`]: absolute trajectory error after a closed-form SE(2) alignment (no scale).
//! - [`rpe`]: per-frame (relative pose) errors.
//! - [`uncertainty`]: mean Mahalanobis distance of per-frame errors (~3 when calibrated).
//! - [`place`]: place recognition recall@1 within 5 m, excluding the last 30 s, and precision.
//! - [`sequences`]: pairing an estimated odometry CSV with the ground truth by radar timestamps.
//! - [`evaluate`](mod@evaluate): all of the above in one serialisable report.
//!
//! Poses follow radar-io's conventions: `T_a_b` is the pose of frame b in frame a, metres and
//! radians, x forward, y right, yaw positive to the right.

pub mod ate;
pub mod drift;
pub mod error;
pub mod evaluate;
mod geometry;
pub mod place;
pub mod rpe;
pub mod sequences;
pub mod stats;
pub mod uncertainty;

pub use ate::{align_se2, ate, AteReport};
pub use drift::{kitti_drift, kitti_drift_sequences, DriftAverage, DriftOptions, DriftReport};
pub use error::{EvalError, Result};
pub use evaluate::{evaluate, EvalOptions, EvaluationReport, SequenceReport};
pub use place::{place_recognition, PlaceQuery, PlaceRecognitionOptions, PlaceRecognitionReport};
pub use rpe::{frame_errors, rpe, FrameError, RpeReport};
pub use sequences::{match_to_ground_truth, MatchedSequence, Matching};
pub use stats::Summary;
pub use uncertainty::{mean_mahalanobis, mean_mahalanobis_d2, MahalanobisReport};
