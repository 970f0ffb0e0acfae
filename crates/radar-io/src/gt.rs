//! The `radar_odometry.csv` format: the Oxford ground truth and our own odometry output.
//!
//! Columns (DESIGN.md section 2): `source_timestamp, destination_timestamp, x, y, z, roll,
//! pitch, yaw, source_radar_timestamp, destination_radar_timestamp`, optionally followed by
//! the covariance columns [`COVARIANCE_COLUMNS`]. Source is the later scan k, destination the
//! earlier scan k-1, and (x, y, yaw) is `T_{k-1,k}` (metres, radians). z, roll and pitch are
//! read (they must be numbers) but dropped: the poses are SE(2). Our writer writes them as 0.
//!
//! Reading is strict: a missing column, a cell that is not a number, a NaN or infinity, a
//! short row, or a row whose source scan is not later than its destination is an error that
//! names `file:line` and the column; except the row across a sensor restart (its clock reset):
//! a source earlier than every scan the file named before it (the rows are in recording
//! order, see `dataset::read_radar_timestamps`). Columns are found by header name, so extra columns are
//! allowed anywhere. Covariance cells are all six present or all six empty (no covariance).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Matrix3;

use crate::error::{IoError, Result};
use crate::polar::write_atomically;
use crate::se2::{pose_from_xyyaw, pose_to_xyyaw, RelativePose, TimestampUs};

/// The ten columns of the official ground truth, in their order.
pub const GT_COLUMNS: [&str; 10] = [
    "source_timestamp",
    "destination_timestamp",
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "yaw",
    "source_radar_timestamp",
    "destination_radar_timestamp",
];

/// The optional covariance columns (upper triangle of the 3x3 covariance over (x, y, yaw),
/// metres and radians), written after [`GT_COLUMNS`].
pub const COVARIANCE_COLUMNS: [&str; 6] = [
    "cov_xx",
    "cov_xy",
    "cov_xyaw",
    "cov_yy",
    "cov_yyaw",
    "cov_yawyaw",
];

/// Reads a `radar_odometry.csv` file (ground truth or our odometry output).
pub fn read_odometry_csv(path: impl AsRef<Path>) -> Result<Vec<RelativePose>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    parse_odometry_csv(&text, path)
}

/// Parses the text of a `radar_odometry.csv` file; `source` names it in errors.
///
/// Blank lines are skipped; `\r\n` line ends and a UTF-8 byte-order mark are accepted.
pub fn parse_odometry_csv(text: &str, source: &Path) -> Result<Vec<RelativePose>> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty());
    let err = |line: usize, reason: String| IoError::Parse {
        path: source.to_path_buf(),
        line,
        reason,
    };
    let Some((header_line, header)) = lines.next() else {
        return Err(err(1, "empty file: no header line".into()));
    };
    let layout = Layout::from_header(header).map_err(|r| err(header_line, r))?;
    let mut out: Vec<RelativePose> = Vec::new();
    let mut earliest = TimestampUs::MAX;
    for (line, text) in lines {
        let row = layout.parse_row(text).map_err(|r| err(line, r))?;
        let (source, destination) = (row.source_radar_timestamp, row.destination_radar_timestamp);
        // across a sensor restart the later scan is timed before everything so far
        let restart = source < destination && source < earliest && !out.is_empty();
        if source <= destination && !restart {
            return Err(err(
                line,
                format!(
                    "source scan {source} is not later than destination scan {destination} \
                     (source must be the later scan; across a sensor restart it is earlier \
                     than every scan named before it)"
                ),
            ));
        }
        earliest = earliest.min(source).min(destination);
        out.push(row);
    }
    Ok(out)
}

/// Indices `i` where row `i` does not continue row `i - 1` (its destination scan is not the
/// previous row's source scan). Empty for an unbroken chain such as the Oxford ground truth.
pub fn chain_breaks(relative: &[RelativePose]) -> Vec<usize> {
    (1..relative.len())
        .filter(|&i| {
            relative[i].destination_radar_timestamp != relative[i - 1].source_radar_timestamp
        })
        .collect()
}

/// Column positions found in a header.
struct Layout {
    /// Index of each of [`GT_COLUMNS`].
    gt: [usize; 10],
    /// Index of each of [`COVARIANCE_COLUMNS`], when the file has them.
    cov: Option<[usize; 6]>,
    /// Number of header fields (every row must have at least the used ones).
    fields: usize,
}

