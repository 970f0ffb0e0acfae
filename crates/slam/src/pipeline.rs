//! [`Slam`]: odometry on the caller's thread, loop detection and pose-graph optimisation on
//! two background threads connected by channels.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use nalgebra::Matrix3;
use radar_io::{PolarScan, Pose2, RelativePose, StampedPose, TimestampUs};
use radar_keypoints::motion::velocity_of;

use crate::components::{Odometry, PlaceRecognition};
use crate::config::SlamConfig;
use crate::graph::{self, GraphBackend, GraphSettings};
use crate::keyframes::KeyframeSelector;
use crate::loop_detection;
use crate::messages::{GraphResult, KeyframeJob};
use crate::place_index::PlaceSearch;
use crate::types::{LoopClosure, Rejection, SlamResult, SlamStats, Update};
use crate::{Result, SlamError};

#[derive(Debug, Clone, Copy)]
struct FrameRecord {
    radar_timestamp: TimestampUs,
    timestamp: TimestampUs,
    odometry_pose: Pose2,
    /// The latest keyframe at or before this scan.
    keyframe: usize,
}

#[derive(Debug, Clone, Copy)]
struct KeyframeRecord {
    frame: usize,
    odometry_pose: Pose2,
}

/// The radar SLAM pipeline a vehicle embeds.
///
/// Feed scans in time order with [`Slam::process`]; read the current trajectory with
/// [`Slam::trajectory`]; call [`Slam::finish`] at the end for the final optimised result.
///
/// Threads: odometry runs on the caller's thread inside `process`. Every keyframe goes to a
/// loop-detection thread (place embedding, index search, registration, verification) and then
/// to a pose-graph thread (nodes, edges, optimisation, consistency check), over channels.
/// With `threading.deterministic = true` (the default) the result for keyframe `k` is applied
/// exactly `threading.result_delay_scans` scans after `k`, so every output depends only on the
/// input and the configuration; `process` waits at that point only if the background threads
/// are behind. With `deterministic = false` results are applied as soon as they arrive and
/// `process` never waits (a full loop-detection queue skips that keyframe's query instead).
pub struct Slam {
    config: SlamConfig,
    odometry: Box<dyn Odometry>,
    selector: KeyframeSelector,
    frames: Vec<FrameRecord>,
    keyframes: Vec<KeyframeRecord>,
    odometry_log: Vec<RelativePose>,
    odometry_pose: Pose2,
    /// Odometry path length so far, metres.
    path_m: f64,
    jobs: Option<Sender<KeyframeJob>>,
    results: Receiver<GraphResult>,
    pending: VecDeque<GraphResult>,
    /// Applied optimised keyframe poses (keyframes `0..optimised.len()`).
    optimised: Arc<Vec<Pose2>>,
    /// The last keyframe whose result was applied.
    applied_through: Option<usize>,
    accepted: Vec<LoopClosure>,
    rejected: Vec<(LoopClosure, Rejection)>,
    stats: SlamStats,
    in_flight: Arc<AtomicUsize>,
    loop_thread: Option<JoinHandle<Result<()>>>,
    graph_thread: Option<JoinHandle<()>>,
    failure: Option<String>,
    /// Added to scan times for loop detection's recency after sensor restarts (clock
    /// resets), so that time there never goes back, microseconds.
    clock_offset_us: i64,
    /// The last keyframe's job, held back one scan for its sweep's twist (see
    /// [`Deferred`]).
    deferred: Option<Deferred>,
}

/// A keyframe job waiting for the next scan: its sweep's twist is then taken centrally,
/// over the increments before and after it (`log(T_{k-1,k+1}) / (t_{k+1} - t_{k-1})`), which
/// on simulated drives has a fifth of the yaw-rate error of the increment before it alone
/// (that one lags half a scan in turns) and two thirds of the speed error.
struct Deferred {
    job: KeyframeJob,
    /// `T_{k-1,k}` and the mid-time of scan `k - 1` (None for the first scan).
    before: Option<(Pose2, TimestampUs)>,
}

impl Slam {
    /// Builds the pipeline from a configuration: the odometry it selects (dense or keypoint,
    /// with its mask), keypoint place recognition, the place index and the pose graph.
    pub fn new(config: SlamConfig) -> Result<Self> {
        config.validate()?;
        let odometry = crate::frontends::build_odometry(&config)?;
        if !config.loop_closure.enabled {
            return Self::with_components(config, odometry, crate::frontends::NoPlaceRecognition);
        }
        let recogniser = crate::frontends::build_place_recognition(&config)?;
        Self::with_components(config, odometry, recogniser)
    }

