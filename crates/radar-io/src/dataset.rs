//! A dataset folder in the Oxford layout: `radar/<t>.png` scans named by their first-row
//! timestamp, `radar.timestamps` (`<t> <valid>` per line) and, optionally,
//! `gt/radar_odometry.csv`; or in the Boreas or MulRan layout (see [`crate::formats`]):
//! [`Dataset::open`] detects which, [`Dataset::open_as`] takes it from the caller.
//!
//! What stops [`Dataset::open`] (an [`IoError`]) and what is only reported
//! ([`Dataset::problems`]):
//!
//! | situation | outcome |
//! |---|---|
//! | folder missing, no `radar/` folder, no scans at all | error |
//! | `radar.timestamps` malformed, a timestamp listed twice, or going back within the recording's span | error (file:line) |
//! | `radar.timestamps` jumping back to before every earlier timestamp (a sensor restart: its clock reset) | warning; scans are taken in listing order, unlisted PNGs are skipped |
//! | `gt/radar_odometry.csv` malformed (missing column, non-number, NaN...) | error (file:line) |
//! | scan listed in `radar.timestamps` but its PNG is absent | warning; the scan is skipped |
//! | PNG present but not listed, or listed with valid = 0 | warning; the scan is kept |
//! | no `radar.timestamps` | warning; scans are taken from `radar/*.png` |
//! | gt row naming a scan absent from `radar/` inside the span of the scans present | warning (a missing scan) |
//! | gt rows wholly outside the span of the scans present | note (the gt covers more of the traversal, as in the tiny set) |
//! | gt rows that do not chain (destination is not the previous source) | warning |
//! | other files in `radar/` | note; ignored |
//!
//! Per-scan problems found while decoding (not a PNG, truncated, wrong format, encoder out
//! of range, timestamps going backwards within the scan or from the previous scan, file
//! name not matching row 0) are errors of that scan only: [`Dataset::stream`] yields them
//! in place and carries on with the next scan. The first scan after a sensor restart in the
//! listing (see [`read_radar_timestamps`]) is not checked against the scan before it.
//!
//! Boreas and MulRan folders: a missing scan folder, no scans, or a missing or malformed
//! pose file (`applanix/radar_poses.csv`, `global_pose.csv`) is an error naming the file;
//! scans without a pose are a warning (no gt into or out of them), pose rows without a scan
//! a note. Their ground truth is built from the absolute poses between consecutive scans
//! present, in our convention ([`crate::formats`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crossbeam_channel::{bounded, Receiver};

use crate::error::{IoError, Result};
use crate::formats::{self, AbsolutePose, DatasetFormat};
use crate::gt::read_odometry_csv;
use crate::polar::{write_atomically, PolarScan, DEFAULT_RANGE_RESOLUTION_M};
use crate::se2::{Pose2, RelativePose, StampedPose, TimestampUs};

/// Name of the scan folder inside a dataset.
pub const RADAR_DIR: &str = "radar";
/// Name of the scan list inside a dataset.
pub const TIMESTAMPS_FILE: &str = "radar.timestamps";
/// Path of the ground truth inside a dataset.
pub const GT_FILE: &str = "gt/radar_odometry.csv";

/// One scan of a dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanEntry {
    /// First-row timestamp, the PNG's name (UNIX us).
    pub radar_timestamp: TimestampUs,
    /// The PNG file.
    pub path: PathBuf,
}

/// How serious a reported [`Problem`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// Expected in normal data, worth knowing (e.g. gt covering more than the scans).
    Note,
    /// Something is missing or inconsistent; results may be affected.
    Warning,
}

/// A problem found in a dataset that does not stop it being used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// How serious it is.
    pub severity: Severity,
    /// The file or folder concerned.
    pub path: PathBuf,
    /// What is wrong, in one line.
    pub message: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let level = match self.severity {
            Severity::Note => "note",
            Severity::Warning => "warning",
        };
        write!(f, "{level}: {}: {}", self.path.display(), self.message)
    }
}

/// Options of [`Dataset::stream`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamOptions {
    /// Decoding threads. Default 2 (one per core of the target machine); at least 1 is used.
    pub threads: usize,
    /// Decoded scans each thread may hold ready ahead of the consumer. Default 2. At most
    /// `threads * (lookahead + 1)` scans are in memory besides the one the consumer holds.
    pub lookahead: usize,
    /// Index of the first scan to read. Default 0.
    pub start: usize,
    /// One past the index of the last scan to read; `None` (default) reads to the end.
    pub end: Option<usize>,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            threads: 2,
            lookahead: 2,
            start: 0,
            end: None,
        }
    }
}

