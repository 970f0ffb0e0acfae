//! The iceoryx2 side of `radar-slam run`: scans from a shared-memory service
//! ([`SharedSource`], `--scans-from`) and poses out to one ([`PublisherSink`], `--publish`).

use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use radar_io::{Pose2, RelativePose, StampedPose};
use radar_session::output::progress::Progress;
use radar_session::{
    FinishEvent, ScanEvent, ScanSource, Sink, SinkOutcome, SourceEnd, SourceFailed, SourceItem,
};

/// Scans from an iceoryx2 scan service (radar-ipc `ScanPublisher`), until the publisher's
/// end-of-stream marker, the publisher leaving, the idle timeout or the stop flag.
pub struct SharedSource {
    stream: radar_ipc::ScanStream,
    ground_truth: Option<Vec<RelativePose>>,
}

impl SharedSource {
    /// Subscribes to `service`; `ground_truth` (gt/radar_odometry.csv format) gives the
    /// metrics and the plot; `idle_timeout` ends the stream after that long without a scan
    /// (also while waiting for the service).
    pub fn new(
        service: &str,
        ground_truth: Option<&Path>,
        idle_timeout: Option<Duration>,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<Self> {
        let ground_truth = ground_truth
            .map(|csv| radar_io::gt::read_odometry_csv(csv).context("--gt"))
            .transpose()?;
        let config = radar_ipc::ScanStreamConfig {
            connect_timeout: idle_timeout,
            idle_timeout,
            ..Default::default()
        };
        let stream = radar_ipc::ScanStream::new(service, config)
            .with_context(|| format!("--scans-from {service}"))?
            .stop_when(move || stop.load(Ordering::SeqCst));
        Ok(SharedSource {
            stream,
            ground_truth,
        })
    }
}

impl ScanSource for SharedSource {
    fn next_item(&mut self) -> Option<Result<SourceItem, SourceFailed>> {
        let stream = &mut self.stream;
        let next = stream.next()?;
        let index = stream.received() as usize + stream.dropped() as usize;
        Some(match next {
            Ok(r) => Ok(SourceItem {
                index: r.sequence as usize,
                radar_timestamp: r.scan.first_timestamp(),
                scan: Ok(r.scan),
            }),
            // A malformed message: skipped, the stream goes on.
            Err(e) if stream.end().is_none() => Ok(SourceItem {
                index,
                radar_timestamp: 0,
                scan: Err(e.to_string()),
            }),
            Err(e) => Err(SourceFailed(format!(
                "--scans-from {}: {e}",
                stream.service()
            ))),
        })
    }

    /// Unknown length: the progress shows the count only.
    fn expected_scans(&self) -> usize {
        0
    }

    fn ground_truth(&self) -> Option<&[RelativePose]> {
        self.ground_truth.as_deref()
    }

    fn gt_by_timestamp(&self) -> HashMap<i64, Pose2> {
        radar_session::source::chain_ground_truth(self.ground_truth.as_deref().unwrap_or(&[]))
    }

    fn name(&self) -> String {
        self.stream.service().to_string()
    }

    fn description(&self) -> String {
        format!("iceoryx2:{}", self.stream.service())
    }

    fn notes(&self) -> Vec<String> {
        vec![format!(
            "waiting for scans on {} ...",
            self.stream.service()
        )]
    }

    /// What the stream says about itself; disconnecting lets a blocked replayer go on.
    fn end(&mut self) -> SourceEnd {
        let stream = &self.stream;
        let ended = match stream.end() {
            Some(end) => end.to_string(),
            None => "stopped at --max-scans".to_string(),
        };
        SourceEnd {
            scans_in_input: (stream.received() + stream.dropped()) as usize,
            scans_dropped: stream.dropped() as usize,
            line: Some(format!(
                "scans from {}: {} received, {} dropped (published but never received), ended: {ended}",
                stream.service(),
                stream.received(),
                stream.dropped()
            )),
        }
    }
}

/// Publishes poses over shared memory (`--publish`); a failure is reported once and
/// publishing stops, the run goes on (a slow or absent subscriber never blocks: see
/// radar-ipc). Measures its own cost, which it reports next to the run's wall time.
pub struct PublisherSink {
    inner: Option<Arc<radar_ipc::PosePublisher>>,
    /// After an optimisation, republish every corrected pose at most every this many scans.
    corrections_every: usize,
    corrections_dirty: bool,
    /// Poses published.
    sent: u64,
    /// Time spent in `publish`.
    spent: Duration,
}

impl PublisherSink {
    /// Publishes on `publisher` (shared with the prior-map localiser of `--map`).
    pub fn new(publisher: Arc<radar_ipc::PosePublisher>, corrections_every: usize) -> Self {
        PublisherSink {
            inner: Some(publisher),
            corrections_every: corrections_every.max(1),
            corrections_dirty: false,
            sent: 0,
            spent: Duration::ZERO,
        }
    }

    fn publish(&mut self, kind: radar_ipc::PoseKind, pose: &StampedPose, progress: &Progress) {
        if let Some(p) = &self.inner {
            let start = Instant::now();
            let sent = p.publish(kind, pose);
            self.spent += start.elapsed();
            match sent {
                Ok(_) => self.sent += 1,
                Err(e) => {
                    progress.println(&format!("pose publishing stopped: {e}"));
                    self.inner = None;
                }
            }
        }
    }
}

impl Sink for PublisherSink {
    fn scan(&mut self, event: &ScanEvent) -> radar_session::Result<()> {
        if self.inner.is_none() {
            return Ok(());
        }
        let (update, progress) = (event.update, event.progress);
        let stamped = |pose| StampedPose {
            radar_timestamp: update.radar_timestamp,
            timestamp: update.timestamp,
            pose,
            covariance: None,
        };
        let odo = StampedPose {
            covariance: update.odometry.and_then(|o| o.covariance),
            ..stamped(update.odometry_pose)
        };
        self.publish(radar_ipc::PoseKind::Odometry, &odo, progress);
        self.publish(
            radar_ipc::PoseKind::Optimised,
            &stamped(update.pose),
            progress,
        );
        // After an optimisation, every corrected pose is published again (at most every
        // `output.publish_corrections_every_scans` scans).
        self.corrections_dirty |= update.trajectory_updated;
        if self.corrections_dirty && update.frame % self.corrections_every == 0 {
            for p in event.slam.trajectory() {
                self.publish(radar_ipc::PoseKind::Optimised, &p, progress);
            }
            self.corrections_dirty = false;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>, event: &FinishEvent) -> radar_session::Result<SinkOutcome> {
        for p in &event.result.trajectory {
            self.publish(radar_ipc::PoseKind::Optimised, p, event.progress);
        }
        let lines = (self.sent > 0)
            .then(|| {
                let spent = self.spent.as_secs_f64();
                format!(
                    "published {} poses: {:.2} us/pose, {:.4} % of the run's wall time",
                    self.sent,
                    spent * 1e6 / self.sent as f64,
                    100.0 * spent / event.wall_s.max(1e-9)
                )
            })
            .into_iter()
            .collect();
        Ok(SinkOutcome {
            lines,
            ..Default::default()
        })
    }
}
