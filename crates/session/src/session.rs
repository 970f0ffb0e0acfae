//! [`Session`]: one run of the pipeline over a [`ScanSource`] into [`Sink`]s, with progress,
//! interruption and the skip policy of `radar-slam run`, ending in `summary.json`.
//!
//! Policy for bad scans: a scan that cannot be read or decoded (corrupt PNG, wrong layout,
//! timestamps going backwards) or that the pipeline rejects is reported on stderr, skipped
//! and listed in `summary.json` (`scans_skipped`); the next scan is registered against the
//! last good one. More than `output.max_skipped_scans` skipped scans stop the run, keeping
//! valid outputs for the scans processed, and [`RunOutcome::stop_reason`] says so. A scan that
//! decodes but cannot be matched is not skipped: the odometry flags it `failed`.
//!
//! Interruption: when the stop flag is raised (the CLI's Ctrl-C handler) the session stops
//! after the current scan and every sink still finishes (`summary.json` says `interrupted`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use radar_io::Pose2;
use radar_slam::{Slam, SlamError};

use crate::error::Result;
use crate::output::metrics::{self, Metrics};
use crate::output::odometry_csv::HealthCounts;
use crate::output::poses;
use crate::output::progress::Progress;
use crate::output::settings::RunConfig;
use crate::output::summary::{self, SkippedScan, Summary};
use crate::sink::{FinishEvent, ScanEvent, Sink, SinkOutcome};
use crate::sinks::{LoopClosuresSink, McapOutput, OdometryCsvSink, PlotSink, TrajectorySink};
use crate::source::{ScanSource, SourceFailed, SourceItem};

/// What a session produced.
pub struct RunOutcome {
    /// The summary written to `summary.json`.
    pub summary: Summary,
    /// The optimised result (trajectory, keyframes, closures, odometry).
    pub result: radar_slam::SlamResult,
    /// Why the run stopped early with an error (too many bad scans, a failed stream).
    pub stop_reason: Option<String>,
    /// Lines the source and the sinks asked to print on stdout after the results.
    pub lines: Vec<String>,
}

/// Makes a sink once the output folder exists: `(output folder, configuration) -> sink`.
pub type SinkFactory = Box<dyn FnOnce(&Path, &RunConfig) -> Result<Box<dyn Sink>>>;

/// Builds a [`Session`]: the configuration, the output folder, options and sinks.
///
/// ```no_run
/// # use radar_session::{Session, FolderSource, RunConfig};
/// # fn main() -> Result<(), radar_session::SessionError> {
/// let config = RunConfig::default();
/// let mut source = FolderSource::open("data/tiny".as_ref(), None, config.output.decode_threads)?;
/// let outcome = Session::builder(&config, "out/tiny")
///     .quiet(true)
///     .standard_sinks()
///     .build()?
///     .run(&mut source)?;
/// println!("{} scans", outcome.summary.scans_processed);
/// # Ok(()) }
/// ```
pub struct SessionBuilder {
    config: RunConfig,
    output: PathBuf,
    quiet: bool,
    max_scans: Option<usize>,
    stop: Arc<AtomicBool>,
    slam: Option<Slam>,
    standard: bool,
    sinks: Vec<SinkFactory>,
}

impl SessionBuilder {
    /// No progress bar or stderr lines (results are still returned).
    pub fn quiet(mut self, quiet: bool) -> Self {
        self.quiet = quiet;
        self
    }

    /// Process at most this many scans (items read from the source, skipped ones included).
    pub fn max_scans(mut self, max_scans: Option<usize>) -> Self {
        self.max_scans = max_scans;
        self
    }

    /// Stop after the current scan once this flag is raised (e.g. by a Ctrl-C handler).
    pub fn stop_flag(mut self, stop: Arc<AtomicBool>) -> Self {
        self.stop = stop;
        self
    }

