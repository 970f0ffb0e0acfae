//! Place recognition: recall@1 and precision of loop-closure candidates against gt positions.
//!
//! A query frame *has a revisit* when some admissible candidate lies within `radius_m` of it
//! (ground-truth positions). Candidates are the frames at least `exclude_window_s` away in
//! time (and, with `only_earlier`, before the query: an online loop-closure index only holds
//! the past). A reported match is *correct* when it is admissible and within `radius_m`.
//!
//! - recall@1 = correct top-1 matches / queries that have a revisit;
//! - precision = correct matches / matches reported (over all queries; a match to a query
//!   without revisit, or to an inadmissible candidate, is a false positive).

use nalgebra::Vector2;
use radar_io::TimestampUs;
use serde::Serialize;

use crate::error::{EvalError, Result};

/// Options of the place-recognition metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlaceRecognitionOptions {
    /// A match is correct within this distance of the query, metres. Default 5.
    pub radius_m: f64,
    /// Candidates closer in time than this to the query are excluded, seconds. Default 30.
    pub exclude_window_s: f64,
    /// Only frames before the query are candidates. Default true.
    pub only_earlier: bool,
}

impl Default for PlaceRecognitionOptions {
    fn default() -> Self {
        PlaceRecognitionOptions {
            radius_m: 5.0,
            exclude_window_s: 30.0,
            only_earlier: true,
        }
    }
}

/// The top-1 answer of the place index for one query frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PlaceQuery {
    /// Index of the query frame.
    pub query: usize,
    /// Index of the top-1 matched frame, or `None` when the index returned nothing (or
    /// nothing above its threshold).
    pub matched: Option<usize>,
}

/// Place-recognition scores.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlaceRecognitionReport {
    /// Queries evaluated.
    pub queries: usize,
    /// Queries that have a revisit (a true candidate exists).
    pub revisits: usize,
    /// Queries with a revisit whose top-1 match is correct.
    pub correct_at_1: usize,
    /// `correct_at_1 / revisits` (`None` without revisits).
    pub recall_at_1: Option<f64>,
    /// Matches reported (queries with `matched.is_some()`).
    pub matches: usize,
    /// Reported matches that are correct.
    pub true_positives: usize,
    /// `true_positives / matches` (`None` without matches).
    pub precision: Option<f64>,
}

/// Scores `queries` against ground-truth `positions` (metres) and `timestamps` (us) of
/// every frame, indexed like the queries.
pub fn place_recognition(
    positions: &[Vector2<f64>],
    timestamps: &[TimestampUs],
    queries: &[PlaceQuery],
    options: &PlaceRecognitionOptions,
) -> Result<PlaceRecognitionReport> {
    if positions.len() != timestamps.len() {
        return Err(EvalError::LengthMismatch {
            what: "positions and timestamps",
            gt: positions.len(),
            est: timestamps.len(),
        });
    }
    let non_negative = |v: f64| v.is_finite() && v >= 0.0;
    if !non_negative(options.radius_m) || !non_negative(options.exclude_window_s) {
        return Err(EvalError::InvalidOption(format!(
            "place recognition radius {} m and window {} s must be finite and >= 0",
            options.radius_m, options.exclude_window_s
        )));
    }
    if let Some(i) = positions
        .iter()
        .position(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(EvalError::NonFinite {
            what: "ground-truth position",
            index: i,
        });
    }
    let n = positions.len();
    let out_of_range = |i: usize| {
        EvalError::InvalidOption(format!(
            "place query refers to frame {i} but there are {n} frames"
        ))
    };
    let window_us = options.exclude_window_s * 1e6;
    let admissible = |q: usize, c: usize| -> bool {
        let dt = (timestamps[q] - timestamps[c]) as f64;
        (!options.only_earlier || c < q) && dt.abs() >= window_us
    };
    let close = |q: usize, c: usize| (positions[q] - positions[c]).norm() <= options.radius_m;

    let mut report = PlaceRecognitionReport {
        queries: queries.len(),
        revisits: 0,
        correct_at_1: 0,
        recall_at_1: None,
        matches: 0,
        true_positives: 0,
        precision: None,
    };
    for q in queries {
        if q.query >= n {
            return Err(out_of_range(q.query));
        }
        let has_revisit = (0..n).any(|c| admissible(q.query, c) && close(q.query, c));
        let correct = match q.matched {
            Some(m) if m >= n => return Err(out_of_range(m)),
            Some(m) => {
                report.matches += 1;
                admissible(q.query, m) && close(q.query, m)
            }
            None => false,
        };
        if correct {
            report.true_positives += 1;
        }
        if has_revisit {
            report.revisits += 1;
            if correct {
                report.correct_at_1 += 1;
            }
        }
    }
    report.recall_at_1 =
        (report.revisits > 0).then(|| report.correct_at_1 as f64 / report.revisits as f64);
    report.precision =
        (report.matches > 0).then(|| report.true_positives as f64 / report.matches as f64);
    Ok(report)
}