/// An Oxford-layout dataset folder: its scans in time order and, when present, its ground
/// truth.
#[derive(Debug, Clone)]
pub struct Dataset {
    root: PathBuf,
    scans: Vec<ScanEntry>,
    ground_truth: Option<Vec<RelativePose>>,
    /// Row of the gt by source (later) scan radar timestamp.
    gt_by_source: HashMap<TimestampUs, usize>,
    problems: Vec<Problem>,
    range_resolution: f64,
    format: DatasetFormat,
    /// MulRan: each scan's sweep time, us ([`formats::mulran_sweeps`]); empty otherwise.
    sweeps: Vec<i64>,
}

impl Dataset {
    /// Opens a dataset folder, lists its scans and reads its ground truth (see the module
    /// documentation for what is an error and what is a reported problem). The layout is
    /// detected with [`DatasetFormat::detect`].
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref();
        Self::open_as(root, DatasetFormat::detect(root))
    }

    /// Opens a dataset folder in the given layout (no detection).
    pub fn open_as(root: impl AsRef<Path>, format: DatasetFormat) -> Result<Self> {
        match format {
            DatasetFormat::Oxford => Self::open_oxford(root.as_ref()),
            DatasetFormat::Boreas | DatasetFormat::Mulran => {
                Self::open_posed(root.as_ref(), format)
            }
        }
    }

    fn open_oxford(root: &Path) -> Result<Self> {
        let root = root.to_path_buf();
        let dataset_err = |path: &Path, reason: String| IoError::Dataset {
            path: path.to_path_buf(),
            reason,
        };
        if !root.is_dir() {
            return Err(dataset_err(&root, "not a folder".into()));
        }
        let radar = root.join(RADAR_DIR);
        if !radar.is_dir() {
            return Err(dataset_err(
                &root,
                format!("no `{RADAR_DIR}/` folder: not an Oxford-layout dataset"),
            ));
        }
        let mut problems = Vec::new();
        let (pngs, ignored) = list_pngs(&radar)?;
        if ignored > 0 {
            problems.push(Problem {
                severity: Severity::Note,
                path: radar.clone(),
                message: format!("{ignored} files that are not `<timestamp>.png` were ignored"),
            });
        }
        let listing_path = root.join(TIMESTAMPS_FILE);
        let scans = if listing_path.is_file() {
            let listing = read_radar_timestamps(&listing_path)?;
            let scans = reconcile(&listing, pngs, &radar, &listing_path, &mut problems);
            in_listing_order(&listing, scans, &listing_path, &mut problems)
        } else {
            problems.push(Problem {
                severity: Severity::Warning,
                path: listing_path,
                message: format!("absent: scans taken from the PNGs in `{RADAR_DIR}/`"),
            });
            pngs
        };
        if scans.is_empty() {
            return Err(dataset_err(
                &root,
                format!("no scans found in `{RADAR_DIR}/`"),
            ));
        }
        let gt_path = root.join(GT_FILE);
        let ground_truth = if gt_path.is_file() {
            Some(read_odometry_csv(&gt_path)?)
        } else {
            None
        };
        let mut gt_by_source = HashMap::new();
        if let Some(gt) = &ground_truth {
            for (i, r) in gt.iter().enumerate() {
                gt_by_source.entry(r.source_radar_timestamp).or_insert(i);
            }
            check_gt(gt, &scans, &gt_path, &mut problems);
        }
        Ok(Dataset {
            root,
            scans,
            ground_truth,
            gt_by_source,
            problems,
            range_resolution: DEFAULT_RANGE_RESOLUTION_M,
            format: DatasetFormat::Oxford,
            sweeps: Vec::new(),
        })
    }

    /// Opens a Boreas or MulRan folder: scans from the radar folder, gt from the absolute
    /// poses.
    fn open_posed(root: &Path, format: DatasetFormat) -> Result<Self> {
        let dataset_err = |path: &Path, reason: String| IoError::Dataset {
            path: path.to_path_buf(),
            reason,
        };
        if !root.is_dir() {
            return Err(dataset_err(root, "not a folder".into()));
        }
        let radar_rel = format.radar_dir();
        let radar = root.join(radar_rel);
        if !radar.is_dir() {
            return Err(dataset_err(
                root,
                format!("no `{radar_rel}/` folder: not a {format} dataset"),
            ));
        }
        let pose_rel = format.ground_truth_file();
        let pose_path = formats::require_file(root, pose_rel, format)?;
        let mut problems = Vec::new();
        let (named, ignored) = list_named_pngs(&radar)?;
        if let Some(first) = ignored.first() {
            problems.push(Problem {
                severity: Severity::Note,
                path: first.clone(),
                message: format!(
                    "not `<integer timestamp>.png`: ignored ({} such files in `{radar_rel}/`)",
                    ignored.len()
                ),
            });
        }
        if named.is_empty() {
            return Err(dataset_err(
                root,
                format!("no scans found in `{radar_rel}/`"),
            ));
        }
        // (entry, time of its pose, its pose)
        let mut scans: Vec<(ScanEntry, TimestampUs, Option<AbsolutePose>)> = Vec::new();
        let mut unread = Vec::new();
        let pose_rows;
        match format {
            DatasetFormat::Boreas => {
                let poses = formats::read_boreas_poses(&pose_path)?;
                pose_rows = poses.len();
                let by_time: HashMap<TimestampUs, AbsolutePose> =
                    poses.into_iter().map(|p| (p.time_us, p)).collect();
                for (name, path) in named {
                    // keyed by row 0, as everywhere in radar-slam; the name is the middle
                    let first = formats::peek_first_timestamp(&path).unwrap_or_else(|_| {
                        unread.push(name);
                        name
                    });
                    let pose = by_time.get(&name).copied();
                    scans.push((
                        ScanEntry {
                            radar_timestamp: first,
                            path,
                        },
                        name,
                        pose,
                    ));
                }
            }
            _ => {
                let poses = formats::read_mulran_poses(&pose_path)?;
                pose_rows = poses.len();
                let names: Vec<i64> = named.iter().map(|(n, _)| *n).collect();
                let sweeps = formats::mulran_sweeps(&names);
                for ((name_ns, path), sweep) in named.into_iter().zip(sweeps) {
                    let mid =
                        formats::mulran_mid_timestamp(name_ns, formats::MULRAN_AZIMUTHS, sweep);
                    let pose =
                        formats::interpolate_mulran(&poses, mid.saturating_mul(1000)).map(|base| {
                            let p = formats::mulran_radar_pose(base);
                            let (s, c) = p.rotation.angle().sin_cos();
                            AbsolutePose {
                                time_us: mid,
                                rotation: nalgebra::Matrix3::new(
                                    c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0,
                                ),
                                translation: nalgebra::Vector3::new(
                                    p.translation.x,
                                    p.translation.y,
                                    0.0,
                                ),
                            }
                        });
                    scans.push((
                        ScanEntry {
                            radar_timestamp: name_ns.div_euclid(1000),
                            path,
                        },
                        mid,
                        pose,
                    ));
                }
            }
        }
        if let Some(first) = unread.first() {
            problems.push(Problem {
                severity: Severity::Warning,
                path: radar.clone(),
                message: format!(
                    "row 0 of {} scans could not be read (first: {first}.png); they are kept under their file name and fail when decoded",
                    unread.len()
                ),
            });
        }
        scans.sort_by_key(|(e, _, _)| e.radar_timestamp);
        let without: Vec<&ScanEntry> = scans
            .iter()
            .filter(|(_, _, p)| p.is_none())
            .map(|(e, _, _)| e)
            .collect();
        if let Some(first) = without.first() {
            problems.push(Problem {
                severity: Severity::Warning,
                path: pose_path.clone(),
                message: format!(
                    "{} scans have no pose (first: {}); no gt into or out of them",
                    without.len(),
                    first.path.display()
                ),
            });
        }
        let with_pose = scans.len() - without.len();
        if pose_rows > with_pose {
            problems.push(Problem {
                severity: Severity::Note,
                path: pose_path.clone(),
                message: format!(
                    "{} of {pose_rows} pose rows are not used by a scan present",
                    pose_rows - with_pose
                ),
            });
        }
        let gt: Vec<RelativePose> = scans
            .windows(2)
            .filter_map(|w| {
                let (dst, dst_time, Some(a)) = &w[0] else {
                    return None;
                };
                let (src, src_time, Some(b)) = &w[1] else {
                    return None;
                };
                Some(RelativePose {
                    source_timestamp: *src_time,
                    destination_timestamp: *dst_time,
                    source_radar_timestamp: src.radar_timestamp,
                    destination_radar_timestamp: dst.radar_timestamp,
                    pose: formats::relative_planar(a, b),
                    covariance: None,
                })
            })
            .collect();
        let scans: Vec<ScanEntry> = scans.into_iter().map(|(e, _, _)| e).collect();
        let sweeps = match format {
            DatasetFormat::Mulran => {
                let names: Vec<i64> = scans
                    .iter()
                    .map(|e| formats::parse_png_name(&e.path).unwrap_or_default())
                    .collect();
                formats::mulran_sweeps(&names)
            }
            _ => Vec::new(),
        };
        let mut gt_by_source = HashMap::new();
        for (i, r) in gt.iter().enumerate() {
            gt_by_source.entry(r.source_radar_timestamp).or_insert(i);
        }
        check_gt(&gt, &scans, &pose_path, &mut problems);
        Ok(Dataset {
            root: root.to_path_buf(),
            range_resolution: format.range_resolution(scans[0].radar_timestamp),
            scans,
            ground_truth: Some(gt),
            gt_by_source,
            problems,
            format,
            sweeps,
        })
    }

    /// The layout this dataset was read in.
    pub fn format(&self) -> DatasetFormat {
        self.format
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The scans, in time order.
    pub fn scans(&self) -> &[ScanEntry] {
        &self.scans
    }

    /// Number of scans.
    pub fn len(&self) -> usize {
        self.scans.len()
    }

    /// Whether there are no scans (never true for an opened dataset).
    pub fn is_empty(&self) -> bool {
        self.scans.is_empty()
    }

    /// Index of the scan with this first-row timestamp.
    pub fn index_of(&self, radar_timestamp: TimestampUs) -> Option<usize> {
        self.scans
            .binary_search_by_key(&radar_timestamp, |s| s.radar_timestamp)
            .ok()
    }

    /// Problems found while opening (notes and warnings; errors stop [`open`](Self::open)).
    pub fn problems(&self) -> &[Problem] {
        &self.problems
    }

    /// Metres per range bin given to decoded scans. Default from the format
    /// ([`DatasetFormat::range_resolution`] of the first scan): for Oxford
    /// [`DEFAULT_RANGE_RESOLUTION_M`] (0.0432, as the SDK).
    pub fn range_resolution(&self) -> f64 {
        self.range_resolution
    }

    /// Sets the metres per range bin given to decoded scans.
    pub fn set_range_resolution(&mut self, metres: f64) -> Result<()> {
        if !(metres.is_finite() && metres > 0.0) {
            return Err(IoError::InvalidArgument(format!(
                "range resolution {metres} m is not a positive number"
            )));
        }
        self.range_resolution = metres;
        Ok(())
    }

    /// All rows of `gt/radar_odometry.csv`, when present (they may cover more scans than
    /// the folder holds).
    pub fn ground_truth(&self) -> Option<&[RelativePose]> {
        self.ground_truth.as_deref()
    }

    /// The gt row whose source (later) scan is `radar_timestamp`: `T_{k-1,k}` into it.
    pub fn gt_for_source(&self, radar_timestamp: TimestampUs) -> Option<&RelativePose> {
        let gt = self.ground_truth.as_ref()?;
        self.gt_by_source.get(&radar_timestamp).map(|&i| &gt[i])
    }

    /// The gt rows between consecutive scans that are both present, in time order.
    pub fn gt_pairs_present(&self) -> Vec<RelativePose> {
        self.scans
            .windows(2)
            .filter_map(|w| {
                self.gt_for_source(w[1].radar_timestamp)
                    .filter(|r| r.destination_radar_timestamp == w[0].radar_timestamp)
                    .copied()
            })
            .collect()
    }

    /// Ground-truth poses `T_0_k` of the scans present, in the frame of the first present
    /// scan the gt covers (identity). The gt is chained through scans that are absent from
    /// the folder, so gaps are bridged; scans the gt does not reach from that first scan
    /// (outside the gt or after a break in its chain) are left out. Empty without gt.
    pub fn gt_trajectory(&self) -> Vec<StampedPose> {
        let Some(gt) = &self.ground_truth else {
            return Vec::new();
        };
        // absolute pose and chain component of every scan the gt mentions
        let mut absolute: HashMap<TimestampUs, (usize, Pose2, TimestampUs)> = HashMap::new();
        let mut component = 0;
        for r in gt {
            let (comp, dst_pose) = match absolute.get(&r.destination_radar_timestamp) {
                Some(&(c, p, _)) => (c, p),
                None => {
                    component += 1;
                    absolute.insert(
                        r.destination_radar_timestamp,
                        (component, Pose2::identity(), r.destination_timestamp),
                    );
                    (component, Pose2::identity())
                }
            };
            absolute.entry(r.source_radar_timestamp).or_insert((
                comp,
                dst_pose * r.pose,
                r.source_timestamp,
            ));
        }
        let mut out = Vec::new();
        let mut origin: Option<(usize, Pose2)> = None;
        for s in &self.scans {
            let Some(&(comp, pose, mid)) = absolute.get(&s.radar_timestamp) else {
                continue;
            };
            let (c0, p0) = *origin.get_or_insert((comp, pose));
            if comp != c0 {
                continue;
            }
            let relative = if out.is_empty() {
                Pose2::identity() // exactly, not p0^-1 * p0
            } else {
                p0.inverse() * pose
            };
            out.push(StampedPose {
                radar_timestamp: s.radar_timestamp,
                timestamp: mid,
                pose: relative,
                covariance: None,
            });
        }
        out
    }

    /// Decodes scan `i` (checking that row 0's timestamp matches the file name).
    pub fn read_scan(&self, i: usize) -> Result<PolarScan> {
        let entry = self.scans.get(i).ok_or_else(|| {
            IoError::InvalidArgument(format!(
                "scan index {i} out of range: the dataset has {} scans",
                self.scans.len()
            ))
        })?;
        decode_entry(
            entry,
            self.range_resolution,
            self.format,
            self.sweeps.get(i).copied(),
        )
    }

    /// Streams scans in order, decoded ahead on worker threads with bounded memory.
    ///
    /// Each item is `(index, scan or that scan's error)`; an error does not end the stream.
    /// Besides the per-scan checks of [`read_scan`](Self::read_scan), a scan starting
    /// before the previous good scan's last row is an error (timestamps going backwards
    /// between scans).
    pub fn stream(&self, opts: StreamOptions) -> ScanStream {
        ScanStream::new(
            self.scans.clone(),
            self.sweeps.clone(),
            self.range_resolution,
            self.format,
            opts,
        )
    }
}

