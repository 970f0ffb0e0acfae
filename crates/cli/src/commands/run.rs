//! `radar-slam run`: run the full SLAM pipeline on a dataset, or on scans arriving over
//! shared memory, and write every output.
//!
//! The session itself (sources, sinks, skip policy, progress, `summary.json`) is the library
//! type [`radar_session::Session`]; this module parses the arguments, picks the source and
//! adds the sinks. Scan sources ([`ScanInput`]), one code path for both:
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
//! Policy for bad scans: see [`radar_session::session`] (skipped scans are listed in
//! `summary.json`; more than `output.max_skipped_scans` stop the run and the command fails).
//!
//! Ctrl-C stops after the current scan: the background work is drained and every output is
//! written for the scans processed so far (`summary.json` says `interrupted`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use anyhow::Context as _;
use radar_session::output::settings::RunConfig;
use radar_session::output::summary::{self, Summary};
use radar_session::{FolderSource, ScanSource, Session};

use super::run_ipc::{PublisherSink, SharedSource};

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
    /// Save this session's keyframes as a new map (SQLite file; replaced atomically).
    #[arg(long, value_name = "MAP", conflicts_with = "map")]
    pub save_map: Option<PathBuf>,
    /// Localise against this prior map: writes poses_map.csv and localisation.json.
    #[arg(long, value_name = "MAP")]
    pub map: Option<PathBuf>,
    /// With --map: merge this session into the map (inter-session edges, thinning).
    #[arg(long, requires = "map")]
    pub update_map: bool,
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
        save_map: args.save_map.clone(),
        map: args.map.clone(),
        update_map: args.update_map,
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

/// Options of [`run_dataset`] besides the configuration.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Process at most this many scans.
    pub max_scans: Option<usize>,
    /// No progress output.
    pub quiet: bool,
    /// Publish every pose over iceoryx2 on this service.
    pub publish: Option<String>,
    /// `--save-map`: write the session as a new map here.
    pub save_map: Option<PathBuf>,
    /// `--map`: localise against this map.
    pub map: Option<PathBuf>,
    /// `--update-map`: merge the session into `map`.
    pub update_map: bool,
}

/// What a run produced, for callers such as `demo`.
pub struct RunOutcome {
    /// The summary written to `summary.json`.
    pub summary: Summary,
    /// Why the run stopped early with an error (too many bad scans), if it did.
    pub stop_reason: Option<String>,
}

/// The Ctrl-C flag, and whether the handler could be installed (once per process).
fn interrupt_flag() -> (Arc<AtomicBool>, bool) {
    static FLAG: OnceLock<(Arc<AtomicBool>, bool)> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let raised = flag.clone();
        let installed = ctrlc::set_handler(move || {
            if raised.swap(true, Ordering::SeqCst) {
                // A second Ctrl-C: stop now.
                std::process::exit(130);
            }
        })
        .is_ok();
        (flag, installed)
    })
    .clone()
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

/// Runs the pipeline over a scan source, writes every output into `output` and prints the
/// result lines.
pub fn run_input(
    input: &ScanInput,
    output: &Path,
    config: &RunConfig,
    options: &RunOptions,
) -> anyhow::Result<RunOutcome> {
    let (stop, handler_installed) = interrupt_flag();
    let mut source: Box<dyn ScanSource> = match input {
        ScanInput::Folder(dir) => Box::new(FolderSource::open(
            dir,
            options.max_scans,
            config.output.decode_threads,
        )?),
        ScanInput::Shared {
            service,
            ground_truth,
            idle_timeout,
        } => Box::new(SharedSource::new(
            service,
            ground_truth.as_deref(),
            *idle_timeout,
            stop.clone(),
        )?),
    };
    stop.store(false, Ordering::SeqCst);
    if !handler_installed && !options.quiet {
        eprintln!("note: Ctrl-C handler unavailable; interrupting will not keep outputs");
    }
    let mut builder = Session::builder(config, output)
        .quiet(options.quiet)
        .max_scans(options.max_scans)
        .stop_flag(stop)
        .standard_sinks();
    // one publisher per service: the pipeline's poses and, with --map, the prior-map poses
    let publisher = match &options.publish {
        Some(service) => Some(Arc::new(
            radar_ipc::PosePublisher::new(service, config.output.publish_history)
                .with_context(|| format!("--publish {service}"))?,
        )),
        None => None,
    };
    if let Some(publisher) = publisher.clone() {
        builder = builder.sink(move |_, config| {
            Ok(Box::new(PublisherSink::new(
                publisher,
                config.output.publish_corrections_every_scans,
            )))
        });
    }
    let session_name = match input {
        ScanInput::Folder(dir) => dir.display().to_string(),
        ScanInput::Shared { service, .. } => service.clone(),
    };
    if let Some(path) = options.save_map.clone() {
        let name = session_name.clone();
        builder = builder.sink(move |_, config| {
            Ok(Box::new(super::run_map::MapWriter::new(
                &path,
                &name,
                &config.slam.place_recognition,
            )?))
        });
    }
    if let Some(path) = options.map.clone() {
        let (name, update) = (session_name.clone(), options.update_map);
        builder = builder.sink(move |_, config| {
            Ok(Box::new(super::run_map::MapLocaliser::new(
                &path,
                &name,
                update,
                &config.localisation,
                &config.merge,
                publisher,
            )?))
        });
    }
    let outcome = builder.build()?.run(source.as_mut())?;
    for line in summary::result_lines(&outcome.summary)
        .iter()
        .chain(&outcome.lines)
    {
        say!("{line}");
    }
    Ok(RunOutcome {
        summary: outcome.summary,
        stop_reason: outcome.stop_reason,
    })
}
