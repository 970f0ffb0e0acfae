//! KITTI odometry drift (DESIGN.md section 4), exactly as the KITTI devkit and pyboreas.
//!
//! For every start frame (every `step_frames` frames) and every segment length `len` of
//! ground-truth path, the last frame is the first one whose path distance from the start is
//! strictly greater than `len` (the devkit's `lastFrameFromSegmentLength`: `dist[i] >
//! dist[first] + len`); segments that run past the end are skipped. With
//! `dX = inv(X_first) * X_last`, the error is `E = inv(dEST) * dGT`; the translational error
//! is `|t_E| / len` and the rotational error `|angle(R_E)| / len`.
//!
//! Two averages are reported: pooled over all segments of all sequences (the KITTI devkit's
//! figure) and the mean of per-sequence averages (pyboreas' figure). Translation in percent,
//! rotation in degrees per 100 m and per metre.

use radar_io::Pose2;
use serde::Serialize;

use crate::error::{EvalError, Result};
use crate::geometry::{check_finite, check_same_len};

/// Options of the drift metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriftOptions {
    /// Start a segment every this many frames. Default 4 (1 s at the radar's 4 Hz; the
    /// devkit's 10 is 1 s at KITTI's 10 Hz).
    pub step_frames: usize,
    /// Segment lengths of ground-truth path, metres. Default 100, 200, ..., 800.
    pub lengths_m: Vec<f64>,
}

impl Default for DriftOptions {
    fn default() -> Self {
        DriftOptions {
            step_frames: 4,
            lengths_m: (1..=8).map(|k| 100.0 * k as f64).collect(),
        }
    }
}

impl DriftOptions {
    fn validate(&self) -> Result<()> {
        if self.step_frames == 0 {
            return Err(EvalError::InvalidOption(
                "drift step_frames must be at least 1".into(),
            ));
        }
        if self.lengths_m.is_empty() || self.lengths_m.iter().any(|l| !(l.is_finite() && *l > 0.0))
        {
            return Err(EvalError::InvalidOption(format!(
                "drift lengths_m must be non-empty, finite and positive, got {:?}",
                self.lengths_m
            )));
        }
        Ok(())
    }
}

/// The error over one segment of ground-truth path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentError {
    /// Index of the segment's first frame.
    pub first_frame: usize,
    /// Index of the segment's last frame.
    pub last_frame: usize,
    /// Nominal segment length (one of the options' lengths), metres.
    pub length_m: f64,
    /// `|t_E|`, metres.
    pub translation_error_m: f64,
    /// `|angle(R_E)|`, radians in [0, pi].
    pub rotation_error_rad: f64,
}

impl SegmentError {
    /// `|t_E| / len`, dimensionless (multiply by 100 for percent).
    pub fn translation_ratio(&self) -> f64 {
        self.translation_error_m / self.length_m
    }

    /// `|angle(R_E)| / len`, radians per metre.
    pub fn rotation_rad_per_m(&self) -> f64 {
        self.rotation_error_rad / self.length_m
    }
}

/// Averages over a set of segments, in the units the literature reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DriftAverage {
    /// Number of segments averaged (for a mean of sequences: number of sequences).
    pub count: usize,
    /// Mean translational error, percent.
    pub translation_pct: f64,
    /// Mean rotational error, degrees per 100 m.
    pub rotation_deg_per_100m: f64,
    /// Mean rotational error, degrees per metre.
    pub rotation_deg_per_m: f64,
}

impl DriftAverage {
    /// Mean of `segments`; `None` when empty.
    pub fn of_segments(segments: &[SegmentError]) -> Option<Self> {
        if segments.is_empty() {
            return None;
        }
        let n = segments.len() as f64;
        let t = segments
            .iter()
            .map(SegmentError::translation_ratio)
            .sum::<f64>()
            / n;
        let r = segments
            .iter()
            .map(SegmentError::rotation_rad_per_m)
            .sum::<f64>()
            / n;
        Some(Self::from_ratios(segments.len(), t, r))
    }

    /// The mean of several averages, each weighted equally (pyboreas' mean of sequences);
    /// `None` when empty.
    pub fn mean_of(averages: &[DriftAverage]) -> Option<Self> {
        if averages.is_empty() {
            return None;
        }
        let n = averages.len() as f64;
        Some(DriftAverage {
            count: averages.len(),
            translation_pct: averages.iter().map(|a| a.translation_pct).sum::<f64>() / n,
            rotation_deg_per_100m: averages
                .iter()
                .map(|a| a.rotation_deg_per_100m)
                .sum::<f64>()
                / n,
            rotation_deg_per_m: averages.iter().map(|a| a.rotation_deg_per_m).sum::<f64>() / n,
        })
    }

