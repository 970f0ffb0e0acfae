//! `radar-slam run`: run the full SLAM pipeline on a dataset and write every output.
//!
//! Outputs (DESIGN.md section 3), in the output folder:
//! - `odometry.csv`: odometry `T_{k-1,k}` with covariance, gt format, written row by row;
//! - `poses.csv`, `poses_kitti.txt`, `poses_tum.txt`: the optimised trajectory;
//! - `loop_closures.csv`: every registered candidate, accepted or rejected (and why);
//! - `run.mcap`: Foxglove view (scan image, pose, trajectory, loop closures, keypoints);
//! - `trajectory.png`: odometry, optimised trajectory, gt and loop closures, top view;
//! - `summary.json`: counts, timings, metrics.
//!
//! Policy for bad scans: a scan that cannot be read or decoded (corrupt PNG, wrong layout,
//! timestamps going backwards) or that the pipeline rejects is reported on stderr, skipped
//! and listed in `summary.json` (`scans_skipped`); the next scan is registered against the
//! last good one. More than `output.max_skipped_scans` skipped scans stop the run, keeping
//! valid outputs for the scans processed, and the command fails.
//!
//! Ctrl-C stops after the current scan: the background work is drained and every output is
//! written for the scans processed so far (`summary.json` says `interrupted`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

use anyhow::Context as _;
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::gt::OdometryCsvWriter;
use radar_io::{Pose2, StampedPose};
use radar_slam::{Slam, SlamError, SlamResult};

use crate::output::foxglove::{McapSink, Record};
use crate::output::loops;
use crate::output::metrics::{self, Metrics};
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
    /// gt/radar_odometry.csv).
    pub dataset: PathBuf,
    /// Output folder (created if needed). Default: `radar-slam-out/<dataset folder name>`.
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
    let output = match &args.output {
        Some(o) => o.clone(),
        None => default_output(&args.dataset),
    };
    let options = RunOptions {
        publish: args.publish.clone(),
        max_scans: args.max_scans,
        quiet: args.quiet,
    };
    let outcome = run_dataset(&args.dataset, &output, &config, &options)?;
    println!("outputs in {}", output.display());
    if let Some(reason) = outcome.stop_reason {
        anyhow::bail!("{reason}");
    }
    Ok(())
}

fn default_output(dataset: &Path) -> PathBuf {
    let name = dataset
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_owned()))
        .unwrap_or_else(|| "run".into());
    PathBuf::from("radar-slam-out").join(name)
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
/// run goes on (a slow or absent subscriber never blocks: see radar-ipc).
struct Publisher {
    inner: Option<radar_ipc::PosePublisher>,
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
        Ok(Publisher { inner })
    }

    fn publish(&mut self, kind: radar_ipc::PoseKind, pose: &StampedPose, progress: &Progress) {
        if let Some(p) = &self.inner {
            if let Err(e) = p.publish(kind, pose) {
                progress.println(&format!("pose publishing stopped: {e}"));
                self.inner = None;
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
    let dataset = Dataset::open(dataset_dir)?;
    if dataset.is_empty() {
        anyhow::bail!("{}: no radar scans (radar/*.png)", dataset_dir.display());
    }
    std::fs::create_dir_all(output).with_context(|| format!("{}", output.display()))?;
    let say = |line: &str| {
        if !options.quiet {
            eprintln!("{line}");
        }
    };
    for p in dataset.problems() {
        say(&p.to_string());
    }
    let interrupt_ok = install_interrupt_handler();
    INTERRUPTED.store(false, Ordering::SeqCst);
    if !interrupt_ok {
        say("note: Ctrl-C handler unavailable; interrupting will not keep outputs");
    }

    let out = &config.output;
    let mut slam = Slam::new(config.slam.clone())?;
    let mut odometry_csv = OdometryCsvWriter::create(output.join("odometry.csv"), true)?;
    let mcap = if out.mcap {
        Some(McapSink::create(&output.join("run.mcap"))?)
    } else {
        None
    };
    let mut imager = ScanImager::new(
        out.mcap_image_width_px,
        out.mcap_image_resolution_m,
        out.mcap_image_gain,
    );

    let total = options
        .max_scans
        .map(|m| m.min(dataset.len()))
        .unwrap_or(dataset.len());
    let stream = dataset.stream(StreamOptions {
        threads: out.decode_threads,
        end: Some(total),
        ..Default::default()
    });
    let mut progress = Progress::new(total, options.quiet);
    let mut publisher = Publisher::new(options.publish.as_deref(), out.publish_history)?;
    let mut corrections_dirty = false;
    let mut skipped: Vec<SkippedScan> = Vec::new();
    let mut stop_reason: Option<String> = None;
    let mut interrupted = false;
    let mut trajectory_dirty = false;
    let mut last_time_us = 0;
    let started = Instant::now();

    for (index, decoded) in stream {
        if INTERRUPTED.load(Ordering::SeqCst) {
            interrupted = true;
            progress.println("interrupted: finishing with the scans processed so far");
            break;
        }
        let radar_timestamp = dataset.scans()[index].radar_timestamp;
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
                skip(e.to_string(), &progress);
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
            odometry_csv.write(r)?;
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
    odometry_csv.finish()?;
    let result = slam.finish()?;
    for p in &result.trajectory {
        publisher.publish(radar_ipc::PoseKind::Optimised, p, &progress);
    }
    let wall_s = started.elapsed().as_secs_f64();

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
    let (odometry_metrics, optimised_metrics) = match dataset.ground_truth() {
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
        let gt = ground_truth_positions(&dataset, &result);
        let title = format!(
            "{}: {} scans, {} loop closures",
            dataset_dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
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
        dataset: dataset_dir.display().to_string(),
        scans_in_dataset: dataset.len(),
        scans_processed: processed,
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
        outputs,
    };
    summary::write(&output.join("summary.json"), &summary)?;
    report(&summary);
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
    println!(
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
            println!("{}", metrics::line(name, m));
        }
    };
    print("odometry ", &s.odometry_metrics);
    print("optimised", &s.optimised_metrics);
    if s.odometry_metrics.is_none() {
        println!("no ground truth: metrics not computed");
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

/// Ground-truth positions of the processed scans, in the first processed scan's frame.
fn ground_truth_positions(dataset: &Dataset, result: &SlamResult) -> Option<Vec<[f64; 2]>> {
    let gt = dataset.gt_trajectory();
    if gt.is_empty() {
        return None;
    }
    let by_ts: std::collections::HashMap<i64, Pose2> =
        gt.iter().map(|p| (p.radar_timestamp, p.pose)).collect();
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
