//! `radar-slam run`: run the full SLAM pipeline on a dataset, or on scans arriving over
//! shared memory, and write every output.
//!
//! Scan sources ([`ScanInput`]), one code path for both:
//! - a dataset folder, decoded ahead on worker threads;
//! - `--scans-from <service>`: an iceoryx2 scan service (a radar driver, or
//!   `cargo run --release -p radar-ipc --example replay -- <dataset> <service> --rate 10`).
//!   Outputs go to `-o` (default `radar-slam-out/<service>`); gt metrics only with
//!   `--gt <gt/radar_odometry.csv>`. The run waits for the service, then ends at the
//!   publisher's end-of-stream marker, when the publisher has gone and every scan it
//!   delivered is processed, after `--idle-timeout` seconds without a scan (off by default),
//!   at `--max-scans`, or on Ctrl-C; the outputs are written in every case. Scans the
//!   publisher dropped because this run fell behind (live sensors, `Overflow::DropOldest`)
//!   are counted from the sequence-number gaps and reported; a replay (`Overflow::Block`)
//!   waits for the run instead and drops nothing.
//!
//! Outputs (DESIGN.md section 3), in the output folder:
//! - `odometry.csv`: odometry `T_{k-1,k}` with covariance, gt format, written row by row,
//!   then each estimate's `health` and `health_reason` (see [`crate::output::odometry_csv`]);
//! - `poses.csv`, `poses_kitti.txt`, `poses_tum.txt`: the optimised trajectory;
//! - `loop_closures.csv`: every registered candidate, accepted or rejected (and why);
//! - `run.mcap`: Foxglove view (scan image, pose, trajectory, loop closures, keypoints);
//! - `trajectory.png`: odometry, optimised trajectory, gt and loop closures, top view;
//! - `summary.json`: counts, timings, metrics, health counts per verdict and reason.
//!
//! Policy for bad scans: a scan that cannot be read or decoded (corrupt PNG, wrong layout,
//! timestamps going backwards) or that the pipeline rejects is reported on stderr, skipped
//! and listed in `summary.json` (`scans_skipped`); the next scan is registered against the
//! last good one. More than `output.max_skipped_scans` skipped scans stop the run, keeping
//! valid outputs for the scans processed, and the command fails. A scan that decodes but
//! cannot be matched (blank, saturated, frozen, a failed match) is not skipped: the
//! odometry predicts its step with a large covariance and flags it `failed` in
//! `odometry.csv`, the MCAP and `summary.json` (`odometry_health`), and it never becomes a
//! keyframe; so only unreadable data counts towards `max_skipped_scans`.
//!
//! Ctrl-C stops after the current scan: the background work is drained and every output is
//! written for the scans processed so far (`summary.json` says `interrupted`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::{PolarScan, Pose2, RelativePose, StampedPose};
use radar_slam::{Slam, SlamError, SlamResult};

use crate::output::foxglove::{McapSink, Record};
use crate::output::loops;
use crate::output::metrics::{self, Metrics};
use crate::output::odometry_csv::{HealthCounts, OdometryCsv};
use crate::output::plot::{self, PlotInput};
use crate::output::poses;
use crate::output::progress::Progress;
use crate::output::scan_image::ScanImager;
use crate::output::settings::RunConfig;
use crate::output::summary::{self, SkippedScan, Summary};

