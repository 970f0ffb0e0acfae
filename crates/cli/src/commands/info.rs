//! `radar-slam info`: summarise a dataset folder: scans, time span, geometry, gt coverage,
//! problems.
//!
//! Every scan is decoded (streamed, a few at a time) so that the geometry, interpolated
//! rows and per-scan problems are real, not guessed from file names. A dataset that cannot
//! be opened is an error (non-zero exit); problems in individual scans are listed and the
//! command still succeeds.

use std::path::PathBuf;

use anyhow::Context as _;
use radar_io::dataset::{Dataset, Severity, StreamOptions};
use radar_io::DatasetFormat;
use serde::Serialize;

/// Arguments of `radar-slam info`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset folder in the Oxford layout (`radar/<t>.png`, `radar.timestamps`,
    /// optional `gt/radar_odometry.csv`), the Boreas layout (`radar/<t>.png`,
    /// `applanix/radar_poses.csv`) or the MulRan layout (`sensor_data/radar/polar/<t_ns>.png`,
    /// `global_pose.csv`).
    pub dataset: PathBuf,
    /// Layout of the folder: oxford, boreas or mulran. Default: detected from its files.
    #[arg(long, value_parser = parse_format)]
    pub format: Option<DatasetFormat>,
    /// Print one JSON object on stdout and nothing else there.
    #[arg(long)]
    pub json: bool,
}

/// Parses `oxford`, `boreas` or `mulran` (also for `simulate --layout`).
pub(crate) fn parse_format(s: &str) -> Result<DatasetFormat, String> {
    s.parse().map_err(|e: radar_io::IoError| e.to_string())
}

/// Scans sharing one polar geometry.
#[derive(Debug, Serialize, PartialEq, Eq)]
struct Geometry {
    /// Azimuth rows per scan.
    rows: usize,
    /// Range bins per azimuth.
    bins: usize,
    /// How many scans have this geometry.
    scans: usize,
}

/// One reported problem.
#[derive(Debug, Serialize)]
struct ProblemOut {
    /// `note`, `warning` or `error` (a scan that could not be read).
    severity: &'static str,
    /// What is wrong, naming the file.
    message: String,
}

/// The whole output of `info` (the `--json` object).
#[derive(Debug, Serialize)]
struct Info {
    /// The dataset folder.
    dataset: PathBuf,
    /// The layout read: `oxford`, `boreas` or `mulran`.
    format: DatasetFormat,
    /// How the layout was chosen: `detected` or `given` (`--format`).
    format_source: &'static str,
    /// Metres per range bin given to the scans (from the format).
    range_resolution_m: f64,
    /// Range bins of the format's radar (the scans' own count is `bins`).
    format_nominal_bins: usize,
    /// The ground-truth file of the format (present or not).
    gt_file: PathBuf,
    /// Scans found.
    scans: usize,
    /// Scans that decoded without error.
    readable_scans: usize,
    /// First row of the first readable scan, UNIX us.
    first_timestamp_us: Option<i64>,
    /// Last row of the last readable scan, UNIX us.
    last_timestamp_us: Option<i64>,
    /// From the first to the last row, seconds.
    time_span_s: f64,
    /// Azimuth rows of the most common geometry (0 when no scan is readable).
    rows: usize,
    /// Range bins of the most common geometry (0 when no scan is readable).
    bins: usize,
    /// Geometries of the readable scans, most common first.
    geometries: Vec<Geometry>,
    /// Rows whose valid byte is not 255 (interpolated by the driver), over all scans.
    interpolated_rows: usize,
    /// Whether `gt/radar_odometry.csv` is present.
    gt_present: bool,
    /// Rows in the gt file (it may cover more of the traversal than the scans present).
    gt_rows: usize,
    /// gt rows joining two consecutive scans that are both present.
    gt_pairs_present: usize,
    /// Path length of those pairs, metres.
    gt_path_length_m: f64,
    /// Notes, warnings and unreadable scans.
    problems: Vec<ProblemOut>,
}

/// Runs `radar-slam info`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let info = gather(&args)?;
    if args.json {
        say!("{}", serde_json::to_string(&info)?);
    } else {
        crate::say_args(format_args!("{}", render(&info)));
    }
    Ok(())
}

