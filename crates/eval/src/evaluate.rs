//! Every metric of DESIGN.md section 4 over matched sequences, as one report.

use serde::Serialize;

use crate::ate::{ate, AteReport};
use crate::drift::{kitti_drift_sequences, DriftAverage, DriftOptions, DriftReport};
use crate::error::Result;
use crate::rpe::{frame_errors, summarise_frame_errors, FrameError, RpeReport};
use crate::sequences::MatchedSequence;
use crate::uncertainty::{mean_mahalanobis, MahalanobisReport};

/// Options of [`evaluate`].
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct EvalOptions {
    /// KITTI drift options (default: every 4 frames, 100..800 m).
    pub drift: DriftOptions,
}

/// Metrics of one matched sequence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SequenceReport {
    /// Frames (relative poses + 1).
    pub frames: usize,
    /// Radar timestamp of the first frame (us).
    pub first_radar_timestamp: i64,
    /// Radar timestamp of the last frame (us).
    pub last_radar_timestamp: i64,
    /// Time span of the frames, seconds.
    pub duration_s: f64,
    /// Ground-truth path length, metres.
    pub path_length_m: f64,
    /// KITTI drift averaged over this sequence's segments (`None` when shorter than the
    /// shortest segment).
    pub drift: Option<DriftAverage>,
    /// Absolute trajectory error after SE(2) alignment.
    pub ate: AteReport,
    /// Per-frame errors.
    pub rpe: RpeReport,
    /// Covariance consistency, when the estimate has covariances.
    pub mahalanobis: Option<MahalanobisReport>,
}

/// Metrics of all sequences.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvaluationReport {
    /// Per-sequence metrics, in input order.
    pub sequences: Vec<SequenceReport>,
    /// KITTI drift pooled over all segments and as the mean of per-sequence averages.
    pub drift: DriftReport,
    /// ATE over all frames of all sequences (each aligned on its own), metres.
    pub ate_rmse_m: f64,
    /// Per-frame errors of all sequences.
    pub rpe: RpeReport,
    /// Covariance consistency over all sequences, when the estimate has covariances.
    pub mahalanobis: Option<MahalanobisReport>,
    /// Total ground-truth path length, metres.
    pub path_length_m: f64,
}

impl EvaluationReport {
    /// One row of a markdown table: pooled drift % | deg/100 m | per-frame rmse m | per-frame
    /// rmse deg | ATE m | mean d^2 (`n/a` / NaN where not available). Header:
    /// [`EvaluationReport::TABLE_HEADER`].
    pub fn table_row(&self) -> String {
        let drift = self.drift.pooled;
        let opt =
            |v: Option<f64>, digits: usize| v.map_or("n/a".into(), |v| format!("{v:.digits$}"));
        format!(
            "{} | {} | {} | {} | {:.3} | {:.2}",
            opt(drift.map(|d| d.translation_pct), 3),
            opt(drift.map(|d| d.rotation_deg_per_100m), 3),
            opt(self.rpe.translation_m.map(|s| s.rmse), 4),
            opt(self.rpe.rotation_deg.map(|s| s.rmse), 4),
            self.ate_rmse_m,
            self.mahalanobis
                .and_then(|m| m.d2)
                .map_or(f64::NAN, |d| d.mean),
        )
    }

    /// Column names of [`EvaluationReport::table_row`].
    pub const TABLE_HEADER: &'static str =
        "drift % | deg/100 m | per-frame rmse m | per-frame rmse deg | ATE m | mean d2";
}

/// Evaluates matched sequences (empty sequences are ignored).
pub fn evaluate(sequences: &[MatchedSequence], options: &EvalOptions) -> Result<EvaluationReport> {
    let sequences: Vec<&MatchedSequence> = sequences
        .iter()
        .filter(|s| !s.gt_relative.is_empty())
        .collect();
    let absolute: Vec<_> = sequences
        .iter()
        .map(|s| (s.gt_absolute(), s.est_absolute()))
        .collect();
    let pairs: Vec<(&[_], &[_])> = absolute
        .iter()
        .map(|(g, e)| (g.as_slice(), e.as_slice()))
        .collect();
    let drift = kitti_drift_sequences(&pairs, &options.drift)?;

    let mut reports = Vec::with_capacity(sequences.len());
    let mut all_errors: Vec<FrameError> = Vec::new();
    let mut all_covariances = Vec::new();
    let (mut ate_sq, mut ate_n, mut total_length) = (0.0, 0usize, 0.0);
    for (k, s) in sequences.iter().enumerate() {
        let (gt_abs, est_abs) = &absolute[k];
        let ate = ate(gt_abs, est_abs)?;
        ate_sq += ate.translation_m.rmse.powi(2) * ate.frames as f64;
        ate_n += ate.frames;
        let errors = frame_errors(&s.gt_relative, &s.est_relative)?;
        let mahalanobis = if s.has_covariance() {
            Some(mean_mahalanobis(&errors, &s.est_covariance)?)
        } else {
            None
        };
        let path_length_m = crate::drift::path_distances(gt_abs)
            .last()
            .copied()
            .unwrap_or(0.0);
        total_length += path_length_m;
        let first = s.radar_timestamps[0];
        let last = s.radar_timestamps[s.frames() - 1];
        reports.push(SequenceReport {
            frames: s.frames(),
            first_radar_timestamp: first,
            last_radar_timestamp: last,
            duration_s: (last - first) as f64 * 1e-6,
            path_length_m,
            drift: drift.per_sequence[k],
            ate,
            rpe: summarise_frame_errors(&errors),
            mahalanobis,
        });
        all_errors.extend(errors);
        all_covariances.extend(s.est_covariance.iter().copied());
    }
    let mahalanobis = if sequences.iter().any(|s| s.has_covariance()) {
        Some(mean_mahalanobis(&all_errors, &all_covariances)?)
    } else {
        None
    };
    Ok(EvaluationReport {
        sequences: reports,
        drift,
        ate_rmse_m: if ate_n > 0 {
            (ate_sq / ate_n as f64).sqrt()
        } else {
            0.0
        },
        rpe: summarise_frame_errors(&all_errors),
        mahalanobis,
        path_length_m: total_length,
    })
}
