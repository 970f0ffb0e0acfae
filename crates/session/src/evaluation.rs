//! The evaluation of `radar-slam eval` as a library call: estimated relative poses of one or
//! more datasets against their ground truth (KITTI drift, ATE, per-frame errors).
//!
//! A dataset argument is a folder (Oxford: `gt/radar_odometry.csv`; Boreas / MulRan: their
//! absolute poses converted by radar-io) or a ground-truth CSV itself. Rows are matched to
//! the ground truth by the scans' radar timestamps (radar_eval::sequences); each unbroken
//! run is a sequence.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use radar_eval::{evaluate, match_to_ground_truth, EvalOptions, EvaluationReport};
use radar_io::RelativePose;
use serde::Serialize;

/// What was read for one `<dataset> <poses>` pair.
#[derive(Debug, Serialize)]
pub struct InputSummary {
    /// The ground-truth CSV used.
    pub ground_truth: PathBuf,
    /// The evaluated poses (a CSV path, or what the caller calls them).
    pub poses: PathBuf,
    /// Rows of the estimate.
    pub estimate_rows: usize,
    /// Rows whose two scans the ground truth does not span.
    pub unmatched_estimates: usize,
    /// Matched sequences (unbroken runs) from this pair.
    pub sequences: usize,
}

/// The whole evaluation (`radar-slam eval --json`).
#[derive(Debug, Serialize)]
pub struct EvalOutput {
    /// One entry per pair.
    pub inputs: Vec<InputSummary>,
    /// The options used.
    pub options: EvalOptions,
    /// Drift, ATE and per-frame errors over every sequence.
    pub report: EvaluationReport,
}

/// One estimate to evaluate: the dataset argument, a name for the poses, the poses.
pub struct EvalInput {
    /// A dataset folder or a ground-truth CSV.
    pub dataset: PathBuf,
    /// The poses' CSV (gt format), or their name in the output when `estimate` is given.
    pub poses: PathBuf,
    /// Estimated `T_{k-1,k}`; `None`: read from the `poses` CSV (after the ground truth).
    pub estimate: Option<Vec<RelativePose>>,
}

/// The ground truth of a dataset argument and the file it came from: a CSV file itself, an
/// Oxford folder's `gt/radar_odometry.csv`, or a Boreas / MulRan folder's absolute poses
/// converted to relative ones by radar-io.
pub fn read_ground_truth(dataset: &Path) -> anyhow::Result<(PathBuf, Vec<RelativePose>)> {
    let format = radar_io::DatasetFormat::detect(dataset);
    if dataset.is_dir() && format != radar_io::DatasetFormat::Oxford {
        let path = dataset.join(format.ground_truth_file());
        let opened = radar_io::Dataset::open_as(dataset, format)?;
        let Some(gt) = opened.ground_truth() else {
            anyhow::bail!(
                "{}: no ground truth (expected {})",
                dataset.display(),
                path.display()
            );
        };
        return Ok((path, gt.to_vec()));
    }
    let gt_path = if dataset.is_file() {
        dataset.to_path_buf()
    } else {
        dataset.join("gt").join("radar_odometry.csv")
    };
    if !gt_path.is_file() {
        anyhow::bail!(
            "{}: no ground truth (expected {})",
            dataset.display(),
            gt_path.display()
        );
    }
    let gt = radar_io::gt::read_odometry_csv(&gt_path)?;
    Ok((gt_path, gt))
}

/// Evaluates every input against its dataset's ground truth, pooled.
pub fn evaluate_estimates(
    inputs: &[EvalInput],
    options: EvalOptions,
) -> anyhow::Result<EvalOutput> {
    let mut summaries = Vec::new();
    let mut sequences = Vec::new();
    for input in inputs {
        let (gt_path, gt) = read_ground_truth(&input.dataset)?;
        let read;
        let estimate = match &input.estimate {
            Some(e) => e,
            None => {
                read = radar_io::gt::read_odometry_csv(&input.poses)?;
                &read
            }
        };
        let matching = match_to_ground_truth(&gt, estimate);
        summaries.push(InputSummary {
            ground_truth: gt_path,
            poses: input.poses.clone(),
            estimate_rows: estimate.len(),
            unmatched_estimates: matching.unmatched_estimates,
            sequences: matching.sequences.len(),
        });
        sequences.extend(matching.sequences);
    }
    if sequences.is_empty() {
        anyhow::bail!(
            "no estimated relative pose matches the ground truth by radar timestamps \
             (are the poses from this dataset?)"
        );
    }
    let report = evaluate(&sequences, &options).context("evaluating the poses")?;
    Ok(EvalOutput {
        inputs: summaries,
        options,
        report,
    })
}
