//! Where a session takes its scans from: the [`ScanSource`] trait and the dataset folder
//! source. Other sources (the CLI's iceoryx2 stream, a Python iterator) implement the trait.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use radar_io::dataset::{Dataset, ScanStream, StreamOptions};
use radar_io::{PolarScan, Pose2, RelativePose};

use crate::error::{Result, SessionError};

/// One item of a scan source: where it is in the stream and the scan, or why it is unusable
/// (the session skips it under its skip policy).
pub struct SourceItem {
    /// Dataset index, or the publisher's sequence number.
    pub index: usize,
    /// The scan's radar timestamp (first row), UNIX us; 0 when unknown.
    pub radar_timestamp: i64,
    /// The decoded scan, or why it could not be read.
    pub scan: std::result::Result<PolarScan, String>,
}

/// Why a source cannot go on: the session stops, keeping the outputs for what it processed,
/// and reports this as the run's failure.
pub struct SourceFailed(pub String);

/// What a source says about itself once the session has stopped reading it.
#[derive(Debug, Clone, Default)]
pub struct SourceEnd {
    /// Scans the input held (a folder's length; received + dropped for a stream).
    pub scans_in_input: usize,
    /// Scans the input sent that the session never received.
    pub scans_dropped: usize,
    /// A line for stdout after the results (e.g. a stream's counts), if any.
    pub line: Option<String>,
}

/// A stream of scans for a [`crate::Session`].
pub trait ScanSource {
    /// The next scan; `None` at the end, `Some(Err)` when the source failed for good.
    fn next_item(&mut self) -> Option<std::result::Result<SourceItem, SourceFailed>>;
    /// Scans expected (for the progress bar), 0 when unknown.
    fn expected_scans(&self) -> usize;
    /// Ground truth `T_{k-1,k}` for the metrics, when the source has it.
    fn ground_truth(&self) -> Option<&[RelativePose]>;
    /// Absolute gt pose of every scan, by radar timestamp (for the plot); empty without gt.
    fn gt_by_timestamp(&self) -> HashMap<i64, Pose2>;
    /// Short name for titles (the folder's name, the service's).
    fn name(&self) -> String;
    /// What `summary.json` calls the input (`dataset`).
    fn description(&self) -> String;
    /// Lines for stderr when the session starts (dataset problems, waiting for a stream).
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
    /// Called once after the last item was read.
    fn end(&mut self) -> SourceEnd;
}

/// A dataset folder (any layout [`Dataset::open`] detects), decoded ahead on worker threads.
pub struct FolderSource {
    dir: PathBuf,
    dataset: Dataset,
    stream: ScanStream,
    expected: usize,
}

impl FolderSource {
    /// Opens `dir` and starts decoding its first `max_scans` scans (all by default) on
    /// `decode_threads` threads. A folder without scans is an error naming it.
    pub fn open(dir: &Path, max_scans: Option<usize>, decode_threads: usize) -> Result<Self> {
        let dataset = Dataset::open(dir)?;
        if dataset.is_empty() {
            return Err(SessionError::NoScans(dir.to_path_buf()));
        }
        let expected = max_scans
            .map(|m| m.min(dataset.len()))
            .unwrap_or(dataset.len());
        let stream = dataset.stream(StreamOptions {
            threads: decode_threads,
            end: Some(expected),
            ..Default::default()
        });
        Ok(FolderSource {
            dir: dir.to_path_buf(),
            dataset,
            stream,
            expected,
        })
    }

    /// The opened dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
    }
}

impl ScanSource for FolderSource {
    fn next_item(&mut self) -> Option<std::result::Result<SourceItem, SourceFailed>> {
        let (index, decoded) = self.stream.next()?;
        Some(Ok(SourceItem {
            index,
            radar_timestamp: self.dataset.scans()[index].radar_timestamp,
            scan: decoded.map_err(|e| e.to_string()),
        }))
    }

    fn expected_scans(&self) -> usize {
        self.expected
    }

    fn ground_truth(&self) -> Option<&[RelativePose]> {
        self.dataset.ground_truth()
    }

    fn gt_by_timestamp(&self) -> HashMap<i64, Pose2> {
        self.dataset
            .gt_trajectory()
            .iter()
            .map(|p| (p.radar_timestamp, p.pose))
            .collect()
    }

    fn name(&self) -> String {
        self.dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    fn description(&self) -> String {
        self.dir.display().to_string()
    }

    fn notes(&self) -> Vec<String> {
        self.dataset
            .problems()
            .iter()
            .map(|p| p.to_string())
            .collect()
    }

    fn end(&mut self) -> SourceEnd {
        SourceEnd {
            scans_in_input: self.dataset.len(),
            ..Default::default()
        }
    }
}

/// Absolute gt poses by radar timestamp from relative rows chained in order (one contiguous
/// chain, the first row's destination scan at the origin): for a source whose gt is a bare
/// `gt/radar_odometry.csv`.
pub fn chain_ground_truth(gt: &[RelativePose]) -> HashMap<i64, Pose2> {
    if gt.is_empty() {
        return HashMap::new();
    }
    let stamps = std::iter::once(gt[0].destination_radar_timestamp)
        .chain(gt.iter().map(|r| r.source_radar_timestamp));
    stamps.zip(radar_io::se2::compose(gt)).collect()
}
