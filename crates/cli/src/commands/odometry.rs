//! `radar-slam odometry`: radar odometry over a dataset, written as a gt-format CSV with covariances.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::{PolarScan, RelativePose};
use radar_keypoints::{KeypointOdometry, KeypointOdometryConfig};
use radar_odom::{DenseOdometry, DenseOdometryConfig, MaskConfig, MatchMode};

use crate::output::odometry_csv::{HealthCounts, OdometryCsv};
use crate::output::progress::Progress;
use radar_odom::{FrameHealth, HealthReason};

/// Which odometry front end to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Masking-by-Moving dense FFT correlation (radar-odom).
    Dense,
    /// Keypoint detection, matching and weighted SVD (radar-keypoints).
    Keypoints,
}

/// Arguments of `radar-slam odometry`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset folder in the Oxford layout (`radar/<ts>.png`, `radar.timestamps`).
    pub dataset: PathBuf,
    /// Output CSV (gt format plus covariance and health columns), written row by row.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Odometry front end.
    #[arg(long, value_enum, default_value_t = Method::Dense)]
    pub method: Method,
    /// Dense mask: `raw`, `classical`, or the path of a single-input `.onnx` mask model.
    /// Default: the configuration's (classical).
    #[arg(long)]
    pub mask: Option<String>,
    /// Cartesian resolution of the dense matcher, metres per pixel. Default: the
    /// configuration's (0.4).
    #[arg(long)]
    pub resolution: Option<f64>,
    /// Fast mode: yaw window about the motion prior (default).
    #[arg(long, conflicts_with = "exact")]
    pub fast: bool,
    /// Exact mode: the whole correlation volume (the reference; slower).
    #[arg(long)]
    pub exact: bool,
    /// Dense odometry configuration TOML (e.g. written by `radar-slam calibrate`).
    #[arg(short, long)]
    pub config: Option<PathBuf>,
    /// No progress output.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Reads a dense configuration file, or the defaults.
pub fn load_dense_config(path: Option<&Path>) -> anyhow::Result<DenseOdometryConfig> {
    match path {
        None => Ok(DenseOdometryConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            DenseOdometryConfig::from_toml_str(&text).with_context(|| format!("{}", p.display()))
        }
    }
}

/// Applies the command-line overrides to a dense configuration.
fn dense_config(args: &Args) -> anyhow::Result<DenseOdometryConfig> {
    let mut c = load_dense_config(args.config.as_deref())?;
    if let Some(m) = &args.mask {
        c.mask = match m.as_str() {
            "raw" => MaskConfig::Raw,
            "classical" => MaskConfig::default(),
            path if path.ends_with(".onnx") => MaskConfig::Learned {
                model: PathBuf::from(path),
            },
            other => anyhow::bail!(
                "--mask {other}: expected `raw`, `classical` or a path to an .onnx mask model"
            ),
        };
    }
    if let Some(r) = args.resolution {
        c.matcher.resolution_m = r;
    }
    if args.exact {
        c.matcher.mode = MatchMode::Exact;
    } else if args.fast {
        c.matcher.mode = MatchMode::Fast;
    }
    c.validate()?;
    Ok(c)
}

/// One of the odometry front ends, scans in, relative poses out.
enum FrontEnd {
    Dense(Box<DenseOdometry>),
    Keypoints(Box<KeypointOdometry>),
}

impl FrontEnd {
    /// The relative pose of `scan` and its health.
    fn process(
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

/// Runs `radar-slam odometry`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dataset = Dataset::open(&args.dataset)?;
    let mut front = match args.method {
        Method::Dense => FrontEnd::Dense(Box::new(DenseOdometry::new(dense_config(&args)?)?)),
        Method::Keypoints => {
            if args.mask.is_some()
                || args.resolution.is_some()
                || args.exact
                || args.config.is_some()
            {
                anyhow::bail!(
                    "--mask, --resolution, --exact and --config apply to --method dense only"
                );
            }
            FrontEnd::Keypoints(Box::new(KeypointOdometry::new(
                KeypointOdometryConfig::default(),
            )?))
        }
    };
    let mut writer = OdometryCsv::create(&args.output)?;
    let mut health = HealthCounts::default();
    let total = dataset.len();
    let mut progress = Progress::new(total, args.quiet);
    let started = Instant::now();
    let (mut poses, mut decode_errors, mut odom_errors) = (0usize, 0usize, 0usize);
    for (done, (i, scan)) in dataset.stream(StreamOptions::default()).enumerate() {
        match scan {
            Err(e) => {
                decode_errors += 1;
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
                    odom_errors += 1;
                    progress.println(&format!("scan {i}: odometry failed: {e:#}"));
                }
            },
        }
        progress.update(done + 1, || format!("{poses} poses"));
    }
    progress.finish();
    writer.finish()?;
    let secs = started.elapsed().as_secs_f64();
    if !args.quiet {
        eprintln!(
            "{} scans, {poses} relative poses written to {}, {decode_errors} unreadable, \
             {odom_errors} failed, {secs:.1} s ({:.1} scans/s)",
            total,
            args.output.display(),
            total as f64 / secs.max(1e-9)
        );
        let counts: Vec<String> = health
            .reasons
            .iter()
            .map(|(r, n)| format!("{r} {n}"))
            .collect();
        eprintln!("health: {}", counts.join(", "));
    }
    Ok(())
}