fn gather(args: &Args) -> anyhow::Result<Info> {
    let format = args
        .format
        .unwrap_or_else(|| DatasetFormat::detect(&args.dataset));
    let ds = Dataset::open_as(&args.dataset, format).with_context(|| {
        format!(
            "cannot open dataset {} ({format} layout)",
            args.dataset.display()
        )
    })?;
    let mut problems: Vec<ProblemOut> = ds
        .problems()
        .iter()
        .map(|p| ProblemOut {
            severity: match p.severity {
                Severity::Note => "note",
                Severity::Warning => "warning",
            },
            message: format!("{}: {}", p.path.display(), p.message),
        })
        .collect();
    let mut geometries: Vec<Geometry> = Vec::new();
    let (mut first, mut last, mut readable, mut interpolated) = (None, None, 0, 0);
    for (_, scan) in ds.stream(StreamOptions::default()) {
        match scan {
            Ok(scan) => {
                readable += 1;
                first.get_or_insert(scan.first_timestamp());
                last = Some(scan.last_timestamp());
                interpolated += scan.interpolated_rows();
                let (rows, bins) = (scan.rows(), scan.bins);
                match geometries
                    .iter_mut()
                    .find(|g| g.rows == rows && g.bins == bins)
                {
                    Some(g) => g.scans += 1,
                    None => geometries.push(Geometry {
                        rows,
                        bins,
                        scans: 1,
                    }),
                }
            }
            Err(e) => problems.push(ProblemOut {
                severity: "error",
                message: e.to_string(),
            }),
        }
    }
    geometries.sort_by_key(|g| std::cmp::Reverse(g.scans));
    let pairs = ds.gt_pairs_present();
    let time_span_s = match (first, last) {
        (Some(a), Some(b)) => (b as i128 - a as i128) as f64 * 1e-6,
        _ => 0.0,
    };
    Ok(Info {
        dataset: args.dataset.clone(),
        format,
        format_source: if args.format.is_some() {
            "given"
        } else {
            "detected"
        },
        range_resolution_m: ds.range_resolution(),
        format_nominal_bins: format.nominal_bins(),
        gt_file: args.dataset.join(format.ground_truth_file()),
        scans: ds.len(),
        readable_scans: readable,
        first_timestamp_us: first,
        last_timestamp_us: last,
        time_span_s,
        rows: geometries.first().map_or(0, |g| g.rows),
        bins: geometries.first().map_or(0, |g| g.bins),
        geometries,
        interpolated_rows: interpolated,
        gt_present: ds.ground_truth().is_some(),
        gt_rows: ds.ground_truth().map_or(0, <[_]>::len),
        gt_pairs_present: pairs.len(),
        gt_path_length_m: pairs.iter().map(|r| r.pose.translation.vector.norm()).sum(),
        problems,
    })
}

fn render(info: &Info) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "dataset:            {}", info.dataset.display());
    let _ = writeln!(
        s,
        "format:             {} ({}; {} m bins, {} bins nominal)",
        info.format, info.format_source, info.range_resolution_m, info.format_nominal_bins
    );
    let _ = writeln!(
        s,
        "scans:              {} ({} readable)",
        info.scans, info.readable_scans
    );
    if let (Some(a), Some(b)) = (info.first_timestamp_us, info.last_timestamp_us) {
        let _ = writeln!(
            s,
            "time span:          {:.2} s ({a} .. {b} us)",
            info.time_span_s
        );
    }
    let geometry: Vec<String> = info
        .geometries
        .iter()
        .map(|g| format!("{} x {} ({} scans)", g.rows, g.bins, g.scans))
        .collect();
    let _ = writeln!(
        s,
        "rows x bins:        {}",
        if geometry.is_empty() {
            "-".to_string()
        } else {
            geometry.join(", ")
        }
    );
    let _ = writeln!(s, "interpolated rows:  {}", info.interpolated_rows);
    if info.gt_present {
        let _ = writeln!(s, "gt rows in file:    {}", info.gt_rows);
        let _ = writeln!(
            s,
            "gt path covered:    {:.1} m by {} pairs of scans present",
            info.gt_path_length_m, info.gt_pairs_present
        );
    } else {
        let _ = writeln!(
            s,
            "gt:                 none (no {})",
            info.gt_file.display()
        );
    }
    if info.problems.is_empty() {
        let _ = writeln!(s, "problems:           none");
    } else {
        let _ = writeln!(s, "problems:           {}", info.problems.len());
        for p in &info.problems {
            let _ = writeln!(s, "  {}: {}", p.severity, p.message);
        }
    }
    s
}