/// Decodes one dataset entry and checks its name against row 0 (Boreas: its key, from row 0
/// when opening, and its name, the middle, inside the scan's time span).
fn decode_entry(
    entry: &ScanEntry,
    range_resolution: f64,
    format: DatasetFormat,
    sweep_us: Option<i64>,
) -> Result<PolarScan> {
    let name = || {
        formats::parse_png_name(&entry.path).ok_or_else(|| IoError::BadScan {
            path: entry.path.clone(),
            reason: "file name is not `<integer timestamp>.png`".into(),
        })
    };
    if format == DatasetFormat::Mulran {
        let sweep = sweep_us.unwrap_or(formats::MULRAN_SWEEP_US);
        return formats::read_mulran_scan(&entry.path, name()?, sweep, range_resolution);
    }
    let mut scan = PolarScan::read_png(&entry.path)?;
    if format == DatasetFormat::Boreas {
        let name = name()?;
        if name < scan.first_timestamp() || name > scan.last_timestamp() {
            return Err(IoError::BadScan {
                path: entry.path.clone(),
                reason: format!(
                    "file name says {name} but the scan's rows span {} to {} (a Boreas name is the scan's middle)",
                    scan.first_timestamp(),
                    scan.last_timestamp()
                ),
            });
        }
    }
    scan.range_resolution = range_resolution;
    if scan.first_timestamp() != entry.radar_timestamp {
        return Err(IoError::BadScan {
            path: entry.path.clone(),
            reason: format!(
                "file name says {} but row 0's timestamp is {}",
                entry.radar_timestamp,
                scan.first_timestamp()
            ),
        });
    }
    Ok(scan)
}