    fn from_ratios(count: usize, translation_ratio: f64, rotation_rad_per_m: f64) -> Self {
        let deg_per_m = rotation_rad_per_m.to_degrees();
        DriftAverage {
            count,
            translation_pct: 100.0 * translation_ratio,
            rotation_deg_per_100m: 100.0 * deg_per_m,
            rotation_deg_per_m: deg_per_m,
        }
    }
}

/// The average over the segments of one nominal length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LengthDrift {
    /// Nominal segment length, metres.
    pub length_m: f64,
    /// The average over the segments of this length.
    pub average: DriftAverage,
}

/// Drift of one or several sequences.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriftReport {
    /// Average over all segments of all sequences (KITTI devkit); `None` when no sequence
    /// is as long as the shortest segment length.
    pub pooled: Option<DriftAverage>,
    /// Mean of the per-sequence averages (pyboreas), over the sequences with segments.
    pub mean_of_sequences: Option<DriftAverage>,
    /// Per-sequence averages, in input order (`None` for a sequence too short).
    pub per_sequence: Vec<Option<DriftAverage>>,
    /// Pooled averages per nominal length (only lengths that have segments).
    pub per_length: Vec<LengthDrift>,
    /// Total number of segments.
    pub segments: usize,
}

/// Cumulative ground-truth path length at each frame, metres (the devkit's
/// `trajectoryDistances`).
pub fn path_distances(poses: &[Pose2]) -> Vec<f64> {
    let mut dist = Vec::with_capacity(poses.len());
    let mut total = 0.0;
    for (i, p) in poses.iter().enumerate() {
        if i > 0 {
            total += (p.translation.vector - poses[i - 1].translation.vector).norm();
        }
        dist.push(total);
    }
    dist
}

/// The devkit's `lastFrameFromSegmentLength`: the first frame `i >= first` with
/// `dist[i] > dist[first] + length`, if any.
pub fn last_frame_of_segment(dist: &[f64], first: usize, length: f64) -> Option<usize> {
    (first..dist.len()).find(|&i| dist[i] > dist[first] + length)
}

/// Every segment error of one sequence of absolute poses `X_k` (any common origin each;
/// `gt[k]` and `est[k]` belong to the same frame k).
pub fn sequence_segments(
    gt: &[Pose2],
    est: &[Pose2],
    options: &DriftOptions,
) -> Result<Vec<SegmentError>> {
    options.validate()?;
    check_same_len(gt, est, "poses")?;
    check_finite(gt, "ground-truth pose")?;
    check_finite(est, "estimated pose")?;
    let dist = path_distances(gt);
    let mut segments = Vec::new();
    for first in (0..gt.len()).step_by(options.step_frames) {
        for &length in &options.lengths_m {
            let Some(last) = last_frame_of_segment(&dist, first, length) else {
                continue;
            };
            let d_gt = gt[first].inverse() * gt[last];
            let d_est = est[first].inverse() * est[last];
            let error = d_est.inverse() * d_gt;
            segments.push(SegmentError {
                first_frame: first,
                last_frame: last,
                length_m: length,
                translation_error_m: error.translation.vector.norm(),
                rotation_error_rad: error.rotation.angle().abs(),
            });
        }
    }
    Ok(segments)
}

/// KITTI drift of one sequence of absolute poses (see [`kitti_drift_sequences`]).
pub fn kitti_drift(gt: &[Pose2], est: &[Pose2], options: &DriftOptions) -> Result<DriftReport> {
    kitti_drift_sequences(&[(gt, est)], options)
}

/// KITTI drift over several sequences, each a pair (ground truth, estimate) of absolute
/// poses of the same frames.
pub fn kitti_drift_sequences(
    sequences: &[(&[Pose2], &[Pose2])],
    options: &DriftOptions,
) -> Result<DriftReport> {
    let mut all = Vec::new();
    let mut per_sequence = Vec::with_capacity(sequences.len());
    for (gt, est) in sequences {
        let segments = sequence_segments(gt, est, options)?;
        per_sequence.push(DriftAverage::of_segments(&segments));
        all.extend(segments);
    }
    let per_length = options
        .lengths_m
        .iter()
        .filter_map(|&length| {
            let of_length: Vec<SegmentError> = all
                .iter()
                .copied()
                .filter(|s| s.length_m == length)
                .collect();
            DriftAverage::of_segments(&of_length).map(|average| LengthDrift {
                length_m: length,
                average,
            })
        })
        .collect();
    let with_segments: Vec<DriftAverage> = per_sequence.iter().flatten().copied().collect();
    Ok(DriftReport {
        pooled: DriftAverage::of_segments(&all),
        mean_of_sequences: DriftAverage::mean_of(&with_segments),
        per_sequence,
        per_length,
        segments: all.len(),
    })
}
