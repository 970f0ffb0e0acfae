//! Odometry alone over a dataset (`radar-slam odometry`): one front end, scans in, relative
//! poses out, written row by row as a gt-format CSV with covariance and health columns.
//! The CLI's `odometry`, the Python package (`Odometry`, `odometry_file`) and its Ray batch
//! use this one loop, so their files are byte-identical.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::{PolarScan, RelativePose};
use radar_keypoints::{KeypointOdometry, KeypointOdometryConfig};
use radar_odom::{DenseOdometry, DenseOdometryConfig, FrameHealth, HealthReason};

use crate::output::odometry_csv::{HealthCounts, OdometryCsv};
use crate::output::progress::Progress;

/// Which odometry front end runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OdometryMethod {
    /// Masking-by-Moving dense FFT correlation (radar-odom).
    Dense,
    /// Keypoint detection, matching and weighted SVD (radar-keypoints).
    Keypoints,
}

impl std::str::FromStr for OdometryMethod {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> anyhow::Result<Self> {
        match s {
            "dense" => Ok(OdometryMethod::Dense),
            "keypoints" => Ok(OdometryMethod::Keypoints),
            other => anyhow::bail!("odometry method {other:?}: expected `dense` or `keypoints`"),
        }
    }
}

/// One of the odometry front ends, scans in, relative poses `T_{k-1,k}` out, each with a
/// health verdict.
pub enum FrontEnd {
    /// Dense odometry (its own health verdicts).
    Dense(Box<DenseOdometry>),
    /// Keypoint odometry (health from its failure / recovery counters).
    Keypoints(Box<KeypointOdometry>),
}

impl FrontEnd {
    /// The dense front end with `config`.
    pub fn dense(config: DenseOdometryConfig) -> anyhow::Result<Self> {
        Ok(FrontEnd::Dense(Box::new(DenseOdometry::new(config)?)))
    }

    /// The keypoint front end with `config`.
    pub fn keypoints(config: KeypointOdometryConfig) -> anyhow::Result<Self> {
        Ok(FrontEnd::Keypoints(Box::new(KeypointOdometry::new(
            config,
        )?)))
    }

    /// Which method this is.
    pub fn method(&self) -> OdometryMethod {
        match self {
            FrontEnd::Dense(_) => OdometryMethod::Dense,
            FrontEnd::Keypoints(_) => OdometryMethod::Keypoints,
        }
    }

    /// The relative pose of `scan` to the previous one (None for the first scan) and its
    /// health.
    pub fn process(
        &mut self,
        scan: &PolarScan,
    ) -> anyhow::Result<(Option<RelativePose>, Option<FrameHealth>)> {
        Ok(match self {
            FrontEnd::Dense(o) => (o.process(scan)?, o.last_health()),
            FrontEnd::Keypoints(o) => {
                let before = o.stats();
                let r = o.process(scan)?;
                let after = o.stats();
                let health = if after.failures > before.failures {
                    FrameHealth::failed(HealthReason::WeakPeak)
                } else if after.recoveries > before.recoveries {
                    FrameHealth::doubtful(HealthReason::Recovered)
                } else {
                    FrameHealth::OK
                };
                (r, Some(health))
            }
        })
    }
}

/// What an odometry run did (`odometry_file`'s dict in Python).
#[derive(Debug, Clone, serde::Serialize)]
pub struct OdometryReport {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// The CSV written.
    pub output: PathBuf,
    /// The front end.
    pub method: OdometryMethod,
    /// Scans in the dataset.
    pub scans: usize,
    /// Relative poses written (one per scan after the first readable one).
    pub poses: usize,
    /// Scans that could not be read (skipped, each reported).
    pub unreadable: usize,
    /// Scans the odometry returned an error for (skipped, each reported).
    pub failed: usize,
    /// Seconds of wall time for the whole loop (decoding included).
    pub wall_s: f64,
    /// Scans per second of wall time.
    pub scans_per_s: f64,
    /// Health verdicts and reasons over the run.
    pub health: HealthCounts,
    /// Stopped by the stop flag before the end of the dataset (the rows so far are written).
    pub interrupted: bool,
}

impl OdometryReport {
    /// The lines `radar-slam odometry` prints at the end.
    pub fn result_lines(&self) -> Vec<String> {
        let counts: Vec<String> = self
            .health
            .reasons
            .iter()
            .map(|(r, n)| format!("{r} {n}"))
            .collect();
        vec![
            format!(
                "{} scans, {} relative poses written to {}, {} unreadable, {} failed, \
                 {:.1} s ({:.1} scans/s)",
                self.scans,
                self.poses,
                self.output.display(),
                self.unreadable,
                self.failed,
                self.wall_s,
                self.scans_per_s
            ),
            format!("health: {}", counts.join(", ")),
        ]
    }
}

/// Runs `front` over every scan of the dataset at `dataset` and writes the relative poses
/// to `output` row by row (what is written stays written if a later scan fails). An
/// unreadable scan or a failed estimate is reported and skipped; a bad dataset folder or
/// an unwritable output is an error naming the path. When `stop` is raised (a Ctrl-C
/// handler) the run ends after the current scan with the file complete so far.
pub fn run_odometry(
    dataset: &Path,
    output: &Path,
    mut front: FrontEnd,
    quiet: bool,
    stop: Option<&AtomicBool>,
) -> anyhow::Result<OdometryReport> {
    let data = Dataset::open(dataset)?;
    let mut writer = OdometryCsv::create(output)?;
    let mut health = HealthCounts::default();
    let total = data.len();
    let mut progress = Progress::new(total, quiet);
    let started = Instant::now();
    let (mut poses, mut unreadable, mut failed) = (0usize, 0usize, 0usize);
    let mut interrupted = false;
    for (done, (i, scan)) in data.stream(StreamOptions::default()).enumerate() {
        if stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
            interrupted = true;
            break;
        }
        match scan {
            Err(e) => {
                unreadable += 1;
                progress.println(&format!("scan {i}: skipped: {e}"));
            }
            Ok(scan) => match front.process(&scan) {
                Ok((Some(rel), h)) => {
                    writer.write(&rel, h)?;
                    if let Some(h) = h {
                        health.add(rel.source_radar_timestamp, h);
                    }
                    poses += 1;
                }
                Ok((None, _)) => {}
                Err(e) => {
                    failed += 1;
                    progress.println(&format!("scan {i}: odometry failed: {e:#}"));
                }
            },
        }
        progress.update(done + 1, || format!("{poses} poses"));
    }
    progress.finish();
    writer.finish()?;
    let wall_s = started.elapsed().as_secs_f64();
    Ok(OdometryReport {
        dataset: dataset.to_path_buf(),
        output: output.to_path_buf(),
        method: front.method(),
        scans: total,
        poses,
        unreadable,
        failed,
        wall_s,
        scans_per_s: total as f64 / wall_s.max(1e-9),
        health,
        interrupted,
    })
}