/// The `<t>.png` files of a radar folder, sorted by time, and how many other files there are.
fn list_pngs(radar: &Path) -> Result<(Vec<ScanEntry>, usize)> {
    let mut out = Vec::new();
    let mut ignored = 0;
    for item in std::fs::read_dir(radar).map_err(|e| IoError::io(radar, e))? {
        let item = item.map_err(|e| IoError::io(radar, e))?;
        let path = item.path();
        let ts = path
            .extension()
            .filter(|e| *e == "png")
            .and(path.file_stem())
            .and_then(|s| s.to_str())
            .and_then(|s| s.parse::<TimestampUs>().ok());
        match ts {
            Some(radar_timestamp) if path.is_file() => out.push(ScanEntry {
                radar_timestamp,
                path,
            }),
            _ => ignored += 1,
        }
    }
    out.sort_by_key(|s| s.radar_timestamp);
    Ok((out, ignored))
}

/// The `<integer>.png` files of a scan folder with their number, sorted, and the other files.
type NamedPngs = (Vec<(i64, PathBuf)>, Vec<PathBuf>);

/// Lists a scan folder (see [`NamedPngs`]).
fn list_named_pngs(dir: &Path) -> Result<NamedPngs> {
    let mut out = Vec::new();
    let mut ignored = Vec::new();
    for item in std::fs::read_dir(dir).map_err(|e| IoError::io(dir, e))? {
        let path = item.map_err(|e| IoError::io(dir, e))?.path();
        match formats::parse_png_name(&path) {
            Some(t) if path.is_file() => out.push((t, path)),
            _ => ignored.push(path),
        }
    }
    out.sort();
    ignored.sort();
    Ok((out, ignored))
}