impl Layout {
    fn from_header(header: &str) -> std::result::Result<Self, String> {
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |want: &str| names.iter().position(|&n| n == want);
        let mut gt = [0; 10];
        for (slot, want) in gt.iter_mut().zip(GT_COLUMNS) {
            *slot = find(want).ok_or_else(|| {
                format!(
                    "missing column `{want}` in header (found: {})",
                    names.join(",")
                )
            })?;
        }
        let cov_found: Vec<Option<usize>> = COVARIANCE_COLUMNS.iter().map(|c| find(c)).collect();
        let cov = if cov_found.iter().all(Option::is_none) {
            None
        } else if let Some(k) = cov_found.iter().position(Option::is_none) {
            return Err(format!(
                "covariance columns incomplete: missing column `{}`",
                COVARIANCE_COLUMNS[k]
            ));
        } else {
            let mut idx = [0; 6];
            for (slot, f) in idx.iter_mut().zip(cov_found) {
                *slot = f.expect("checked above");
            }
            Some(idx)
        };
        Ok(Layout {
            gt,
            cov,
            fields: names.len(),
        })
    }

    fn parse_row(&self, text: &str) -> std::result::Result<RelativePose, String> {
        let cells: Vec<&str> = text.split(',').map(str::trim).collect();
        if cells.len() < self.fields {
            return Err(format!(
                "row has {} fields, the header has {}",
                cells.len(),
                self.fields
            ));
        }
        let int = |k: usize| -> std::result::Result<TimestampUs, String> {
            let cell = cells[self.gt[k]];
            cell.parse::<i64>().map_err(|_| {
                format!(
                    "column `{}`: `{cell}` is not an integer timestamp",
                    GT_COLUMNS[k]
                )
            })
        };
        let real = |name: &str, cell: &str| -> std::result::Result<f64, String> {
            let v: f64 = cell
                .parse()
                .map_err(|_| format!("column `{name}`: `{cell}` is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("column `{name}`: `{cell}` is not a finite number"))
            }
        };
        let gt_real = |k: usize| real(GT_COLUMNS[k], cells[self.gt[k]]);
        let source_timestamp = int(0)?;
        let destination_timestamp = int(1)?;
        let (x, y) = (gt_real(2)?, gt_real(3)?);
        for k in 4..7 {
            gt_real(k)?; // z, roll, pitch: must be numbers, unused in SE(2)
        }
        let yaw = gt_real(7)?;
        let source_radar_timestamp = int(8)?;
        let destination_radar_timestamp = int(9)?;
        let covariance = match self.cov {
            None => None,
            Some(idx) => {
                let c: Vec<&str> = idx.iter().map(|&i| cells[i]).collect();
                if c.iter().all(|s| s.is_empty()) {
                    None
                } else {
                    let mut v = [0.0; 6];
                    for k in 0..6 {
                        v[k] = real(COVARIANCE_COLUMNS[k], c[k])?;
                    }
                    Some(Matrix3::new(
                        v[0], v[1], v[2], //
                        v[1], v[3], v[4], //
                        v[2], v[4], v[5],
                    ))
                }
            }
        };
        Ok(RelativePose {
            source_timestamp,
            destination_timestamp,
            source_radar_timestamp,
            destination_radar_timestamp,
            pose: pose_from_xyyaw(x, y, yaw),
            covariance,
        })
    }
}

/// The header line (without a line end) for a file with or without covariance columns.
/// The six upper-triangle entries of an (x, y, yaw) covariance in the order of the CSV
/// columns: xx, xy, xyaw, yy, yyaw, yawyaw (m^2, m rad, rad^2).
pub fn covariance_upper(c: &Matrix3<f64>) -> [f64; 6] {
    [
        c[(0, 0)],
        c[(0, 1)],
        c[(0, 2)],
        c[(1, 1)],
        c[(1, 2)],
        c[(2, 2)],
    ]
}

fn header(with_covariance: bool) -> String {
    let mut h = GT_COLUMNS.join(",");
    if with_covariance {
        h.push(',');
        h.push_str(&COVARIANCE_COLUMNS.join(","));
    }
    h
}

/// One data line (with its `\n`): [`format_odometry_fields`] and a newline.
fn format_row(r: &RelativePose, with_covariance: bool) -> String {
    let mut s = format_odometry_fields(r, with_covariance);
    s.push('\n');
    s
}

/// The fields of one `radar_odometry.csv` data line, without the newline, so writers of
/// extended files can append their own columns. Floats use the shortest representation that
/// reads back to the same `f64`; with `with_covariance` and a pose without one, the six
/// covariance cells are left empty.
pub fn format_odometry_fields(r: &RelativePose, with_covariance: bool) -> String {
    let [x, y, yaw] = pose_to_xyyaw(&r.pose);
    let mut s = format!(
        "{},{},{x:?},{y:?},0.0,0.0,0.0,{yaw:?},{},{}",
        r.source_timestamp,
        r.destination_timestamp,
        r.source_radar_timestamp,
        r.destination_radar_timestamp
    );
    if with_covariance {
        match r.covariance {
            Some(c) => {
                for v in covariance_upper(&c) {
                    let _ = write!(s, ",{v:?}");
                }
            }
            None => s.push_str(",,,,,,"),
        }
    }
    s
}

/// Writes a whole `radar_odometry.csv` atomically (temporary file, then rename).
///
/// With `with_covariance`, the [`COVARIANCE_COLUMNS`] follow the official columns; rows
/// without a covariance leave them empty.
pub fn write_odometry_csv(
    path: impl AsRef<Path>,
    relative: &[RelativePose],
    with_covariance: bool,
) -> Result<()> {
    let mut text = header(with_covariance);
    text.push('\n');
    for r in relative {
        text.push_str(&format_row(r, with_covariance));
    }
    write_atomically(path.as_ref(), text.as_bytes())
}

/// An incremental `radar_odometry.csv` writer: each row is flushed as it is written, so a
/// long run leaves a readable file behind even when interrupted.
pub struct OdometryCsvWriter {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    with_covariance: bool,
}

impl OdometryCsvWriter {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: impl AsRef<Path>, with_covariance: bool) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::create(&path).map_err(|e| IoError::io(&path, e))?;
        let mut w = OdometryCsvWriter {
            path,
            file: std::io::BufWriter::new(file),
            with_covariance,
        };
        let h = header(with_covariance) + "\n";
        w.put(&h)?;
        Ok(w)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one relative pose and flushes it to the file.
    pub fn write(&mut self, relative: &RelativePose) -> Result<()> {
        let row = format_row(relative, self.with_covariance);
        self.put(&row)
    }

