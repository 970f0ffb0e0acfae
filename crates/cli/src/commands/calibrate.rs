//! `radar-slam calibrate`: tune the softmax temperature so covariances are calibrated against gt.
//!
//! Runs the dense odometry over a dataset with ground truth, keeps the pose from the pose
//! temperature `beta`, and finds the covariance temperature `beta_cov` for which the mean
//! squared Mahalanobis distance of the per-frame errors is 3 (chi2, 3 dof). The result is
//! written into a dense odometry configuration TOML (`radar-slam odometry -c`).

use std::path::PathBuf;

use anyhow::Context as _;
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::se2::pose_to_xyyaw;
use radar_odom::{calibrate_beta_cov, BetaGrid, CalibrationFrame, DenseOdometry};
use serde::Serialize;

use super::odometry::load_dense_config;
use crate::output::progress::Progress;

/// Arguments of `radar-slam calibrate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset folder with ground truth (`gt/radar_odometry.csv`).
    pub dataset: PathBuf,
    /// Dense odometry configuration to start from (default: the built-in defaults).
    #[arg(short, long)]
    pub config: Option<PathBuf>,
    /// Where to write the calibrated configuration (default: the `--config` file, else
    /// `dense_odometry.toml`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Target mean squared Mahalanobis distance (3 for 3 dof).
    #[arg(long, default_value_t = 3.0)]
    pub target: f64,
    /// Use at most this many scans from the start of the dataset.
    #[arg(long)]
    pub max_scans: Option<usize>,
    /// Print one JSON object on stdout and nothing else there.
    #[arg(long)]
    pub json: bool,
    /// No progress output.
    #[arg(short, long)]
    pub quiet: bool,
}

/// What `--json` prints.
#[derive(Debug, Serialize)]
struct CalibrationOutput {
    frames: usize,
    beta: f64,
    beta_cov_before: f64,
    mean_d2_before: f64,
    beta_cov_after: f64,
    mean_d2_after: f64,
    converged: bool,
    config: PathBuf,
}

/// Calibration cells are gathered this far below the peak (weight `exp(-TAIL)`).
const TAIL: f64 = 20.0;
/// At most this many cells per frame are kept (the strongest).
const MAX_CELLS: usize = 50_000;

/// Runs `radar-slam calibrate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dataset = Dataset::open(&args.dataset)?;
    if dataset.ground_truth().is_none() {
        anyhow::bail!(
            "{}: no ground truth (gt/radar_odometry.csv) to calibrate against",
            args.dataset.display()
        );
    }
    let mut config = load_dense_config(args.config.as_deref())?;
    let beta = config.matcher.beta;
    let before = config.matcher.beta_cov;
    let grid = BetaGrid::log_spaced(
        beta.min(before) / 50.0,
        beta.max(before) * 20.0,
        BetaGrid::POINTS_PER_DECADE,
    )?;
    // run with the lowest temperature searched so that fast mode keeps every plane and cell
    // the calibration can need; the pose comes from `beta` and is unchanged
    let mut run_config = config.clone();
    run_config.matcher.beta_cov = grid.lowest();
    // at that temperature every match looks less certain than the motion prediction: no
    // fusion with it, or the poses calibrated would not be the matcher's
    run_config.reach.prediction_std_m = 0.0;
    let mut odo = DenseOdometry::new(run_config)?;
    let floors = (config.matcher.min_std_xy_m, config.matcher.min_std_yaw_rad);

    let end = args.max_scans.map(|m| m.min(dataset.len()));
    let total = end.unwrap_or(dataset.len());
    let mut progress = Progress::new(total, args.quiet || args.json);
    let mut frames = Vec::new();
    let opts = StreamOptions {
        end,
        ..StreamOptions::default()
    };
    for (done, (i, scan)) in dataset.stream(opts).enumerate() {
        progress.update(done + 1, || format!("{} frames", frames.len()));
        let scan = match scan {
            Ok(s) => s,
            Err(e) => {
                progress.println(&format!("scan {i}: skipped: {e}"));
                continue;
            }
        };
        let rel = match odo.process(&scan) {
            Ok(Some(r)) => r,
            Ok(None) => continue,
            Err(e) => {
                progress.println(&format!("scan {i}: odometry failed: {e}"));
                continue;
            }
        };
        let Some(gt) = dataset
            .gt_for_source(rel.source_radar_timestamp)
            .filter(|g| g.destination_radar_timestamp == rel.destination_radar_timestamp)
        else {
            continue;
        };
        let (estimate, truth) = volume_frame(&odo, &rel.pose, &gt.pose);
        frames.push(CalibrationFrame::from_volume(
            odo.matcher().volume(),
            estimate,
            truth,
            &grid,
            floors,
            TAIL,
            MAX_CELLS,
        ));
    }
    progress.finish();
    let report = calibrate_beta_cov(&frames, &grid, before, args.target)?;
    config.matcher.beta_cov = report.beta_cov_after;
    let out = args
        .output
        .clone()
        .or_else(|| args.config.clone())
        .unwrap_or_else(|| PathBuf::from("dense_odometry.toml"));
    let text = config.to_toml_string()?;
    radar_io::polar::write_atomically(&out, text.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    if args.json {
        let o = CalibrationOutput {
            frames: report.frames,
            beta,
            beta_cov_before: report.beta_cov_before,
            mean_d2_before: report.mean_d2_before,
            beta_cov_after: report.beta_cov_after,
            mean_d2_after: report.mean_d2_after,
            converged: report.converged,
            config: out,
        };
        say!("{}", serde_json::to_string(&o)?);
    } else {
        say!(
            "{} frames: mean Mahalanobis d^2 {:.3} at beta_cov {:.2} -> {:.3} at beta_cov {:.2} \
             (target {}; pose beta {beta}){}",
            report.frames,
            report.mean_d2_before,
            report.beta_cov_before,
            report.mean_d2_after,
            report.beta_cov_after,
            args.target,
            if report.converged {
                ""
            } else {
                "; target not reached within the search range"
            }
        );
        say!("calibrated configuration written to {}", out.display());
    }
    Ok(())
}

/// The estimate and truth, in the frame of the matcher's last volume, whose difference is the
/// error of `T_{k-1,k}`: with a keyframe match the volume is over `T_{kf,k}`, so the error
/// of the increment is turned into the keyframe's frame (the covariance of the increment is
/// the volume's turned the other way, so `d^2` is the increment's).
fn volume_frame(
    odo: &DenseOdometry,
    estimate: &radar_io::Pose2,
    truth: &radar_io::Pose2,
) -> (nalgebra::Vector3<f64>, nalgebra::Vector3<f64>) {
    let (e, t) = (pose_to_xyyaw(estimate), pose_to_xyyaw(truth));
    let Some(k) = odo.last_keyframe_match() else {
        return (e.into(), t.into());
    };
    let (s, c) = k.previous_in_keyframe.rotation.angle().sin_cos();
    let (dx, dy) = (e[0] - t[0], e[1] - t[1]);
    let dyaw = (e[2] - t[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    let m = pose_to_xyyaw(&k.in_keyframe);
    (
        m.into(),
        nalgebra::Vector3::new(
            m[0] - (c * dx - s * dy),
            m[1] - (s * dx + c * dy),
            m[2] - dyaw,
        ),
    )
}