/// Reads `radar.timestamps`: `(timestamp, valid flag)` per line, in recording order.
///
/// Timestamps increase, except at a sensor restart: the sensor's clock reset, so the next
/// timestamp jumps back to before every timestamp listed so far, and increases again from
/// there. A timestamp listed twice, or one going back inside the span already listed (a
/// misordered listing), is an error naming the line.
pub fn read_radar_timestamps(path: &Path) -> Result<Vec<(TimestampUs, bool)>> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    let mut out: Vec<(TimestampUs, bool)> = Vec::new();
    // the earliest timestamp so far, and the earliest before the current restart segment
    let mut earliest = TimestampUs::MAX;
    let mut before_segment: Option<TimestampUs> = None;
    for (k, line) in text.lines().enumerate() {
        let err = |reason: String| IoError::Parse {
            path: path.to_path_buf(),
            line: k + 1,
            reason,
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != 2 {
            return Err(err(format!(
                "expected `<timestamp> <valid>`, found {} fields",
                fields.len()
            )));
        }
        let ts: TimestampUs = fields[0]
            .parse()
            .map_err(|_| err(format!("`{}` is not an integer timestamp", fields[0])))?;
        let valid = match fields[1] {
            "1" => true,
            "0" => false,
            other => return Err(err(format!("valid flag `{other}` is not 0 or 1"))),
        };
        if let Some(&(prev, _)) = out.last() {
            // a restart (a clock reset) jumps back to before everything listed so far
            let restart = ts < earliest;
            if ts <= prev && !restart {
                return Err(err(format!(
                    "timestamp {ts} does not come after the previous one, {prev} \
                     (timestamps going backwards between scans; a sensor restart would jump \
                     back to before the first, {earliest})"
                )));
            }
            if restart {
                before_segment = Some(earliest);
            } else if before_segment.is_some_and(|floor| ts >= floor) {
                return Err(err(format!(
                    "timestamp {ts} reaches the time span listed before the sensor restart \
                     (from {}): names would repeat",
                    before_segment.unwrap_or(ts)
                )));
            }
        }
        earliest = earliest.min(ts);
        out.push((ts, valid));
    }
    Ok(out)
}