    /// Flushes and syncs the file to disk.
    pub fn finish(mut self) -> Result<()> {
        self.file.flush().map_err(|e| IoError::io(&self.path, e))?;
        self.file
            .get_ref()
            .sync_all()
            .map_err(|e| IoError::io(&self.path, e))
    }

    fn put(&mut self, text: &str) -> Result<()> {
        self.file
            .write_all(text.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| IoError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw,source_radar_timestamp,destination_radar_timestamp";

    fn sample(cov: bool) -> Vec<RelativePose> {
        (0..5)
            .map(|k| RelativePose {
                source_timestamp: 1_000 + 250 * (k + 1),
                destination_timestamp: 1_000 + 250 * k,
                source_radar_timestamp: 900 + 250 * (k + 1),
                destination_radar_timestamp: 900 + 250 * k,
                pose: pose_from_xyyaw(0.1 * k as f64 + 1.0 / 3.0, -0.02, 1e-7 * k as f64 - 0.3),
                covariance: (cov && k != 2)
                    .then(|| Matrix3::new(1e-4, 2e-6, 3e-7, 2e-6, 5e-4, 1e-8, 3e-7, 1e-8, 1e-6)),
            })
            .collect()
    }

    /// Equal up to the last bit of the yaw, which a sin/cos round trip may change.
    fn assert_same(a: &[RelativePose], b: &[RelativePose]) {
        assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(b) {
            assert_eq!(
                (p.source_timestamp, p.destination_timestamp),
                (q.source_timestamp, q.destination_timestamp)
            );
            assert_eq!(
                (p.source_radar_timestamp, p.destination_radar_timestamp),
                (q.source_radar_timestamp, q.destination_radar_timestamp)
            );
            assert_eq!(p.covariance, q.covariance);
            let (u, v) = (pose_to_xyyaw(&p.pose), pose_to_xyyaw(&q.pose));
            for k in 0..3 {
                assert!((u[k] - v[k]).abs() <= 1e-15, "{u:?} {v:?}");
            }
        }
    }

    fn parse(text: &str) -> Result<Vec<RelativePose>> {
        parse_odometry_csv(text, Path::new("odo.csv"))
    }

    #[test]
    fn write_then_read_is_exact_with_and_without_covariance() {
        let dir = tempfile::tempdir().unwrap();
        for cov in [false, true] {
            let rows = sample(cov);
            let p = dir.path().join(format!("o{cov}.csv"));
            write_odometry_csv(&p, &rows, cov).unwrap();
            assert_same(&read_odometry_csv(&p).unwrap(), &rows);
            let p2 = dir.path().join(format!("inc{cov}.csv"));
            let mut w = OdometryCsvWriter::create(&p2, cov).unwrap();
            for r in &rows[..2] {
                w.write(r).unwrap();
            }
            // incremental: the rows so far are already readable
            assert_same(&read_odometry_csv(&p2).unwrap(), &rows[..2]);
            for r in &rows[2..] {
                w.write(r).unwrap();
            }
            w.finish().unwrap();
            assert_same(&read_odometry_csv(&p2).unwrap(), &rows);
            assert_eq!(
                std::fs::read_to_string(&p).unwrap(),
                std::fs::read_to_string(&p2).unwrap()
            );
        }
        assert!(chain_breaks(&sample(false)).is_empty());
    }

    #[test]
    fn missing_column_names_the_column() {
        let text = HEADER.replace(",yaw", "") + "\n";
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.starts_with("odo.csv:1:") && msg.contains("`yaw`"),
            "{msg}"
        );
    }

    #[test]
    fn bad_cells_name_line_and_column() {
        let good = "2,1,0.5,0.1,0,0,0,0.01,20,10";
        assert_eq!(parse(&format!("{HEADER}\n{good}\n")).unwrap().len(), 1);
        for (row, col) in [
            ("2,1,abc,0.1,0,0,0,0.01,20,10", "`x`"),
            ("2,1,0.5,NaN,0,0,0,0.01,20,10", "`y`"),
            ("2,1,0.5,0.1,0,0,0,inf,20,10", "`yaw`"),
            (
                "2,1,0.5,0.1,0,0,0,0.01,2.5e1,10",
                "`source_radar_timestamp`",
            ),
            ("2,1,0.5,0.1,0,0,0,0.01,20", "fields"),
            ("2,1,0.5,0.1,0,0,0,0.01,10,20", "later"),
        ] {
            let msg = parse(&format!("{HEADER}\n{good}\n\n{row}\n"))
                .unwrap_err()
                .to_string();
            assert!(msg.starts_with("odo.csv:4:") && msg.contains(col), "{msg}");
        }
        assert!(parse("").unwrap_err().to_string().contains("empty"));
    }

    #[test]
    fn the_row_across_a_sensor_restart_goes_back_in_time() {
        let rows = ["2,1,0.5,0,0,0,0,0,20,10", "3,2,0.5,0,0,0,0,0,30,20"];
        // the clock reset to before every scan so far, then counts up again
        let text = format!(
            "{HEADER}\n{}\n{}\n-5,3,0.5,0,0,0,0,0,5,30\n-4,-5,0.5,0,0,0,0,0,6,5\n",
            rows[0], rows[1]
        );
        assert_eq!(parse(&text).unwrap().len(), 4);
        // back into the span already named is no restart
        let text = format!(
            "{HEADER}\n{}\n{}\n-5,3,0.5,0,0,0,0,0,15,30\n",
            rows[0], rows[1]
        );
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.starts_with("odo.csv:4:") && msg.contains("restart"),
            "{msg}"
        );
    }

    #[test]
    fn partial_covariance_is_rejected() {
        let text = format!("{HEADER},cov_xx,cov_yy\n");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.contains("cov_xy"), "{msg}");
    }

    #[test]
    fn chain_breaks_are_found() {
        let mut rows = sample(false);
        rows[3].destination_radar_timestamp += 1;
        assert_eq!(chain_breaks(&rows), vec![3]);
    }
}
