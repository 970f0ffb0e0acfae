//! Replaying a dataset folder into a scan service at real time or faster (issue 8).
//!
//! Pacing: scan k is due `(t_k - t_0) / speed` after the first (radar timestamps), so a
//! momentary stall is caught up instead of accumulating. Back-pressure is the publisher's
//! [`Overflow`](crate::Overflow) policy: with `Block` (what the replay example uses) a
//! consumer that cannot keep up slows the replay (counted in [`ReplayReport::late`]) and no
//! scan is dropped; with `DropOldest` the replay keeps time and the consumer loses its oldest
//! buffered scans ([`ScanStream::dropped`](crate::ScanStream::dropped) counts them). After the
//! last scan the replay sends the end-of-stream marker, so `radar-slam run --scans-from`
//! finishes and writes its outputs.

use std::time::{Duration, Instant};

use radar_io::Dataset;

use crate::error::{IpcError, Result};
use crate::scan::ScanPublisher;

/// How to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayOptions {
    /// Multiple of real time (scan k is sent `(t_k - t_0) / speed` after the first, from the
    /// radar timestamps); `f64::INFINITY` sends as fast as the consumer takes them. Default 1.
    pub speed: f64,
    /// Wait up to this long for a consumer before the first scan, so none is lost; `None`
    /// starts at once. Default 10 s.
    pub wait_for_subscriber: Option<Duration>,
    /// Replay at most this many scans (the first ones); `None` (the default): all.
    pub max_scans: Option<usize>,
    /// Send the end-of-stream marker after the last scan. Default true.
    pub end_of_stream: bool,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            speed: 1.0,
            wait_for_subscriber: Some(Duration::from_secs(10)),
            max_scans: None,
            end_of_stream: true,
        }
    }
}

/// What a replay did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayReport {
    /// Scans published.
    pub scans: usize,
    /// Wall-clock time from the first scan to the last, seconds.
    pub wall_s: f64,
    /// Recording time covered (last minus first radar timestamp), seconds.
    pub recording_s: f64,
    /// Scans delivered later than their due time by more than one scan period (the consumer
    /// or the decoder could not keep up with `speed`). Due times are absolute, so once the
    /// replay is behind, the following scans count until it has caught up. Always 0 at
    /// infinite speed.
    pub late: usize,
    /// The most any scan was delivered after its due time, seconds (0 at infinite speed).
    pub max_lag_s: f64,
}

impl ReplayReport {
    /// Achieved multiple of real time.
    pub fn speed(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.recording_s / self.wall_s
        } else {
            f64::INFINITY
        }
    }
}

/// Publishes every scan of `dataset` in time order, paced by `options.speed`.
///
/// # Errors
/// [`IpcError::Read`] when a scan cannot be read (the replay stops there),
/// [`IpcError::NoSubscriber`] when nobody connected in time, and publishing errors.
pub fn replay_dataset(
    dataset: &Dataset,
    publisher: &mut ScanPublisher,
    options: &ReplayOptions,
) -> Result<ReplayReport> {
    if options.speed.is_nan() || options.speed <= 0.0 {
        return Err(IpcError::Read {
            path: dataset.root().to_path_buf(),
            reason: format!("replay speed must be positive, got {}", options.speed),
        });
    }
    if let Some(limit) = options.wait_for_subscriber {
        let start = Instant::now();
        while publisher.subscribers() == 0 {
            if start.elapsed() >= limit {
                return Err(IpcError::NoSubscriber { waited: limit });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        publisher.update_connections()?;
    }
    let all = dataset.scans();
    let entries = &all[..options.max_scans.unwrap_or(all.len()).min(all.len())];
    let Some(first) = entries.first() else {
        if options.end_of_stream {
            publisher.end_of_stream()?;
        }
        return Ok(ReplayReport {
            scans: 0,
            wall_s: 0.0,
            recording_s: 0.0,
            late: 0,
            max_lag_s: 0.0,
        });
    };
    let t0 = first.radar_timestamp;
    let start = Instant::now();
    let mut late = 0;
    let mut max_lag_s: f64 = 0.0;
    for (i, entry) in entries.iter().enumerate() {
        let scan = dataset.read_scan(i).map_err(|e| IpcError::Read {
            path: entry.path.clone(),
            reason: e.to_string(),
        })?;
        let due = Duration::from_secs_f64(
            ((entry.radar_timestamp - t0) as f64 * 1e-6 / options.speed).max(0.0),
        );
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        publisher.publish(&scan)?;
        if options.speed.is_finite() {
            let lag = start.elapsed().saturating_sub(due).as_secs_f64();
            max_lag_s = max_lag_s.max(lag);
            let period = match i {
                0 => 0.0,
                _ => (entry.radar_timestamp - entries[i - 1].radar_timestamp) as f64 * 1e-6,
            } / options.speed;
            if i > 0 && lag > period {
                late += 1;
            }
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    if options.end_of_stream {
        publisher.end_of_stream()?;
    }
    let last = entries.last().map_or(t0, |e| e.radar_timestamp);
    Ok(ReplayReport {
        scans: entries.len(),
        wall_s,
        recording_s: (last - t0) as f64 * 1e-6,
        late,
        max_lag_s,
    })
}