    /// Use this pipeline instead of `Slam::new(config.slam)` (e.g. one built with a prior map).
    pub fn slam(mut self, slam: Slam) -> Self {
        self.slam = Some(slam);
        self
    }

    /// Write the outputs of `radar-slam run`: `odometry.csv`, the trajectory files,
    /// `loop_closures.csv`, and as configured `run.mcap` and `trajectory.png`, in that
    /// order, before any sink added with [`sink`](Self::sink).
    pub fn standard_sinks(mut self) -> Self {
        self.standard = true;
        self
    }

    /// Adds a sink, created by `make(output folder, config)` once the folder exists.
    pub fn sink(
        mut self,
        make: impl FnOnce(&Path, &RunConfig) -> Result<Box<dyn Sink>> + 'static,
    ) -> Self {
        self.sinks.push(Box::new(make));
        self
    }

    /// Creates the output folder, the pipeline and the sinks.
    pub fn build(self) -> Result<Session> {
        let output = self.output;
        std::fs::create_dir_all(&output)
            .map_err(|e| anyhow::Error::new(e).context(output.display().to_string()))?;
        let slam = match self.slam {
            Some(s) => s,
            None => Slam::new(self.config.slam.clone())?,
        };
        let out = &self.config.output;
        let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
        if self.standard {
            sinks.push(Box::new(OdometryCsvSink::create(&output)?));
            sinks.push(Box::new(TrajectorySink));
            sinks.push(Box::new(LoopClosuresSink));
            if out.mcap {
                sinks.push(Box::new(McapOutput::create(&output, out)?));
            }
            if out.plot {
                sinks.push(Box::new(PlotSink));
            }
        }
        for make in self.sinks {
            sinks.push(make(&output, &self.config)?);
        }
        Ok(Session {
            config: self.config,
            output,
            quiet: self.quiet,
            max_scans: self.max_scans,
            stop: self.stop,
            slam,
            sinks,
        })
    }
}

/// One run of the pipeline: scans from a source, outputs into sinks, `summary.json` at the end.
pub struct Session {
    config: RunConfig,
    output: PathBuf,
    quiet: bool,
    max_scans: Option<usize>,
    stop: Arc<AtomicBool>,
    slam: Slam,
    sinks: Vec<Box<dyn Sink>>,
}

impl Session {
    /// A builder with no sinks (add [`SessionBuilder::standard_sinks`] for `run`'s files).
    pub fn builder(config: &RunConfig, output: impl AsRef<Path>) -> SessionBuilder {
        SessionBuilder {
            config: config.clone(),
            output: output.as_ref().to_path_buf(),
            quiet: false,
            max_scans: None,
            stop: Arc::new(AtomicBool::new(false)),
            slam: None,
            standard: false,
            sinks: Vec::new(),
        }
    }

