//! DESIGN.md section 4 metrics of a run against the dataset's ground truth (radar-eval).

use radar_eval::{evaluate, match_to_ground_truth, EvalOptions, EvaluationReport};
use radar_io::RelativePose;
use serde::Serialize;

/// Metrics of one estimate (odometry or optimised) against gt.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Estimated relative poses with no gt between the same two scans.
    pub unmatched_rows: usize,
    /// Everything radar-eval reports.
    pub report: EvaluationReport,
}

/// Evaluates `estimate` (consecutive relative poses) against `ground_truth`; `None` when no
/// row could be matched.
pub fn evaluate_against(
    ground_truth: &[RelativePose],
    estimate: &[RelativePose],
) -> anyhow::Result<Option<Metrics>> {
    let matching = match_to_ground_truth(ground_truth, estimate);
    if matching.sequences.iter().all(|s| s.gt_relative.is_empty()) {
        return Ok(None);
    }
    let report = evaluate(&matching.sequences, &EvalOptions::default())?;
    Ok(Some(Metrics {
        unmatched_rows: matching.unmatched_estimates,
        report,
    }))
}

/// One line: drift (pooled KITTI) and ATE, or why drift is not available.
pub fn line(name: &str, m: &Metrics) -> String {
    let r = &m.report;
    let drift = match &r.drift.pooled {
        Some(d) => format!(
            "KITTI drift {:.2} % / {:.2} deg/100 m ({} segments; mean of sequences {})",
            d.translation_pct,
            d.rotation_deg_per_100m,
            d.count,
            r.drift
                .mean_of_sequences
                .map(|s| format!(
                    "{:.2} % / {:.2} deg/100 m",
                    s.translation_pct, s.rotation_deg_per_100m
                ))
                .unwrap_or_else(|| "n/a".into())
        ),
        None => format!(
            "KITTI drift n/a (path {:.1} m is shorter than the 100 m segments)",
            r.path_length_m
        ),
    };
    let rpe = r
        .rpe
        .translation_m
        .as_ref()
        .map(|s| format!(", per-frame error {:.3} m rms", s.rmse))
        .unwrap_or_default();
    let maha = r
        .mahalanobis
        .as_ref()
        .and_then(|m| m.d2.as_ref())
        .map(|d| format!(", mean Mahalanobis d^2 {:.2} (3 = calibrated)", d.mean))
        .unwrap_or_default();
    format!("{name}: {drift}, ATE {:.3} m rms{rpe}{maha}", r.ate_rmse_m)
}
