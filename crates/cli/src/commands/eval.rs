//! `radar-slam eval`: evaluate poses against ground truth: KITTI drift, ATE, per-frame errors.
//!
//! Each input is a pair `<dataset> <poses.csv>`: the dataset folder (ground truth read from
//! `<dataset>/gt/radar_odometry.csv`; a path to a CSV file is used as the ground truth
//! itself) and an odometry CSV in the ground-truth format (relative poses `T_{k-1,k}`,
//! optional covariance columns). Rows are matched to the ground truth by the scans' radar
//! timestamps (radar_eval::sequences). Several pairs may be given: each unbroken run is a
//! sequence, drift is reported pooled over all segments (KITTI devkit) and as the mean of
//! per-sequence averages (pyboreas). The evaluation itself is
//! [`radar_session::evaluation`] (shared with the Python package).

use std::fmt::Write as _;
use std::path::PathBuf;

use radar_eval::{DriftAverage, DriftOptions, EvalOptions, Summary};
use radar_session::evaluation::{evaluate_estimates, EvalInput, EvalOutput};

/// Arguments of `radar-slam eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// `<dataset> <poses.csv>`, repeated for several sequences. The ground truth is
    /// `<dataset>/gt/radar_odometry.csv` (or `<dataset>` itself when it is a CSV file).
    #[arg(value_name = "DATASET POSES.csv", num_args = 2.., required = true)]
    pub inputs: Vec<PathBuf>,
    /// Start a drift segment every this many frames (4 = 1 s at 4 Hz).
    #[arg(long, default_value_t = 4)]
    pub step_frames: usize,
    /// Drift segment lengths of ground-truth path, metres, comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "100,200,300,400,500,600,700,800"
    )]
    pub lengths: Vec<f64>,
    /// Print one JSON object on stdout and nothing else there.
    #[arg(long)]
    pub json: bool,
}

/// Runs `radar-slam eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let output = evaluate_inputs(&args)?;
    if args.json {
        say!("{}", serde_json::to_string(&output)?);
    } else {
        crate::say_args(format_args!("{}", render_text(&output)));
    }
    Ok(())
}

fn evaluate_inputs(args: &Args) -> anyhow::Result<EvalOutput> {
    if args.inputs.len() % 2 != 0 {
        anyhow::bail!(
            "expected pairs of <dataset> <poses.csv>, got {} paths",
            args.inputs.len()
        );
    }
    let options = EvalOptions {
        drift: DriftOptions {
            step_frames: args.step_frames,
            lengths_m: args.lengths.clone(),
        },
    };
    let inputs: Vec<EvalInput> = args
        .inputs
        .chunks(2)
        .map(|pair| EvalInput {
            dataset: pair[0].clone(),
            poses: pair[1].clone(),
            estimate: None,
        })
        .collect();
    evaluate_estimates(&inputs, options)
}

fn drift_line(a: &Option<DriftAverage>) -> String {
    match a {
        Some(a) => format!(
            "{:.3} % | {:.4} deg/100 m | {:.6} deg/m",
            a.translation_pct, a.rotation_deg_per_100m, a.rotation_deg_per_m
        ),
        None => "n/a (shorter than the shortest segment)".into(),
    }
}

fn summary_line(s: &Option<Summary>, unit: &str, digits: usize) -> String {
    match s {
        Some(s) => format!(
            "mean {:.d$} median {:.d$} rmse {:.d$} max {:.d$}{}{unit}",
            s.mean,
            s.median,
            s.rmse,
            s.max,
            if unit.is_empty() { "" } else { " " },
            d = digits
        ),
        None => "n/a".into(),
    }
}

