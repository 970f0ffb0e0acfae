//! `odometry.csv`: the gt format (`radar_io::gt::GT_COLUMNS`), the covariance columns
//! (`radar_io::gt::COVARIANCE_COLUMNS`), then the health of each estimate:
//!
//! - `health`: `ok`, `doubtful` (weaker evidence, or recovered by the wide search; the
//!   covariance still holds) or `failed` (no usable match: the step is the constant-velocity
//!   prediction with a large covariance; after an implausible match, that of a lost track);
//! - `health_reason`: `none`, `blank`, `saturated`, `frozen`, `too_few_returns`,
//!   `interpolated_rows`, `weak_peak`, `prior_disagreement`, `recovered`,
//!   `implausible_motion` or `clock_jump` (radar-odom's `HealthReason`).
//!
//! Both are empty when the odometry does not judge its estimates. Readers find columns by
//! header name (`radar_io::gt::read_odometry_csv` ignores the extra ones), so files of the
//! old format and this one read the same.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use radar_io::gt::{COVARIANCE_COLUMNS, GT_COLUMNS};
use radar_io::RelativePose;
use radar_odom::FrameHealth;

/// The health columns, after the covariance.
pub const HEALTH_COLUMNS: [&str; 2] = ["health", "health_reason"];

/// Writes `odometry.csv` row by row (each flushed, so an interrupted run leaves a readable
/// file).
pub struct OdometryCsv {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

impl OdometryCsv {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: impl AsRef<Path>) -> anyhow::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::create(&path).with_context(|| format!("{}", path.display()))?;
        let mut w = OdometryCsv {
            path,
            file: std::io::BufWriter::new(file),
        };
        let header: Vec<&str> = GT_COLUMNS
            .iter()
            .chain(&COVARIANCE_COLUMNS)
            .chain(&HEALTH_COLUMNS)
            .copied()
            .collect();
        w.put(&(header.join(",") + "\n"))?;
        Ok(w)
    }

    /// Appends `relative` (covariance cells empty without one) and its health.
    pub fn write(
        &mut self,
        relative: &RelativePose,
        health: Option<FrameHealth>,
    ) -> anyhow::Result<()> {
        let row = format_row(relative, health);
        self.put(&row)
    }

    /// Flushes and syncs the file to disk.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.file.flush()?;
        self.file
            .get_ref()
            .sync_all()
            .with_context(|| format!("{}", self.path.display()))
    }

    fn put(&mut self, text: &str) -> anyhow::Result<()> {
        self.file
            .write_all(text.as_bytes())
            .and_then(|_| self.file.flush())
            .with_context(|| format!("{}", self.path.display()))
    }
}

/// One data line (with its `\n`), floats in the shortest form that reads back exactly.
fn format_row(r: &RelativePose, health: Option<FrameHealth>) -> String {
    let mut s = radar_io::gt::format_odometry_fields(r, true);
    match health {
        Some(h) => {
            let _ = write!(s, ",{},{}", h.verdict.as_str(), h.reason.as_str());
        }
        None => s.push_str(",,"),
    }
    s.push('\n');
    s
}

/// Counts of the health verdicts and reasons over a run (`summary.json`'s
/// `odometry_health`).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct HealthCounts {
    /// Estimates per verdict (`ok`, `doubtful`, `failed`; absent when none).
    pub verdicts: std::collections::BTreeMap<String, usize>,
    /// Estimates per reason (`none`, `saturated`, ...; absent when none).
    pub reasons: std::collections::BTreeMap<String, usize>,
    /// Scans whose estimate was not `ok`: (radar timestamp, verdict, reason), in order.
    pub flagged: Vec<(i64, String, String)>,
}

impl HealthCounts {
    /// Counts one estimate of the scan at `radar_timestamp`.
    pub fn add(&mut self, radar_timestamp: i64, health: FrameHealth) {
        let (v, r) = (health.verdict.as_str(), health.reason.as_str());
        *self.verdicts.entry(v.to_string()).or_default() += 1;
        *self.reasons.entry(r.to_string()).or_default() += 1;
        if health != FrameHealth::OK {
            self.flagged
                .push((radar_timestamp, v.to_string(), r.to_string()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_odom::HealthReason;

    #[test]
    fn rows_read_back_with_the_gt_reader_and_carry_the_health() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("odometry.csv");
        let rel = RelativePose {
            source_timestamp: 2_000,
            destination_timestamp: 1_000,
            source_radar_timestamp: 1_900,
            destination_radar_timestamp: 900,
            pose: radar_io::pose_from_xyyaw(1.25, -0.5, 0.01),
            covariance: Some(nalgebra::Matrix3::from_diagonal_element(0.01)),
        };
        let mut w = OdometryCsv::create(&path).unwrap();
        w.write(&rel, Some(FrameHealth::OK)).unwrap();
        w.write(&rel, Some(FrameHealth::failed(HealthReason::Saturated)))
            .unwrap();
        w.write(&rel, None).unwrap();
        w.finish().unwrap();
        let back = radar_io::gt::read_odometry_csv(&path).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(back[1].source_timestamp, 2_000);
        assert!((back[1].pose.translation.vector - rel.pose.translation.vector).norm() < 1e-12);
        assert_eq!(back[1].covariance, rel.covariance);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].ends_with("cov_yawyaw,health,health_reason"));
        assert!(lines[1].ends_with(",ok,none"));
        assert!(lines[2].ends_with(",failed,saturated"));
        assert!(lines[3].ends_with(",,"));
    }
}