/// Arguments of `radar-slam run`.
#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder in the Oxford layout (radar/<timestamp>.png, radar.timestamps, optional
    /// gt/radar_odometry.csv). Not with `--scans-from`.
    #[arg(required_unless_present = "scans_from", conflicts_with = "scans_from")]
    pub dataset: Option<PathBuf>,
    /// Read scans from this iceoryx2 scan service instead of a folder, until the publisher's
    /// end-of-stream marker, the publisher leaving, `--idle-timeout` or Ctrl-C. Replay a
    /// folder into it with `cargo run --release -p radar-ipc --example replay -- <dataset>
    /// <service> --rate 10`.
    #[arg(long, value_name = "SERVICE")]
    pub scans_from: Option<String>,
    /// With `--scans-from`: ground truth (gt/radar_odometry.csv format) for the metrics and
    /// the plot.
    #[arg(long, value_name = "CSV", requires = "scans_from")]
    pub gt: Option<PathBuf>,
    /// With `--scans-from`: end after this many seconds without a scan (also while waiting
    /// for the service to appear). Default: wait until the end-of-stream marker, the
    /// publisher leaving or Ctrl-C.
    #[arg(long, value_name = "SECONDS", requires = "scans_from")]
    pub idle_timeout: Option<f64>,
    /// Output folder (created if needed). Default: `radar-slam-out/<dataset folder name>`
    /// (`radar-slam-out/<service>` with `--scans-from`, `/` replaced by `_`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Configuration file (TOML; `radar-slam config --print-default` shows every key).
    #[arg(short, long)]
    pub config: Option<PathBuf>,
    /// Publish every pose over shared memory (iceoryx2) on this service name.
    #[arg(long, value_name = "SERVICE")]
    pub publish: Option<String>,
    /// Process at most this many scans.
    #[arg(long)]
    pub max_scans: Option<usize>,
    /// No progress bar or log lines (results are still printed).
    #[arg(short, long)]
    pub quiet: bool,
}

/// Runs `radar-slam run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(p) => RunConfig::read(p)?,
        None => RunConfig::default(),
    };
    let input = match (&args.dataset, &args.scans_from) {
        (Some(dataset), None) => ScanInput::Folder(dataset.clone()),
        (None, Some(service)) => ScanInput::Shared {
            service: service.clone(),
            ground_truth: args.gt.clone(),
            idle_timeout: args
                .idle_timeout
                .map(|s| {
                    Duration::try_from_secs_f64(s)
                        .map_err(|e| anyhow::anyhow!("--idle-timeout {s}: {e}"))
                })
                .transpose()?,
        },
        _ => anyhow::bail!("give either a dataset folder or --scans-from <service>"),
    };
    let output = match &args.output {
        Some(o) => o.clone(),
        None => default_output(&input),
    };
    let options = RunOptions {
        publish: args.publish.clone(),
        max_scans: args.max_scans,
        quiet: args.quiet,
    };
    let outcome = run_input(&input, &output, &config, &options)?;
    say!("outputs in {}", output.display());
    if let Some(reason) = outcome.stop_reason {
        anyhow::bail!("{reason}");
    }
    Ok(())
}

fn default_output(input: &ScanInput) -> PathBuf {
    let name = match input {
        ScanInput::Folder(dataset) => dataset
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_owned()))
            .unwrap_or_else(|| "run".into()),
        ScanInput::Shared { service, .. } => service.replace(['/', '\\'], "_").into(),
    };
    PathBuf::from("radar-slam-out").join(name)
}

/// Where `run` takes its scans from.
#[derive(Debug, Clone)]
pub enum ScanInput {
    /// A dataset folder in the Oxford layout (its gt, when present, gives the metrics).
    Folder(PathBuf),
    /// An iceoryx2 scan service (radar-ipc `ScanPublisher`).
    Shared {
        /// The service name.
        service: String,
        /// Ground truth in the gt/radar_odometry.csv format, for metrics and the plot.
        ground_truth: Option<PathBuf>,
        /// End after this long without a scan (also while waiting for the service);
        /// `None`: wait for the end-of-stream marker, the publisher leaving or Ctrl-C.
        idle_timeout: Option<Duration>,
    },
}

/// One item of a scan source: where it is in the stream and the scan, or why it is unusable.
struct SourceItem {
    /// Dataset index, or the publisher's sequence number.
    index: usize,
    /// The scan's radar timestamp (first row), UNIX us; 0 when unknown.
    radar_timestamp: i64,
    scan: Result<PolarScan, String>,
}

