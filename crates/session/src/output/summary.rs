//! `summary.json`: counts, timings and metrics of a run.

use std::collections::BTreeMap;
use std::path::Path;

use radar_slam::SlamStats;
use serde::Serialize;

use super::metrics::Metrics;

/// A scan that was not used, and why.
#[derive(Debug, Clone, Serialize)]
pub struct SkippedScan {
    /// Index in the dataset.
    pub index: usize,
    /// PNG name (first-row timestamp, us).
    pub radar_timestamp: i64,
    /// What was wrong.
    pub reason: String,
}

/// Everything `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The dataset folder.
    pub dataset: String,
    /// Scans in the dataset.
    pub scans_in_dataset: usize,
    /// Scans processed by the pipeline.
    pub scans_processed: usize,
    /// Scans a shared-memory publisher sent that this run never received (it fell behind
    /// a `DropOldest` source); 0 for a folder.
    pub scans_dropped: usize,
    /// Scans skipped (unreadable, corrupt or rejected), with reasons.
    pub scans_skipped: Vec<SkippedScan>,
    /// True when the run was stopped early (Ctrl-C or too many skipped scans).
    pub interrupted: bool,
    /// Why it stopped early, when it did.
    pub stop_reason: Option<String>,
    /// Wall-clock time of the processing loop and the final optimisation, seconds.
    pub wall_s: f64,
    /// Scans processed per second of wall-clock time (decode included).
    pub scans_per_s: f64,
    /// Pipeline counters and timings.
    pub slam: SlamStats,
    /// Accepted loop closures.
    pub loop_closures: usize,
    /// Messages per MCAP topic.
    pub mcap_messages: BTreeMap<String, u64>,
    /// Path length of the optimised trajectory, metres.
    pub path_length_m: f64,
    /// Metrics of the odometry against gt (absent without gt).
    pub odometry_metrics: Option<Metrics>,
    /// Metrics of the optimised trajectory against gt (absent without gt).
    pub optimised_metrics: Option<Metrics>,
    /// Health of the odometry estimates (one per scan after the first): counts per verdict
    /// and reason, and the scans not `ok`.
    pub odometry_health: super::odometry_csv::HealthCounts,
    /// Files written, relative to the output folder.
    pub outputs: Vec<String>,
}

/// Writes `summary.json` atomically.
pub fn write(path: &Path, summary: &Summary) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(summary)? + "\n";
    radar_io::polar::write_atomically(path, text.as_bytes())?;
    Ok(())
}

/// The result lines `radar-slam run` prints on stdout: counts and timing, then the metrics
/// (or that there is no ground truth).
pub fn result_lines(s: &Summary) -> Vec<String> {
    let mut lines = vec![format!(
        "{} of {} scans processed in {:.1} s ({:.1} scans/s), {} skipped, {} keyframes, {} loop closures{}",
        s.scans_processed,
        s.scans_in_dataset,
        s.wall_s,
        s.scans_per_s,
        s.scans_skipped.len(),
        s.slam.keyframes,
        s.loop_closures,
        if s.interrupted { " (stopped early)" } else { "" }
    )];
    for (name, m) in [
        ("odometry ", &s.odometry_metrics),
        ("optimised", &s.optimised_metrics),
    ] {
        if let Some(m) = m {
            lines.push(super::metrics::line(name, m));
        }
    }
    if s.odometry_metrics.is_none() {
        lines.push("no ground truth: metrics not computed".into());
    }
    lines
}