/// The index of each scan after which the listing jumps back (a sensor restart), i.e. the
/// scans `i` with `listing[i] < listing[i - 1]`.
fn restarts(listing: &[(TimestampUs, bool)]) -> Vec<usize> {
    listing
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[1].0 < w[0].0)
        .map(|(i, _)| i + 1)
        .collect()
}

/// Puts `scans` (sorted by time) in the listing's order when the listing has a sensor
/// restart (a warning; PNGs the listing does not name cannot be placed and are skipped with
/// a warning); otherwise returns them as they are.
fn in_listing_order(
    listing: &[(TimestampUs, bool)],
    scans: Vec<ScanEntry>,
    listing_path: &Path,
    problems: &mut Vec<Problem>,
) -> Vec<ScanEntry> {
    let jumps = restarts(listing);
    if jumps.is_empty() {
        return scans;
    }
    problems.push(Problem {
        severity: Severity::Warning,
        path: listing_path.to_path_buf(),
        message: format!(
            "timestamps jump back {} time(s) (first at line {}: {} after {}): a sensor \
             restart; scans are taken in listing order",
            jumps.len(),
            jumps[0] + 1,
            listing[jumps[0]].0,
            listing[jumps[0] - 1].0
        ),
    });
    let position: HashMap<TimestampUs, usize> = listing
        .iter()
        .enumerate()
        .map(|(i, &(t, _))| (t, i))
        .collect();
    let (mut listed, unlisted): (Vec<ScanEntry>, Vec<ScanEntry>) = scans
        .into_iter()
        .partition(|s| position.contains_key(&s.radar_timestamp));
    if let Some(first) = unlisted.first() {
        problems.push(Problem {
            severity: Severity::Warning,
            path: listing_path.to_path_buf(),
            message: format!(
                "{} PNGs are not listed (first: {}.png) and cannot be placed in the order of a \
                 listing with a sensor restart; they are skipped",
                unlisted.len(),
                first.radar_timestamp
            ),
        });
    }
    listed.sort_by_key(|s| position[&s.radar_timestamp]);
    listed
}