    /// Runs to the end of the source (or `max_scans`, the stop flag, too many bad scans)
    /// and finishes every sink and `summary.json`.
    pub fn run(self, source: &mut dyn ScanSource) -> Result<RunOutcome> {
        let Session {
            config,
            output,
            quiet,
            max_scans,
            stop,
            mut slam,
            mut sinks,
        } = self;
        let out = &config.output;
        if !quiet {
            for line in source.notes() {
                eprintln!("{line}");
            }
        }
        let total = match source.expected_scans() {
            0 => max_scans.unwrap_or(0),
            n => n,
        };
        let mut progress = Progress::new(total, quiet);
        let mut health_counts = HealthCounts::default();
        let mut skipped: Vec<SkippedScan> = Vec::new();
        let mut stop_reason: Option<String> = None;
        let mut interrupted = false;
        let mut last_time_us = 0;
        let mut handled = 0usize;
        let started = Instant::now();
        const INTERRUPTED: &str = "interrupted: finishing with the scans processed so far";

        loop {
            if stop.load(Ordering::SeqCst) {
                interrupted = true;
                progress.println(INTERRUPTED);
                break;
            }
            if max_scans.is_some_and(|m| handled >= m) {
                break;
            }
            let item = match source.next_item() {
                Some(Ok(item)) => item,
                Some(Err(SourceFailed(reason))) => {
                    stop_reason = Some(reason);
                    break;
                }
                None => {
                    if stop.load(Ordering::SeqCst) {
                        interrupted = true;
                        progress.println(INTERRUPTED);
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
                skipped.len() > out.max_skipped_scans
            };
            let scan = match decoded {
                Ok(s) => s,
                Err(e) => {
                    if skip(e, &progress) {
                        stop_reason = Some(too_many(skipped.len()));
                        break;
                    }
                    continue;
                }
            };
            for sink in &mut sinks {
                sink.decoded(index, &scan);
            }
            let update = match slam.process(scan) {
                Ok(u) => u,
                Err(e @ (SlamError::BadScan(_) | SlamError::Odometry(_))) => {
                    if skip(e.to_string(), &progress) {
                        stop_reason = Some(too_many(skipped.len()));
                        break;
                    }
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            if let (Some(_), Some(h)) = (&update.odometry, update.health) {
                health_counts.add(update.radar_timestamp, h);
            }
            let event = ScanEvent {
                index,
                update: &update,
                slam: &slam,
                progress: &progress,
            };
            for sink in &mut sinks {
                sink.scan(&event)?;
            }
            last_time_us = update.timestamp;
            progress.update(index + 1, || {
                format!(
                    "{} keyframes, {} loop closures",
                    slam.stats().keyframes,
                    slam.loop_closures().len()
                )
            });
        }
        progress.finish();
        let end = source.end();
        let result = slam.finish()?;
        let wall_s = started.elapsed().as_secs_f64();

        let ground_truth = source.ground_truth();
        let gt_by_timestamp = source.gt_by_timestamp();
        let input_name = source.name();
        let event = FinishEvent {
            output: &output,
            result: &result,
            ground_truth,
            gt_by_timestamp: &gt_by_timestamp,
            input_name: &input_name,
            last_time_us,
            wall_s,
            progress: &progress,
        };
        let mut produced = SinkOutcome::default();
        for sink in sinks {
            let o = sink.finish(&event)?;
            produced.files.extend(o.files);
            produced.messages.extend(o.messages);
            produced.lines.extend(o.lines);
        }

        // Metrics against gt.
        let (odometry_metrics, optimised_metrics): (Option<Metrics>, Option<Metrics>) =
            match ground_truth {
                Some(gt) => (
                    metrics::evaluate_against(gt, &result.odometry)?,
                    metrics::evaluate_against(gt, &poses::relative_poses(&result.trajectory))?,
                ),
                None => (None, None),
            };
        let mut outputs = produced.files;
        outputs.push("summary.json".into());
        let processed = result.trajectory.len();
        let path: Vec<Pose2> = result.trajectory.iter().map(|p| p.pose).collect();
        let summary = Summary {
            dataset: source.description(),
            scans_in_dataset: end.scans_in_input,
            scans_processed: processed,
            scans_dropped: end.scans_dropped,
            scans_skipped: skipped,
            interrupted: interrupted || stop_reason.is_some(),
            stop_reason: stop_reason.clone(),
            wall_s,
            scans_per_s: processed as f64 / wall_s.max(1e-9),
            slam: result.stats.clone(),
            loop_closures: result.loop_closures.len(),
            mcap_messages: produced.messages,
            path_length_m: radar_io::path_length(&path),
            odometry_metrics,
            optimised_metrics,
            odometry_health: health_counts,
            outputs,
        };
        summary::write(&output.join("summary.json"), &summary)?;
        let lines = end.line.into_iter().chain(produced.lines).collect();
        Ok(RunOutcome {
            summary,
            result,
            stop_reason,
            lines,
        })
    }
}

fn too_many(n: usize) -> String {
    format!("stopped: {n} scans skipped (more than output.max_skipped_scans)")
}
