//! What a session writes its results into: the [`Sink`] trait and the events it sees.
//!
//! A sink sees every decoded scan before the pipeline takes it, every pipeline update after,
//! and the final optimised result at the end. The standard outputs of `radar-slam run` are
//! sinks ([`crate::sinks`]); so are the CLI's pose publisher and, for the map work, a map
//! writer (it collects keyframes in [`Sink::scan`] when `update.keyframe` is set and writes
//! the map from [`FinishEvent::result`], whose keyframe poses are optimised).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use radar_io::{PolarScan, Pose2, RelativePose};
use radar_slam::{Slam, SlamResult, Update};

use crate::error::Result;
use crate::output::progress::Progress;

/// One scan the pipeline processed.
pub struct ScanEvent<'a> {
    /// Dataset index (or stream sequence number) of the scan.
    pub index: usize,
    /// What the pipeline made of it.
    pub update: &'a Update,
    /// The pipeline after the update (live trajectory, keypoints, loop closures).
    pub slam: &'a Slam,
    /// For lines on stderr that must not break the progress bar.
    pub progress: &'a Progress,
}

/// The end of a session: the pipeline has finished and optimised.
pub struct FinishEvent<'a> {
    /// The output folder (it exists).
    pub output: &'a Path,
    /// The final result: optimised trajectory, keyframes, closures, odometry.
    pub result: &'a SlamResult,
    /// Ground truth `T_{k-1,k}`, when the source has it.
    pub ground_truth: Option<&'a [RelativePose]>,
    /// Absolute gt pose of every scan by radar timestamp (empty without gt).
    pub gt_by_timestamp: &'a HashMap<i64, Pose2>,
    /// The source's short name (for titles).
    pub input_name: &'a str,
    /// Mid-time of the last processed scan, UNIX us (0 when none was processed).
    pub last_time_us: i64,
    /// Wall-clock seconds of the processing loop and the final optimisation.
    pub wall_s: f64,
    /// For lines on stderr.
    pub progress: &'a Progress,
}

/// What a sink produced.
#[derive(Debug, Clone, Default)]
pub struct SinkOutcome {
    /// Files written, relative to the output folder (listed in `summary.json` in the order
    /// the sinks were added).
    pub files: Vec<String>,
    /// Messages per topic (the MCAP's counts, `summary.json` `mcap_messages`).
    pub messages: BTreeMap<String, u64>,
    /// Lines for stdout after the results.
    pub lines: Vec<String>,
}

/// An output of a session. Every method but [`finish`](Sink::finish) has a default that does
/// nothing.
pub trait Sink {
    /// A scan was decoded and is about to go into the pipeline.
    fn decoded(&mut self, _index: usize, _scan: &PolarScan) {}
    /// The pipeline processed a scan. An error stops the session.
    fn scan(&mut self, _event: &ScanEvent) -> Result<()> {
        Ok(())
    }
    /// The session ended (normally, interrupted, or stopped by too many bad scans): write
    /// what is left and say what was written.
    fn finish(self: Box<Self>, event: &FinishEvent) -> Result<SinkOutcome>;
}