/// Writes a `radar.timestamps` file (`<t> 1` per scan), atomically.
pub fn write_radar_timestamps(path: &Path, timestamps: &[TimestampUs]) -> Result<()> {
    let text: String = timestamps.iter().map(|t| format!("{t} 1\n")).collect();
    write_atomically(path, text.as_bytes())
}

/// The scans both listed and present; problems for the rest.
fn reconcile(
    listing: &[(TimestampUs, bool)],
    pngs: Vec<ScanEntry>,
    radar: &Path,
    listing_path: &Path,
    problems: &mut Vec<Problem>,
) -> Vec<ScanEntry> {
    let listed: HashMap<TimestampUs, bool> = listing.iter().copied().collect();
    let present: std::collections::HashSet<TimestampUs> =
        pngs.iter().map(|s| s.radar_timestamp).collect();
    let missing: Vec<TimestampUs> = listing
        .iter()
        .map(|&(t, _)| t)
        .filter(|t| !present.contains(t))
        .collect();
    if !missing.is_empty() {
        problems.push(Problem {
            severity: Severity::Warning,
            path: radar.to_path_buf(),
            message: format!(
                "{} scans listed in {TIMESTAMPS_FILE} are missing (first: {}.png); they are skipped",
                missing.len(),
                missing[0]
            ),
        });
    }
    let unlisted: Vec<TimestampUs> = pngs
        .iter()
        .map(|s| s.radar_timestamp)
        .filter(|t| !listed.contains_key(t))
        .collect();
    if !unlisted.is_empty() {
        problems.push(Problem {
            severity: Severity::Warning,
            path: listing_path.to_path_buf(),
            message: format!(
                "{} PNGs are not listed (first: {}.png); they are kept",
                unlisted.len(),
                unlisted[0]
            ),
        });
    }
    let flagged: Vec<TimestampUs> = pngs
        .iter()
        .map(|s| s.radar_timestamp)
        .filter(|t| listed.get(t) == Some(&false))
        .collect();
    if !flagged.is_empty() {
        problems.push(Problem {
            severity: Severity::Warning,
            path: listing_path.to_path_buf(),
            message: format!(
                "{} scans are listed with valid = 0 (first: {}); they are kept",
                flagged.len(),
                flagged[0]
            ),
        });
    }
    pngs
}

/// Reports gt rows that refer to absent scans or do not chain.
fn check_gt(gt: &[RelativePose], scans: &[ScanEntry], gt_path: &Path, problems: &mut Vec<Problem>) {
    let present: std::collections::HashSet<TimestampUs> =
        scans.iter().map(|s| s.radar_timestamp).collect();
    // (a listing with a sensor restart is not in time order: min and max, not first and last)
    let first = scans.iter().map(|s| s.radar_timestamp).min().unwrap_or(0);
    let last = scans.iter().map(|s| s.radar_timestamp).max().unwrap_or(0);
    let inside = |t: TimestampUs| t >= first && t <= last;
    let mut outside = 0;
    let mut missing: Vec<TimestampUs> = Vec::new();
    for r in gt {
        let (s, d) = (r.source_radar_timestamp, r.destination_radar_timestamp);
        if !present.contains(&s) && !present.contains(&d) && !inside(s) && !inside(d) {
            outside += 1;
            continue;
        }
        for t in [s, d] {
            if inside(t) && !present.contains(&t) {
                missing.push(t);
            }
        }
    }
    missing.sort_unstable();
    missing.dedup();
    if outside > 0 {
        problems.push(Problem {
            severity: Severity::Note,
            path: gt_path.to_path_buf(),
            message: format!(
                "{outside} of {} gt rows lie outside the span of the scans present (the gt covers more of the traversal)",
                gt.len()
            ),
        });
    }
    if !missing.is_empty() {
        problems.push(Problem {
            severity: Severity::Warning,
            path: gt_path.to_path_buf(),
            message: format!(
                "gt refers to {} scans inside the dataset's time span that are absent from `{RADAR_DIR}/` (first: {}.png)",
                missing.len(),
                missing[0]
            ),
        });
    }
    let breaks = crate::gt::chain_breaks(gt);
    if !breaks.is_empty() {
        problems.push(Problem {
            severity: Severity::Warning,
            path: gt_path.to_path_buf(),
            message: format!(
                "{} gt rows do not continue the previous row (first: data row {})",
                breaks.len(),
                breaks[0] + 1
            ),
        });
    }
}