    /// Builds the pipeline around a given odometry and place recognition (for instance a
    /// vehicle's own odometry); everything else comes from `config`.
    pub fn with_components<P: PlaceRecognition>(
        config: SlamConfig,
        odometry: Box<dyn Odometry>,
        recogniser: P,
    ) -> Result<Self> {
        let index = crate::frontends::build_place_index(&config)?;
        let backend = crate::frontends::build_graph(&config)?;
        Self::with_backends(config, odometry, recogniser, index, backend)
    }

    pub(crate) fn with_backends<P: PlaceRecognition, S: PlaceSearch, G: GraphBackend>(
        config: SlamConfig,
        odometry: Box<dyn Odometry>,
        recogniser: P,
        index: S,
        backend: G,
    ) -> Result<Self> {
        config.validate()?;
        let deterministic = config.threading.deterministic;
        let (job_tx, job_rx) = if deterministic {
            crossbeam_channel::bounded(config.threading.loop_queue_capacity)
        } else {
            crossbeam_channel::unbounded()
        };
        let (graph_tx, graph_rx) = crossbeam_channel::unbounded();
        let (result_tx, result_rx) = crossbeam_channel::unbounded();
        let in_flight = Arc::new(AtomicUsize::new(0));
        let loop_config = config.loop_closure.clone();
        let counter = in_flight.clone();
        let loop_thread = std::thread::Builder::new()
            .name("slam-loops".into())
            .spawn(move || {
                loop_detection::run(loop_config, recogniser, index, job_rx, graph_tx, counter)
            })
            .map_err(|e| SlamError::Worker(format!("cannot start loop thread: {e}")))?;
        let settings = GraphSettings {
            max_chi2: config.loop_closure.max_chi2,
            covariance_floor: config.pose_graph.covariance_floor,
            coalesce: !deterministic,
        };
        let graph_thread = std::thread::Builder::new()
            .name("slam-graph".into())
            .spawn(move || graph::run(settings, backend, graph_rx, result_tx))
            .map_err(|e| SlamError::Worker(format!("cannot start graph thread: {e}")))?;
        Ok(Slam {
            selector: KeyframeSelector::new(config.keyframes.clone()),
            config,
            odometry,
            frames: Vec::new(),
            keyframes: Vec::new(),
            odometry_log: Vec::new(),
            odometry_pose: Pose2::identity(),
            path_m: 0.0,
            jobs: Some(job_tx),
            results: result_rx,
            pending: VecDeque::new(),
            optimised: Arc::new(Vec::new()),
            applied_through: None,
            accepted: Vec::new(),
            rejected: Vec::new(),
            stats: SlamStats::default(),
            in_flight,
            loop_thread: Some(loop_thread),
            graph_thread: Some(graph_thread),
            failure: None,
            clock_offset_us: 0,
            deferred: None,
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &SlamConfig {
        &self.config
    }

    /// Processes the next scan (time order). Returns the odometry, the current optimised pose
    /// and the loop closures applied at this scan.
    ///
    /// A scan whose first-row timestamp is not after the previous scan's is rejected with
    /// [`SlamError::BadScan`], unless it is before every scan so far: a sensor restart (its
    /// clock reset), which is processed (the odometry flags it `clock_jump`; loop detection
    /// keeps its own time going forward). An odometry failure returns
    /// [`SlamError::Odometry`]. In both
    /// cases the scan is not part of the trajectory and the pipeline stays usable: the next
    /// scan is registered against the last accepted one.
    pub fn process(&mut self, scan: PolarScan) -> Result<Update> {
        if let Some(f) = &self.failure {
            return Err(SlamError::Worker(f.clone()));
        }
        if self.jobs.is_none() {
            return Err(SlamError::Finished);
        }
        if scan.rows() == 0 {
            return Err(SlamError::BadScan("scan has no azimuth rows".into()));
        }
        let radar_timestamp = scan.first_timestamp();
        let timestamp = scan.mid_timestamp();
        if let Some(last) = self.frames.last() {
            if radar_timestamp <= last.radar_timestamp {
                let earliest = self.frames.iter().map(|f| f.radar_timestamp).min();
                if earliest.is_some_and(|e| radar_timestamp >= e) {
                    return Err(SlamError::BadScan(format!(
                        "scan {radar_timestamp} is not after the previous scan {} \
                         (nor, as after a sensor restart, before the first)",
                        last.radar_timestamp
                    )));
                }
                // a sensor restart: continue loop detection's clock one scan period on
                let n = self.frames.len();
                let period = match n {
                    2.. => (last.timestamp - self.frames[n - 2].timestamp).max(1),
                    _ => 250_000,
                };
                self.clock_offset_us += last.timestamp + period - timestamp;
            }
        }
        let started = Instant::now();
        let relative = self.odometry.process(&scan)?;
        let health = self.odometry.health();
        let usable = health.is_none_or(|h| h.verdict != radar_odom::Verdict::Failed);
        self.stats.odometry_s += started.elapsed().as_secs_f64();
        let frame = self.frames.len();
        let relative = match (frame, relative) {
            (0, _) => None,
            (_, Some(r)) => Some(r),
            (_, None) => {
                return Err(SlamError::Odometry(format!(
                    "no relative pose for scan {radar_timestamp} (not the first scan)"
                )))
            }
        };
        let mut keyframe_edge = None;
        let is_keyframe = match &relative {
            None => true,
            Some(r) => {
                self.odometry_pose *= r.pose;
                self.path_m += r.pose.translation.vector.norm();
                let cov = r
                    .covariance
                    .filter(|c| c.iter().all(|v| v.is_finite()))
                    .unwrap_or_else(|| self.config.pose_graph.default_odometry_covariance());
                // a lost track (a failed match of a usable scan: a kidnap) makes the scan a
                // keyframe, for a loop closure to place
                let scan_ok = health.is_none_or(|h| !h.reason.unusable_scan());
                let lost =
                    scan_ok && cov[(0, 0)].max(cov[(1, 1)]) > graph::LOST_EDGE_SIGMA_M.powi(2);
                keyframe_edge = self.selector.push(&r.pose, &cov, usable || lost, lost);
                keyframe_edge.is_some()
            }
        };
        if let Some(r) = &relative {
            self.odometry_log.push(*r);
        }
        let keyframe = if is_keyframe {
            let k = self.keyframes.len();
            self.keyframes.push(KeyframeRecord {
                frame,
                odometry_pose: self.odometry_pose,
            });
            Some(k)
        } else {
            None
        };
        self.frames.push(FrameRecord {
            radar_timestamp,
            timestamp,
            odometry_pose: self.odometry_pose,
            keyframe: self.keyframes.len() - 1,
        });
        self.stats.scans += 1;
        // the sweep's twist so far: this scan's odometry increment over the time it took
        let previous = frame.checked_sub(1).map(|f| self.frames[f].timestamp);
        let before = relative.as_ref().zip(previous).map(|(r, t)| (r.pose, t));
        let twist = before.map_or([0.0; 3], |(pose, t)| {
            velocity_of(&pose, (timestamp - t) as f64 * 1e-6)
        });
        // the held-back keyframe's twist, centred on it now that the next increment is known
        if let Some(Deferred { mut job, before: b }) = self.deferred.take() {
            if let (Some((p0, t0)), Some(r)) = (b, &relative) {
                job.twist = velocity_of(&(p0 * r.pose), (timestamp - t0) as f64 * 1e-6);
            }
            self.send(job)?;
        }
        if let Some(k) = keyframe {
            let monotonic = timestamp + self.clock_offset_us;
            let job = self.keyframe_job(
                k,
                frame,
                radar_timestamp,
                monotonic,
                keyframe_edge,
                scan,
                twist,
            );
            // held back one scan, unless a result is due at the keyframe's own scan
            let deterministic = self.config.threading.deterministic;
            if deterministic && self.config.threading.result_delay_scans == 0 {
                self.send(job)?;
            } else {
                self.deferred = Some(Deferred { job, before });
            }
        }
        let (loop_closures, trajectory_updated) = self.apply_results(frame)?;
        Ok(Update {
            frame,
            radar_timestamp,
            timestamp,
            odometry: relative,
            twist,
            odometry_pose: self.odometry_pose,
            health,
            pose: self.pose_of(frame),
            keyframe,
            loop_closures,
            trajectory_updated,
        })
    }

    /// The loop-detection job of a new keyframe (its scan left out when not queried, or when
    /// the queue is full in real-time mode).
    #[allow(clippy::too_many_arguments)]
    fn keyframe_job(
        &mut self,
        keyframe: usize,
        frame: usize,
        radar_timestamp: TimestampUs,
        timestamp: TimestampUs,
        edge: Option<crate::keyframes::KeyframeEdge>,
        scan: PolarScan,
        twist: [f64; 3],
    ) -> KeyframeJob {
        self.stats.keyframes += 1;
        let deterministic = self.config.threading.deterministic;
        let room =
            self.in_flight.load(Ordering::SeqCst) < self.config.threading.loop_queue_capacity;
        let queried = self.config.loop_closure.enabled
            && keyframe % self.config.loop_closure.query_every_keyframes == 0;
        let scan = if !queried {
            None
        } else if deterministic || room {
            self.in_flight.fetch_add(1, Ordering::SeqCst);
            Some(scan)
        } else {
            self.stats.loop_queries_dropped += 1;
            None
        };
        KeyframeJob {
            keyframe,
            frame,
            radar_timestamp,
            timestamp,
            edge,
            scan,
            twist,
            estimate: self.pose_of(frame),
            path_m: self.path_m,
        }
    }

    /// Sends a keyframe job to the loop-detection thread.
    fn send(&mut self, job: KeyframeJob) -> Result<()> {
        let started = Instant::now();
        let sent = self
            .jobs
            .as_ref()
            .map(|j| j.send(job).is_ok())
            .unwrap_or(false);
        self.stats.waited_s += started.elapsed().as_secs_f64();
        if !sent {
            return Err(self.background_failure());
        }
        Ok(())
    }

    /// Applies the background results due at `frame`; returns the closures applied and
    /// whether the trajectory changed.
    fn apply_results(&mut self, frame: usize) -> Result<(Vec<LoopClosure>, bool)> {
        let mut closures = Vec::new();
        let mut updated = false;
        // Move everything that has arrived into `pending` (never blocks).
        loop {
            match self.results.try_recv() {
                Ok(r) => self.pending.push_back(r),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => break,
            }
        }
        let due = if self.config.threading.deterministic {
            let delay = self.config.threading.result_delay_scans;
            // The last keyframe whose result is due: its scan is at least `delay` scans old.
            let n = self.keyframes.partition_point(|k| k.frame + delay <= frame);
            n.checked_sub(1)
        } else {
            self.pending.back().map(|r| r.through_keyframe)
        };
        let Some(due) = due else {
            return Ok((closures, updated));
        };
        while self.applied_through.is_none_or(|a| a < due) {
            let result = match self.pending.pop_front() {
                Some(r) => r,
                None => {
                    let started = Instant::now();
                    let r = self.results.recv();
                    self.stats.waited_s += started.elapsed().as_secs_f64();
                    match r {
                        Ok(r) => r,
                        Err(_) => return Err(self.background_failure()),
                    }
                }
            };
            let (c, u) = self.apply(result)?;
            closures.extend(c);
            updated |= u;
        }
        Ok((closures, updated))
    }

    fn apply(&mut self, result: GraphResult) -> Result<(Vec<LoopClosure>, bool)> {
        if let Some(e) = result.error {
            self.failure = Some(e.to_string());
            return Err(e);
        }
        self.applied_through = Some(result.through_keyframe);
        self.stats.loop_queries += result.queries;
        self.stats.loop_candidates += result.candidates;
        self.stats.loop_detection_s += result.detection_s;
        self.stats.optimisation_s += result.optimisation_s;
        self.stats.optimisations += result.optimisations;
        for (_, why) in &result.rejected {
            match why {
                Rejection::Geometry => self.stats.loop_rejected_geometry += 1,
                Rejection::Distance => self.stats.loop_rejected_distance += 1,
                Rejection::Consistency => self.stats.loop_rejected_consistency += 1,
            }
        }
        self.rejected.extend(result.rejected);
        self.stats.loop_closures_accepted += result.accepted.len();
        self.accepted.extend(result.accepted.iter().cloned());
        let updated = if let Some(p) = result.poses {
            self.optimised = p;
            true
        } else {
            false
        };
        Ok((result.accepted, updated))
    }

    /// Joins the background threads after a channel closed unexpectedly and explains why.
    fn background_failure(&mut self) -> SlamError {
        self.jobs = None;
        let mut reason = None;
        if let Some(h) = self.loop_thread.take() {
            match h.join() {
                Ok(Err(e)) => reason = Some(e.to_string()),
                Err(p) => reason = Some(graph::worker_panic("loop-detection", p).to_string()),
                Ok(Ok(())) => {}
            }
        }
        if let Some(h) = self.graph_thread.take() {
            if let Err(p) = h.join() {
                reason.get_or_insert(graph::worker_panic("pose-graph", p).to_string());
            }
        }
        let reason = reason.unwrap_or_else(|| "a background thread stopped".into());
        self.failure = Some(reason.clone());
        SlamError::Worker(reason)
    }

    /// The current best pose `T_map_f` of scan `frame`: the latest applied optimisation of
    /// its keyframe (or of the newest optimised keyframe) carried forward by odometry.
    fn pose_of(&self, frame: usize) -> Pose2 {
        let f = &self.frames[frame];
        let anchor = if f.keyframe < self.optimised.len() {
            Some(f.keyframe)
        } else {
            self.optimised.len().checked_sub(1)
        };
        match anchor {
            Some(k) => {
                self.optimised[k] * self.keyframes[k].odometry_pose.inverse() * f.odometry_pose
            }
            None => f.odometry_pose,
        }
    }

    /// The current trajectory `T_map_k` of every scan processed so far (optimised where an
    /// optimisation has been applied, odometry carried forward after that).
    pub fn trajectory(&self) -> Vec<StampedPose> {
        (0..self.frames.len())
            .map(|i| self.stamped(i, self.pose_of(i)))
            .collect()
    }

    /// The current best pose `T_map_k` of every keyframe so far, in keyframe order.
    pub fn keyframe_trajectory(&self) -> Vec<Pose2> {
        self.keyframes
            .iter()
            .map(|k| self.pose_of(k.frame))
            .collect()
    }

    /// The dead-reckoned (odometry-only) trajectory `T_0_k` of every scan processed so far.
    pub fn odometry_trajectory(&self) -> Vec<StampedPose> {
        (0..self.frames.len())
            .map(|i| self.stamped(i, self.frames[i].odometry_pose))
            .collect()
    }

    fn stamped(&self, i: usize, pose: Pose2) -> StampedPose {
        StampedPose {
            radar_timestamp: self.frames[i].radar_timestamp,
            timestamp: self.frames[i].timestamp,
            pose,
            covariance: None,
        }
    }

    /// Loop closures accepted so far (applied ones).
    pub fn loop_closures(&self) -> &[LoopClosure] {
        &self.accepted
    }

    /// Counters and timings so far.
    pub fn stats(&self) -> &SlamStats {
        &self.stats
    }

    /// Keypoints of the last scan from the odometry front end (sensor frame, metres, weight);
    /// empty for dense odometry.
    pub fn keypoints(&self) -> Vec<([f64; 2], f32)> {
        self.odometry.keypoints()
    }

    /// Waits for all background work, applies it and returns the final result. Every
    /// keyframe's loop detection and optimisation is included.
    pub fn finish(mut self) -> Result<SlamResult> {
        if let Some(f) = &self.failure {
            return Err(SlamError::Worker(f.clone()));
        }
        if let Some(d) = self.deferred.take() {
            self.send(d.job)?;
        }
        self.jobs = None;
        self.pending.extend(self.results.try_iter());
        let started = Instant::now();
        while let Ok(r) = self.results.recv() {
            self.pending.push_back(r);
        }
        self.stats.waited_s += started.elapsed().as_secs_f64();
        while let Some(r) = self.pending.pop_front() {
            self.apply(r)?;
        }
        if let Some(h) = self.loop_thread.take() {
            match h.join() {
                Ok(r) => r?,
                Err(p) => return Err(graph::worker_panic("loop-detection", p)),
            }
        }
        if let Some(h) = self.graph_thread.take() {
            h.join().map_err(|p| graph::worker_panic("pose-graph", p))?;
        }
        if self.applied_through.map(|a| a + 1) != Some(self.keyframes.len())
            && !self.keyframes.is_empty()
        {
            return Err(SlamError::Worker(
                "the pose-graph thread stopped before the last keyframe".into(),
            ));
        }
        let trajectory = self.trajectory();
        let odometry_trajectory = self.odometry_trajectory();
        let keyframes = (0..self.keyframes.len())
            .map(|k| {
                let frame = self.keyframes[k].frame;
                (frame, self.pose_of(frame))
            })
            .collect();
        Ok(SlamResult {
            odometry: std::mem::take(&mut self.odometry_log),
            odometry_trajectory,
            trajectory,
            keyframes,
            loop_closures: std::mem::take(&mut self.accepted),
            rejected_closures: std::mem::take(&mut self.rejected),
            stats: self.stats.clone(),
        })
    }
}

impl Drop for Slam {
    fn drop(&mut self) {
        // Close the queue so the workers end; their results are not needed any more.
        self.jobs = None;
        if let Some(h) = self.loop_thread.take() {
            let _ = h.join();
        }
        if let Some(h) = self.graph_thread.take() {
            let _ = h.join();
        }
    }
}

/// The covariance used for odometry without one: diagonal from standard deviations.
pub(crate) fn diagonal_covariance(sigma_m: f64, sigma_rad: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&nalgebra::Vector3::new(
        sigma_m * sigma_m,
        sigma_m * sigma_m,
        sigma_rad * sigma_rad,
    ))
}

#[cfg(test)]
mod tests;