/// What the run loop reads: a folder stream or a shared-memory stream.
enum ScanSource<'a> {
    Folder {
        dataset: &'a Dataset,
        stream: radar_io::dataset::ScanStream,
    },
    Shared(Box<radar_ipc::ScanStream>),
}

/// Why a source could not go on (the run stops, keeping the outputs for what it processed).
struct SourceFailed(String);

impl ScanSource<'_> {
    /// The next scan; `Err` when the source failed for good.
    fn next_item(&mut self) -> Option<Result<SourceItem, SourceFailed>> {
        match self {
            ScanSource::Folder { dataset, stream } => {
                let (index, decoded) = stream.next()?;
                Some(Ok(SourceItem {
                    index,
                    radar_timestamp: dataset.scans()[index].radar_timestamp,
                    scan: decoded.map_err(|e| e.to_string()),
                }))
            }
            ScanSource::Shared(stream) => {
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
        }
    }
}

/// Options of [`run_dataset`] besides the configuration.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Process at most this many scans.
    pub max_scans: Option<usize>,
    /// No progress output.
    pub quiet: bool,
    /// Publish every pose over iceoryx2 on this service.
    pub publish: Option<String>,
}

/// Publishes poses over shared memory; a failure is reported once and publishing stops, the
/// run goes on (a slow or absent subscriber never blocks: see radar-ipc). Measures its own
/// cost, which the run reports next to its wall time.
struct Publisher {
    inner: Option<radar_ipc::PosePublisher>,
    /// Poses published.
    sent: u64,
    /// Time spent in `publish`.
    spent: Duration,
}

impl Publisher {
    fn new(service: Option<&str>, history: usize) -> anyhow::Result<Self> {
        let inner = match service {
            Some(s) => Some(
                radar_ipc::PosePublisher::new(s, history)
                    .with_context(|| format!("--publish {s}"))?,
            ),
            None => None,
        };
        Ok(Publisher {
            inner,
            sent: 0,
            spent: Duration::ZERO,
        })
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

    fn active(&self) -> bool {
        self.inner.is_some()
    }
}

/// What a run produced, for callers such as `demo`.
pub struct RunOutcome {
    /// The summary written to `summary.json`.
    pub summary: Summary,
    /// Why the run stopped early with an error (too many bad scans), if it did.
    pub stop_reason: Option<String>,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static HANDLER: OnceLock<bool> = OnceLock::new();

/// Installs the Ctrl-C handler once per process; `false` if it could not be installed.
fn install_interrupt_handler() -> bool {
    *HANDLER.get_or_init(|| {
        ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                // A second Ctrl-C: stop now.
                std::process::exit(130);
            }
        })
        .is_ok()
    })
}

/// Runs the pipeline over a dataset folder and writes every output into `output`.
pub fn run_dataset(
    dataset_dir: &Path,
    output: &Path,
    config: &RunConfig,
    options: &RunOptions,
) -> anyhow::Result<RunOutcome> {
    run_input(
        &ScanInput::Folder(dataset_dir.to_path_buf()),
        output,
        config,
        options,
    )
}