/// The human-readable report.
fn render_text(output: &EvalOutput) -> String {
    let r = &output.report;
    let mut t = String::new();
    for i in &output.inputs {
        let _ = writeln!(
            t,
            "{}: {} rows, {} unmatched, {} sequence(s) (gt {})",
            i.poses.display(),
            i.estimate_rows,
            i.unmatched_estimates,
            i.sequences,
            i.ground_truth.display()
        );
    }
    let frames: usize = r.sequences.iter().map(|s| s.frames).sum();
    let _ = writeln!(
        t,
        "evaluated {} sequence(s), {frames} frames, {:.1} m of gt path",
        r.sequences.len(),
        r.path_length_m
    );
    let d = &output.options.drift;
    let _ = writeln!(
        t,
        "KITTI drift ({} lengths {}..{} m, every {} frames, {} segments)",
        d.lengths_m.len(),
        d.lengths_m.first().copied().unwrap_or(0.0),
        d.lengths_m.last().copied().unwrap_or(0.0),
        d.step_frames,
        r.drift.segments
    );
    let _ = writeln!(
        t,
        "  pooled (KITTI devkit):      {}",
        drift_line(&r.drift.pooled)
    );
    let _ = writeln!(
        t,
        "  mean of sequences (pyboreas): {}",
        drift_line(&r.drift.mean_of_sequences)
    );
    for l in &r.drift.per_length {
        let _ = writeln!(
            t,
            "  {:>5.0} m ({:>5} segments): {}",
            l.length_m,
            l.average.count,
            drift_line(&Some(l.average))
        );
    }
    let _ = writeln!(t, "ATE after SE(2) alignment: {:.3} m rmse", r.ate_rmse_m);
    let _ = writeln!(
        t,
        "per-frame errors ({} frames): translation {}",
        r.rpe.frames,
        summary_line(&r.rpe.translation_m, "m", 4)
    );
    let _ = writeln!(
        t,
        "                              rotation {}",
        summary_line(&r.rpe.rotation_deg, "deg", 4)
    );
    if let Some(m) = &r.mahalanobis {
        let _ = writeln!(
            t,
            "Mahalanobis d^2 ({} frames, {} skipped; ~3 when calibrated): {}{}",
            m.frames,
            m.skipped,
            summary_line(&m.d2, "", 3),
            m.fraction_above_chi2_95
                .map(|f| format!(", {:.1} % above chi2(3) 95 %", 100.0 * f))
                .unwrap_or_default()
        );
    }
    for (k, s) in r.sequences.iter().enumerate() {
        let _ = writeln!(
            t,
            "sequence {k}: {} frames, {:.1} s, {:.1} m: drift {}; ATE {:.3} m; per-frame {:.4} m / {:.4} deg rmse",
            s.frames,
            s.duration_s,
            s.path_length_m,
            drift_line(&s.drift),
            s.ate.translation_m.rmse,
            s.rpe.translation_m.map(|x| x.rmse).unwrap_or(0.0),
            s.rpe.rotation_deg.map(|x| x.rmse).unwrap_or(0.0),
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_io::{se2::pose_from_xyyaw, RelativePose};

    fn drive(n: usize, scale: f64, with_cov: bool) -> Vec<RelativePose> {
        (0..n as i64)
            .map(|k| {
                let (dst, src) = (1_000_000 + 250_000 * k, 1_000_000 + 250_000 * (k + 1));
                RelativePose {
                    source_timestamp: src + 125_000,
                    destination_timestamp: dst + 125_000,
                    source_radar_timestamp: src,
                    destination_radar_timestamp: dst,
                    pose: pose_from_xyyaw(2.5 * scale, 0.01 * scale, 0.002),
                    covariance: with_cov.then(|| nalgebra::Matrix3::from_diagonal_element(1e-4)),
                }
            })
            .collect()
    }

    fn args(inputs: Vec<PathBuf>) -> Args {
        Args {
            inputs,
            step_frames: 4,
            lengths: (1..=8).map(|k| 100.0 * k as f64).collect(),
            json: true,
        }
    }

    #[test]
    fn one_percent_scale_error_end_to_end() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("gt")).unwrap();
        let gt_path = dir.path().join("gt/radar_odometry.csv");
        radar_io::gt::write_odometry_csv(&gt_path, &drive(500, 1.0, false), false).unwrap();
        let est_path = dir.path().join("odom.csv");
        radar_io::gt::write_odometry_csv(&est_path, &drive(500, 1.01, true), true).unwrap();

        let out = evaluate_inputs(&args(vec![dir.path().into(), est_path.clone()])).unwrap();
        let pooled = out.report.drift.pooled.unwrap();
        // 1 % of the chord, divided by the nominal length: slightly above 1 %
        assert!((pooled.translation_pct - 1.0).abs() < 0.03, "{pooled:?}");
        assert!(pooled.rotation_deg_per_100m.abs() < 1e-6);
        assert!(out.report.mahalanobis.is_some());
        let json = serde_json::to_string(&out).unwrap();
        let value: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(value["report"]["drift"]["pooled"]["translation_pct"].is_number());
        assert!(render_text(&out).contains("pooled (KITTI devkit)"));

        // the gt file itself as the dataset argument, twice: two sequences
        let two = evaluate_inputs(&args(vec![
            gt_path.clone(),
            est_path.clone(),
            gt_path,
            est_path,
        ]))
        .unwrap();
        assert_eq!(two.report.sequences.len(), 2);
        let mean = two.report.drift.mean_of_sequences.unwrap();
        assert!((mean.translation_pct - pooled.translation_pct).abs() < 1e-9);
    }

    #[test]
    fn unrelated_poses_and_missing_gt_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let gt_path = dir.path().join("gt.csv");
        radar_io::gt::write_odometry_csv(&gt_path, &drive(10, 1.0, false), false).unwrap();
        let mut other = drive(10, 1.0, false);
        for r in &mut other {
            r.source_radar_timestamp += 7;
            r.destination_radar_timestamp += 7;
        }
        let est_path = dir.path().join("odom.csv");
        radar_io::gt::write_odometry_csv(&est_path, &other, false).unwrap();
        let e = evaluate_inputs(&args(vec![gt_path.clone(), est_path.clone()])).unwrap_err();
        assert!(
            e.to_string().contains("no estimated relative pose matches"),
            "{e}"
        );
        let e =
            evaluate_inputs(&args(vec![dir.path().join("nowhere"), est_path.clone()])).unwrap_err();
        assert!(e.to_string().contains("no ground truth"), "{e}");
        let e = evaluate_inputs(&args(vec![gt_path.clone(), est_path, gt_path])).unwrap_err();
        assert!(e.to_string().contains("pairs"), "{e}");
    }
}
