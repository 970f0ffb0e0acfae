//! Messages between the caller's thread and the background threads.

use std::sync::Arc;

use radar_io::{PolarScan, Pose2, TimestampUs};

use crate::keyframes::KeyframeEdge;
use crate::types::{LoopClosure, Rejection};
use crate::SlamError;

/// Caller -> loop-detection thread: a new keyframe.
pub(crate) struct KeyframeJob {
    pub keyframe: usize,
    pub frame: usize,
    pub radar_timestamp: TimestampUs,
    pub timestamp: TimestampUs,
    /// Odometry edge from the previous keyframe (`None` for keyframe 0).
    pub edge: Option<KeyframeEdge>,
    /// The scan to describe; `None` when the query was dropped (queue full).
    pub scan: Option<PolarScan>,
    /// Body twist the scan was swept at (see [`crate::PlaceRecognition::describe`]).
    pub twist: [f64; 3],
    /// The caller's best pose of the keyframe when it was submitted (deterministic in
    /// deterministic mode).
    pub estimate: Pose2,
    /// Odometry path length up to the keyframe, metres.
    pub path_m: f64,
}

/// Loop-detection thread -> graph thread: a keyframe with the closures found for it.
pub(crate) struct GraphJob {
    pub keyframe: usize,
    pub edge: Option<KeyframeEdge>,
    pub queried: bool,
    pub candidates: usize,
    pub closures: Vec<LoopClosure>,
    pub rejected: Vec<(LoopClosure, Rejection)>,
    pub detection_s: f64,
    pub error: Option<SlamError>,
}

impl GraphJob {
    pub(crate) fn failed(job: KeyframeJob, error: SlamError) -> Self {
        GraphJob {
            keyframe: job.keyframe,
            edge: job.edge,
            queried: false,
            candidates: 0,
            closures: Vec::new(),
            rejected: Vec::new(),
            detection_s: 0.0,
            error: Some(error),
        }
    }
}

/// Graph thread -> caller: the state after a keyframe (or, in real-time mode, a batch).
pub(crate) struct GraphResult {
    /// The last keyframe this result includes.
    pub through_keyframe: usize,
    /// Optimised poses of keyframes `0..=through_keyframe`, when this step re-optimised.
    pub poses: Option<Arc<Vec<Pose2>>>,
    /// Closures accepted in this step.
    pub accepted: Vec<LoopClosure>,
    /// Candidates rejected in this step (any check).
    pub rejected: Vec<(LoopClosure, Rejection)>,
    /// Keyframes of this step whose query ran / candidates registered.
    pub queries: usize,
    pub candidates: usize,
    pub detection_s: f64,
    pub optimisation_s: f64,
    pub optimisations: usize,
    pub error: Option<SlamError>,
}