/// Runs the pipeline over a scan source and writes every output into `output`.
pub fn run_input(
    input: &ScanInput,
    output: &Path,
    config: &RunConfig,
    options: &RunOptions,
) -> anyhow::Result<RunOutcome> {
    let say = |line: &str| {
        if !options.quiet {
            eprintln!("{line}");
        }
    };
    let dataset = match input {
        ScanInput::Folder(dir) => {
            let dataset = Dataset::open(dir)?;
            if dataset.is_empty() {
                anyhow::bail!("{}: no radar scans (radar/*.png)", dir.display());
            }
            for p in dataset.problems() {
                say(&p.to_string());
            }
            Some(dataset)
        }
        ScanInput::Shared { .. } => None,
    };
    let ground_truth: Option<Vec<RelativePose>> = match input {
        ScanInput::Folder(_) => dataset
            .as_ref()
            .and_then(|d| d.ground_truth())
            .map(<[RelativePose]>::to_vec),
        ScanInput::Shared {
            ground_truth: Some(csv),
            ..
        } => Some(radar_io::gt::read_odometry_csv(csv).context("--gt")?),
        ScanInput::Shared { .. } => None,
    };
    std::fs::create_dir_all(output).with_context(|| format!("{}", output.display()))?;
    let interrupt_ok = install_interrupt_handler();
    INTERRUPTED.store(false, Ordering::SeqCst);
    if !interrupt_ok {
        say("note: Ctrl-C handler unavailable; interrupting will not keep outputs");
    }

    let out = &config.output;
    let mut slam = Slam::new(config.slam.clone())?;
    let mut odometry_csv = OdometryCsv::create(output.join("odometry.csv"))?;
    let mut health_counts = HealthCounts::default();
    let mcap = if out.mcap {
        Some(McapSink::create(&output.join("run.mcap"))?)
    } else {
        None
    };
    let mut imager = ScanImager::from_config(out);

    let (mut source, total) = match (&dataset, input) {
        (Some(dataset), _) => {
            let total = options
                .max_scans
                .map(|m| m.min(dataset.len()))
                .unwrap_or(dataset.len());
            let stream = dataset.stream(StreamOptions {
                threads: out.decode_threads,
                end: Some(total),
                ..Default::default()
            });
            (ScanSource::Folder { dataset, stream }, total)
        }
        (
            None,
            ScanInput::Shared {
                service,
                idle_timeout,
                ..
            },
        ) => {
            let config = radar_ipc::ScanStreamConfig {
                connect_timeout: *idle_timeout,
                idle_timeout: *idle_timeout,
                ..Default::default()
            };
            let stream = radar_ipc::ScanStream::new(service, config)
                .with_context(|| format!("--scans-from {service}"))?
                .stop_when(|| INTERRUPTED.load(Ordering::SeqCst));
            say(&format!("waiting for scans on {service} ..."));
            // Unknown length: the progress shows the count only.
            (
                ScanSource::Shared(Box::new(stream)),
                options.max_scans.unwrap_or(0),
            )
        }
        (None, ScanInput::Folder(_)) => unreachable!("a folder input always opens a dataset"),
    };
    let mut progress = Progress::new(total, options.quiet);
    let mut publisher = Publisher::new(options.publish.as_deref(), out.publish_history)?;
    let mut corrections_dirty = false;
    let mut skipped: Vec<SkippedScan> = Vec::new();
    let mut stop_reason: Option<String> = None;
    let mut interrupted = false;
    let mut trajectory_dirty = false;
    let mut last_time_us = 0;
    let mut handled = 0usize;
    let started = Instant::now();

    loop {
        if INTERRUPTED.load(Ordering::SeqCst) {
            interrupted = true;
            progress.println("interrupted: finishing with the scans processed so far");
            break;
        }
        if matches!(source, ScanSource::Shared(_))
            && options.max_scans.is_some_and(|m| handled >= m)
        {
            break;
        }
        let item = match source.next_item() {
            Some(Ok(item)) => item,
            Some(Err(SourceFailed(reason))) => {
                stop_reason = Some(reason);
                break;
            }
            None => {
                if INTERRUPTED.load(Ordering::SeqCst) {
                    interrupted = true;
                    progress.println("interrupted: finishing with the scans processed so far");
                }
                break;
            }
        };
        handled += 1;
        let SourceItem {
            index,
            radar_timestamp,
            scan: decoded,
        } = item;
        let mut skip = |reason: String, progress: &Progress| {
            progress.println(&format!(
                "skipped scan {index} ({radar_timestamp}): {reason}"
            ));
            skipped.push(SkippedScan {
                index,
                radar_timestamp,
                reason,
            });
        };
        let scan = match decoded {
            Ok(s) => s,
            Err(e) => {
                skip(e, &progress);
                if skipped.len() > out.max_skipped_scans {
                    stop_reason = Some(too_many(skipped.len()));
                    break;
                }
                continue;
            }
        };
        let image = if out.mcap
            && out.mcap_image_every_scans > 0
            && index % out.mcap_image_every_scans == 0
        {
            imager.image(&scan).ok()
        } else {
            None
        };
        let update = match slam.process(scan) {
            Ok(u) => u,
            Err(e @ (SlamError::BadScan(_) | SlamError::Odometry(_))) => {
                skip(e.to_string(), &progress);
                if skipped.len() > out.max_skipped_scans {
                    stop_reason = Some(too_many(skipped.len()));
                    break;
                }
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        if let Some(r) = &update.odometry {
            odometry_csv.write(r, update.health)?;
            if let Some(h) = update.health {
                health_counts.add(update.radar_timestamp, h);
            }
        }
        if publisher.active() {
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
            publisher.publish(radar_ipc::PoseKind::Odometry, &odo, &progress);
            publisher.publish(
                radar_ipc::PoseKind::Optimised,
                &stamped(update.pose),
                &progress,
            );
            // After an optimisation, every corrected pose is published again (at most every
            // `output.publish_corrections_every_scans` scans).
            corrections_dirty |= update.trajectory_updated;
            let every = out.publish_corrections_every_scans.max(1);
            if corrections_dirty && update.frame % every == 0 {
                for p in slam.trajectory() {
                    publisher.publish(radar_ipc::PoseKind::Optimised, &p, &progress);
                }
                corrections_dirty = false;
            }
        }
        last_time_us = update.timestamp;
        if let Some(mcap) = &mcap {
            let keypoints = slam
                .keypoints()
                .into_iter()
                .take(out.mcap_max_keypoints)
                .map(|(p, _)| {
                    let q = update.pose * nalgebra::Point2::new(p[0], p[1]);
                    [q.x, q.y]
                })
                .collect();
            mcap.send(Record::Scan {
                time_us: update.timestamp,
                image,
                pose: update.pose,
                odometry_pose: update.odometry_pose,
                keypoints,
                health: update.health,
            })?;
            trajectory_dirty |= update.keyframe.is_some() || update.trajectory_updated;
            let due = out.mcap_trajectory_every_scans > 0
                && update.frame % out.mcap_trajectory_every_scans == 0;
            if due && trajectory_dirty {
                mcap.send(Record::Trajectory {
                    time_us: update.timestamp,
                    poses: keyframe_poses(&slam),
                })?;
                trajectory_dirty = false;
            }
            if !update.loop_closures.is_empty() {
                mcap.send(Record::Loops {
                    time_us: update.timestamp,
                    segments: loop_segments_live(&slam),
                })?;
            }
        }
        progress.update(index + 1, || {
            format!(
                "{} keyframes, {} loop closures",
                slam.stats().keyframes,
                slam.loop_closures().len()
            )
        });
    }
    progress.finish();
    // What the stream says about itself; disconnecting lets a blocked replayer go on.
    let (scans_in_input, scans_dropped, input_line) = match source {
        ScanSource::Folder { dataset, .. } => (dataset.len(), 0, None),
        ScanSource::Shared(stream) => {
            let seen = (stream.received() + stream.dropped()) as usize;
            let ended = match stream.end() {
                Some(end) => end.to_string(),
                None => "stopped at --max-scans".to_string(),
            };
            let line = format!(
                "scans from {}: {} received, {} dropped (published but never received), ended: {ended}",
                stream.service(),
                stream.received(),
                stream.dropped()
            );
            (seen, stream.dropped() as usize, Some(line))
        }
    };
    odometry_csv.finish()?;
    let result = slam.finish()?;
    for p in &result.trajectory {
        publisher.publish(radar_ipc::PoseKind::Optimised, p, &progress);
    }
    let wall_s = started.elapsed().as_secs_f64();
    let publish_line = (publisher.sent > 0).then(|| {
        let spent = publisher.spent.as_secs_f64();
        format!(
            "published {} poses: {:.2} us/pose, {:.4} % of the run's wall time",
            publisher.sent,
            spent * 1e6 / publisher.sent as f64,
            100.0 * spent / wall_s.max(1e-9)
        )
    });

    // Final trajectory, closures and their lines.
    poses::write_trajectory_files(output, &result.trajectory)?;
    loops::write(
        &output.join("loop_closures.csv"),
        &result.loop_closures,
        &result.rejected_closures,
    )?;
    let segments = loop_segments(&result);
    let mut mcap_messages = Default::default();
    if let Some(mcap) = mcap {
        let time_us = last_time_us;
        mcap.send(Record::Trajectory {
            time_us,
            poses: result.keyframes.iter().map(|(_, p)| *p).collect(),
        })?;
        mcap.send(Record::Loops {
            time_us,
            segments: segments.clone(),
        })?;
        mcap_messages = mcap.finish()?;
    }

    // Metrics against gt.
    let (odometry_metrics, optimised_metrics) = match &ground_truth {
        Some(gt) => (
            metrics::evaluate_against(gt, &result.odometry)?,
            metrics::evaluate_against(gt, &poses::relative_poses(&result.trajectory))?,
        ),
        None => (None, None),
    };

    if out.plot {
        let xy = |t: &[StampedPose]| -> Vec<[f64; 2]> {
            t.iter()
                .map(|p| [p.pose.translation.vector.x, p.pose.translation.vector.y])
                .collect()
        };
        let gt = ground_truth_positions(&gt_by_timestamp(dataset.as_ref(), &ground_truth), &result);
        let title = format!(
            "{}: {} scans, {} loop closures",
            input_name(input),
            result.trajectory.len(),
            result.loop_closures.len()
        );
        plot::write(
            &output.join("trajectory.png"),
            &PlotInput {
                odometry: &xy(&result.odometry_trajectory),
                optimised: &xy(&result.trajectory),
                ground_truth: gt.as_deref(),
                loops: &segments,
                title: &title,
            },
        )?;
    }

    let mut outputs: Vec<String> = [
        "odometry.csv",
        "poses.csv",
        "poses_kitti.txt",
        "poses_tum.txt",
        "loop_closures.csv",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if out.mcap {
        outputs.push("run.mcap".into());
    }
    if out.plot {
        outputs.push("trajectory.png".into());
    }
    outputs.push("summary.json".into());
    let processed = result.trajectory.len();
    let path: Vec<Pose2> = result.trajectory.iter().map(|p| p.pose).collect();
    let summary = Summary {
        dataset: match input {
            ScanInput::Folder(dir) => dir.display().to_string(),
            ScanInput::Shared { service, .. } => format!("iceoryx2:{service}"),
        },
        scans_in_dataset: scans_in_input,
        scans_processed: processed,
        scans_dropped,
        scans_skipped: skipped,
        interrupted: interrupted || stop_reason.is_some(),
        stop_reason: stop_reason.clone(),
        wall_s,
        scans_per_s: processed as f64 / wall_s.max(1e-9),
        slam: result.stats.clone(),
        loop_closures: result.loop_closures.len(),
        mcap_messages,
        path_length_m: radar_io::path_length(&path),
        odometry_metrics,
        optimised_metrics,
        odometry_health: health_counts,
        outputs,
    };
    summary::write(&output.join("summary.json"), &summary)?;
    report(&summary);
    for line in [input_line, publish_line].into_iter().flatten() {
        say!("{line}");
    }
    Ok(RunOutcome {
        summary,
        stop_reason,
    })
}

fn too_many(n: usize) -> String {
    format!("stopped: {n} scans skipped (more than output.max_skipped_scans)")
}

/// Prints the result lines (stdout).
fn report(s: &Summary) {
    say!(
        "{} of {} scans processed in {:.1} s ({:.1} scans/s), {} skipped, {} keyframes, {} loop closures{}",
        s.scans_processed,
        s.scans_in_dataset,
        s.wall_s,
        s.scans_per_s,
        s.scans_skipped.len(),
        s.slam.keyframes,
        s.loop_closures,
        if s.interrupted { " (stopped early)" } else { "" }
    );
    let print = |name: &str, m: &Option<Metrics>| {
        if let Some(m) = m {
            say!("{}", metrics::line(name, m));
        }
    };
    print("odometry ", &s.odometry_metrics);
    print("optimised", &s.optimised_metrics);
    if s.odometry_metrics.is_none() {
        say!("no ground truth: metrics not computed");
    }
}

/// The current optimised pose of every keyframe (for the live trajectory message).
fn keyframe_poses(slam: &Slam) -> Vec<Pose2> {
    slam.keyframe_trajectory()
}

fn loop_segments_live(slam: &Slam) -> Vec<([f64; 2], [f64; 2])> {
    let kf = slam.keyframe_trajectory();
    slam.loop_closures()
        .iter()
        .filter_map(|c| segment(kf.get(c.match_keyframe)?, kf.get(c.query_keyframe)?))
        .collect()
}

fn loop_segments(result: &SlamResult) -> Vec<([f64; 2], [f64; 2])> {
    result
        .loop_closures
        .iter()
        .filter_map(|c| {
            segment(
                &result.keyframes.get(c.match_keyframe)?.1,
                &result.keyframes.get(c.query_keyframe)?.1,
            )
        })
        .collect()
}

fn segment(a: &Pose2, b: &Pose2) -> Option<([f64; 2], [f64; 2])> {
    let (a, b) = (a.translation.vector, b.translation.vector);
    Some(([a.x, a.y], [b.x, b.y]))
}

/// The input's name for the plot title: the dataset folder's or the service's.
fn input_name(input: &ScanInput) -> String {
    match input {
        ScanInput::Folder(dir) => dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        ScanInput::Shared { service, .. } => service.clone(),
    }
}

/// Absolute gt pose of every scan, by radar timestamp: the dataset's trajectory, or for
/// `--gt` the rows chained in file order (one contiguous chain).
fn gt_by_timestamp(
    dataset: Option<&Dataset>,
    ground_truth: &Option<Vec<RelativePose>>,
) -> std::collections::HashMap<i64, Pose2> {
    if let Some(dataset) = dataset {
        return dataset
            .gt_trajectory()
            .iter()
            .map(|p| (p.radar_timestamp, p.pose))
            .collect();
    }
    let Some(gt) = ground_truth.as_deref().filter(|g| !g.is_empty()) else {
        return Default::default();
    };
    let stamps = std::iter::once(gt[0].destination_radar_timestamp)
        .chain(gt.iter().map(|r| r.source_radar_timestamp));
    stamps.zip(radar_io::se2::compose(gt)).collect()
}

/// Ground-truth positions of the processed scans, in the first processed scan's frame.
fn ground_truth_positions(
    by_ts: &std::collections::HashMap<i64, Pose2>,
    result: &SlamResult,
) -> Option<Vec<[f64; 2]>> {
    if by_ts.is_empty() {
        return None;
    }
    let first = result.trajectory.first()?;
    let origin = by_ts.get(&first.radar_timestamp)?.inverse();
    let out: Vec<[f64; 2]> = result
        .trajectory
        .iter()
        .filter_map(|p| by_ts.get(&p.radar_timestamp))
        .map(|g| {
            let t = (origin * g).translation.vector;
            [t.x, t.y]
        })
        .collect();
    (out.len() > 1).then_some(out)
}
