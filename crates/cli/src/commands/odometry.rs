//! `radar-slam odometry`: radar odometry over a dataset, written as a gt-format CSV with covariances.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use radar_keypoints::KeypointOdometryConfig;
use radar_odom::{DenseOdometryConfig, MaskConfig, MatchMode};
use radar_session::{run_odometry, FrontEnd};

/// Which odometry front end to run (radar-session's `OdometryMethod` as a CLI value).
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
    /// Configuration TOML. `--method dense`: a dense odometry configuration (e.g. written by
    /// `radar-slam calibrate`). `--method keypoints`: a run configuration (`radar-slam config
    /// --print-default`), of which `[odometry.keypoints]` is used, e.g. `model =
    /// "models/keypoints_utr_small.onnx"` for the learned front end.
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

/// The keypoint odometry configuration: `[odometry.keypoints]` of a run configuration file,
/// or the defaults.
pub fn keypoint_config(path: Option<&Path>) -> anyhow::Result<KeypointOdometryConfig> {
    match path {
        None => Ok(KeypointOdometryConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let config = radar_slam::SlamConfig::from_toml(&text)
                .with_context(|| format!("{} (a run configuration)", p.display()))?;
            Ok(config.odometry.keypoints)
        }
    }
}

/// Runs `radar-slam odometry`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let front = match args.method {
        Method::Dense => FrontEnd::dense(dense_config(&args)?)?,
        Method::Keypoints => {
            if args.mask.is_some() || args.resolution.is_some() || args.exact {
                anyhow::bail!("--mask, --resolution and --exact apply to --method dense only");
            }
            FrontEnd::keypoints(keypoint_config(args.config.as_deref())?)?
        }
    };
    let report = run_odometry(&args.dataset, &args.output, front, args.quiet, None)?;
    if !args.quiet {
        for line in report.result_lines() {
            eprintln!("{line}");
        }
    }
    Ok(())
}
