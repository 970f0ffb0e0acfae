//! Pairing an estimated odometry with the ground truth by radar timestamps.
//!
//! Both are lists of [`RelativePose`] `T_{k-1,k}` keyed by the scans' radar timestamps (PNG
//! names). An estimated row (destination d, source s) is matched to the ground truth between
//! the same scans: the gt row d -> s, or the composition of consecutive gt rows from d to s
//! when the estimate skips scans. Consecutive estimated rows (each one's destination is the
//! previous one's source) whose gt is found form one [`MatchedSequence`]; a gap in either
//! starts a new sequence.

use std::collections::HashMap;

use nalgebra::Matrix3;
use radar_io::{Pose2, RelativePose, TimestampUs};

use crate::geometry::compose;

/// At most this many consecutive gt rows are composed to span one estimated row.
pub const MAX_GT_ROWS_PER_ESTIMATE: usize = 64;

/// One unbroken run of estimated relative poses with their ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchedSequence {
    /// Radar timestamps (PNG names, us) of the frames 0..=n.
    pub radar_timestamps: Vec<TimestampUs>,
    /// Mid-times (us) of the frames 0..=n, as written in the estimate.
    pub timestamps: Vec<TimestampUs>,
    /// Ground-truth `T_{k-1,k}` for k = 1..=n.
    pub gt_relative: Vec<Pose2>,
    /// Estimated `T_{k-1,k}` for k = 1..=n.
    pub est_relative: Vec<Pose2>,
    /// Covariance of each estimated relative pose, when given.
    pub est_covariance: Vec<Option<Matrix3<f64>>>,
}

impl MatchedSequence {
    /// Number of frames (relative poses + 1).
    pub fn frames(&self) -> usize {
        self.radar_timestamps.len()
    }

    /// Ground-truth absolute poses `T_0_k`, k = 0..=n.
    pub fn gt_absolute(&self) -> Vec<Pose2> {
        compose(&self.gt_relative)
    }

    /// Estimated absolute poses `T_0_k`, k = 0..=n.
    pub fn est_absolute(&self) -> Vec<Pose2> {
        compose(&self.est_relative)
    }

    /// Whether any estimated relative pose has a covariance.
    pub fn has_covariance(&self) -> bool {
        self.est_covariance.iter().any(Option::is_some)
    }

    fn start(first: &RelativePose) -> Self {
        MatchedSequence {
            radar_timestamps: vec![first.destination_radar_timestamp],
            timestamps: vec![first.destination_timestamp],
            gt_relative: Vec::new(),
            est_relative: Vec::new(),
            est_covariance: Vec::new(),
        }
    }

    fn push(&mut self, est: &RelativePose, gt: Pose2) {
        self.radar_timestamps.push(est.source_radar_timestamp);
        self.timestamps.push(est.source_timestamp);
        self.gt_relative.push(gt);
        self.est_relative.push(est.pose);
        self.est_covariance.push(est.covariance);
    }
}

/// The outcome of [`match_to_ground_truth`].
#[derive(Debug, Clone, PartialEq)]
pub struct Matching {
    /// The matched runs, in the estimate's order.
    pub sequences: Vec<MatchedSequence>,
    /// Estimated rows for which no ground truth spans the same two scans.
    pub unmatched_estimates: usize,
}

/// Pairs `estimate` with `ground_truth` by radar timestamps (see the module doc).
pub fn match_to_ground_truth(ground_truth: &[RelativePose], estimate: &[RelativePose]) -> Matching {
    let mut by_destination: HashMap<TimestampUs, &RelativePose> = HashMap::new();
    for row in ground_truth {
        by_destination
            .entry(row.destination_radar_timestamp)
            .or_insert(row);
    }
    let gt_between = |from: TimestampUs, to: TimestampUs| -> Option<Pose2> {
        let mut pose = Pose2::identity();
        let mut at = from;
        for _ in 0..MAX_GT_ROWS_PER_ESTIMATE {
            let row = by_destination.get(&at)?;
            pose *= row.pose;
            at = row.source_radar_timestamp;
            if at == to {
                return Some(pose);
            }
            if at > to || at == row.destination_radar_timestamp {
                return None;
            }
        }
        None
    };

    let mut sequences = Vec::new();
    let mut current: Option<MatchedSequence> = None;
    let mut unmatched = 0;
    for row in estimate {
        let Some(gt) = gt_between(row.destination_radar_timestamp, row.source_radar_timestamp)
        else {
            unmatched += 1;
            sequences.extend(current.take());
            continue;
        };
        let continues = current
            .as_ref()
            .is_some_and(|s| s.radar_timestamps.last() == Some(&row.destination_radar_timestamp));
        if !continues {
            sequences.extend(current.take());
            current = Some(MatchedSequence::start(row));
        }
        if let Some(s) = current.as_mut() {
            s.push(row, gt);
        }
    }
    sequences.extend(current.take());
    Matching {
        sequences,
        unmatched_estimates: unmatched,
    }
}