/// Scans of a dataset, in order, decoded ahead by worker threads (see [`Dataset::stream`]).
///
/// Worker `w` of `n` decodes scans `start + w, start + w + n, ...` into its own bounded
/// queue, and the stream takes from the queues in turn, so order is kept and memory is
/// bounded. Dropping the stream stops the workers.
pub struct ScanStream {
    queues: Vec<Receiver<(usize, Result<PolarScan>)>>,
    workers: Vec<std::thread::JoinHandle<()>>,
    next: usize,
    end: usize,
    start: usize,
    /// Last row timestamp of the previous good scan.
    previous_last: Option<(TimestampUs, PathBuf)>,
    paths: Vec<PathBuf>,
    /// Each scan's listed timestamp (its name), for finding sensor restarts.
    names: Vec<TimestampUs>,
}

impl ScanStream {
    fn new(
        scans: Vec<ScanEntry>,
        sweeps: Vec<i64>,
        range_resolution: f64,
        format: DatasetFormat,
        opts: StreamOptions,
    ) -> Self {
        let end = opts.end.unwrap_or(scans.len()).min(scans.len());
        let start = opts.start.min(end);
        let threads = opts.threads.max(1).min((end - start).max(1));
        let scans = std::sync::Arc::new(scans);
        let sweeps = std::sync::Arc::new(sweeps);
        let mut queues = Vec::with_capacity(threads);
        let mut workers = Vec::with_capacity(threads);
        for w in 0..threads {
            let (tx, rx) = bounded(opts.lookahead);
            let scans = scans.clone();
            let sweeps = sweeps.clone();
            let spawned = std::thread::Builder::new()
                .name(format!("scan-decode-{w}"))
                .spawn(move || {
                    for i in (start + w..end).step_by(threads) {
                        let result = decode_entry(
                            &scans[i],
                            range_resolution,
                            format,
                            sweeps.get(i).copied(),
                        );
                        if tx.send((i, result)).is_err() {
                            return; // the stream was dropped
                        }
                    }
                });
            // a thread that could not start leaves a closed queue: its scans become errors
            if let Ok(handle) = spawned {
                workers.push(handle);
            }
            queues.push(rx);
        }
        let paths = scans.iter().map(|s| s.path.clone()).collect();
        let names = scans.iter().map(|s| s.radar_timestamp).collect();
        ScanStream {
            queues,
            workers,
            next: start,
            end,
            start,
            previous_last: None,
            paths,
            names,
        }
    }
}

impl Iterator for ScanStream {
    type Item = (usize, Result<PolarScan>);

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.end {
            return None;
        }
        let i = self.next;
        self.next += 1;
        let n = self.queues.len();
        let received = self.queues[(i - self.start) % n].recv().ok();
        let result = match received {
            Some((j, r)) if j == i => r,
            _ => Err(IoError::Dataset {
                path: self.paths[i].clone(),
                reason: "the decoding thread stopped before reaching this scan".into(),
            }),
        };
        // the listing jumps back here: a sensor restart, a new clock (see `read_radar_timestamps`)
        let restart = i > self.start && self.names[i] < self.names[i - 1];
        if restart {
            self.previous_last = None;
        }
        let result = result.and_then(|scan| {
            if let Some((prev_last, prev_path)) = &self.previous_last {
                if scan.first_timestamp() <= *prev_last {
                    return Err(IoError::BadScan {
                        path: self.paths[i].clone(),
                        reason: format!(
                            "starts at {} but the previous scan {} ended at {} \
                             (timestamps going backwards between scans)",
                            scan.first_timestamp(),
                            prev_path.display(),
                            prev_last
                        ),
                    });
                }
            }
            self.previous_last = Some((scan.last_timestamp(), self.paths[i].clone()));
            Ok(scan)
        });
        Some((i, result))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.end - self.next;
        (left, Some(left))
    }
}

impl ExactSizeIterator for ScanStream {}

impl Drop for ScanStream {
    fn drop(&mut self) {
        self.queues.clear(); // workers see a closed queue and stop
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}
