//! Converts an Oxford-layout dataset with ground truth (as `radar-slam simulate` writes it)
//! into the Boreas or the MulRan layout, so that their readers can be tested round trip
//! (see [`crate::formats`] for the layouts and their conventions).
//!
//! The relative gt `T_{k-1,k}` is chained into absolute poses `T_0_k` and placed in the
//! target's world frame (ENU for Boreas, MulRan's z-up world) at
//! [`LayoutOptions`]' anchor. What each layout keeps of a scan:
//!
//! - Boreas keeps everything (same PNG layout); the file is renamed to the time of row
//!   `floor(M / 2) - 1`, the scan's middle as Boreas names it.
//! - MulRan keeps the power only: its reader gives even azimuths and times from the name.
//!
//! When the source's range bins differ from the target format's (0.0596 m for both), each
//! azimuth is resampled linearly in range onto the target's bins, so distances keep their
//! metres; simulate with the target's bin size to keep the power bytes unchanged.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::dataset::{Dataset, StreamOptions};
use crate::error::{IoError, Result};
use crate::formats::{self, DatasetFormat};
use crate::polar::{write_atomically, PolarScan};
use crate::se2::{pose_from_xyyaw, pose_to_xyyaw, Pose2, TimestampUs};

/// Options of [`write_layout`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayoutOptions {
    /// East (Boreas) or world x (MulRan) of the first scan's radar, metres. Default 0.
    pub east_m: f64,
    /// North (Boreas) or world y (MulRan) of the first scan's radar, metres. Default 0.
    pub north_m: f64,
    /// Heading of the first scan's x axis, radians counter-clockwise from East (world x).
    /// Default 0.
    pub heading_rad: f64,
    /// Metres per range bin of the source scans (an Oxford folder does not say);
    /// `None` (default) takes the Oxford SDK's 0.0432.
    pub source_range_resolution_m: Option<f64>,
}

impl Default for LayoutOptions {
    fn default() -> Self {
        LayoutOptions {
            east_m: 0.0,
            north_m: 0.0,
            heading_rad: 0.0,
            source_range_resolution_m: None,
        }
    }
}

/// What [`write_layout`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutSummary {
    /// The layout written.
    pub format: DatasetFormat,
    /// Scans written.
    pub scans: usize,
    /// Pose rows written (scans the gt reaches).
    pub poses: usize,
    /// Metres per range bin of the written scans.
    pub range_resolution_m: f64,
    /// Whether the scans were resampled in range (source bins differ from the format's).
    pub resampled: bool,
    /// The scan files written, in time order.
    pub scan_files: Vec<PathBuf>,
}

/// `(x, y, yaw)` of a y-right pose as the same motion in a y-left frame: `(x, -y, -yaw)`.
fn to_y_left(p: &Pose2) -> Pose2 {
    let [x, y, yaw] = pose_to_xyyaw(p);
    pose_from_xyyaw(x, -y, -yaw)
}

/// Resamples a scan's bins linearly in range from its `range_resolution` to `metres`.
pub fn resample_range(scan: &PolarScan, metres: f64) -> PolarScan {
    let src = scan.range_resolution;
    let bins = ((scan.bins as f64 * src / metres).floor() as usize).max(1);
    let mut power = Vec::with_capacity(scan.rows() * bins);
    for i in 0..scan.rows() {
        let row = scan.row(i);
        for j in 0..bins {
            let u = ((j as f64 + 0.5) * metres / src - 0.5).clamp(0.0, (scan.bins - 1) as f64);
            let k = u.floor() as usize;
            let f = u - k as f64;
            let a = row[k] as f64;
            let b = row[(k + 1).min(scan.bins - 1)] as f64;
            power.push((a + f * (b - a)).round().clamp(0.0, 255.0) as u8);
        }
    }
    PolarScan {
        power,
        bins,
        range_resolution: metres,
        ..scan.clone()
    }
}

/// Encodes a power-only MulRan polar image (rows = azimuths, columns = bins) as PNG.
fn mulran_png(scan: &PolarScan) -> Result<Vec<u8>> {
    use image::ImageEncoder as _;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(
        &scan.power,
        scan.bins as u32,
        scan.rows() as u32,
        image::ExtendedColorType::L8,
    )
    .map_err(|e| IoError::InvalidArgument(format!("MulRan PNG: {e}")))?;
    Ok(out)
}

fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| IoError::io(path, e))
}

/// Writes the Oxford-layout dataset at `source` (which must have `gt/radar_odometry.csv`)
/// into `dest` in the `format` layout: Boreas `radar/<t>.png` and
/// `applanix/radar_poses.csv`, or MulRan `sensor_data/radar/polar/<t_ns>.png`,
/// `sensor_data/navtech_top_stamp.csv` and `global_pose.csv`. Writing Oxford copies the
/// scans and gt unchanged (resampled if the bins differ).
///
/// Scans the gt does not reach from the first scan are written without a pose. Errors: an
/// unreadable source or scan (naming the file), no gt, a MulRan scan without 400 azimuths.
pub fn write_layout(
    source: &Path,
    dest: &Path,
    format: DatasetFormat,
    options: &LayoutOptions,
) -> Result<LayoutSummary> {
    let mut dataset = Dataset::open_as(source, DatasetFormat::Oxford)?;
    if let Some(res) = options.source_range_resolution_m {
        dataset.set_range_resolution(res)?;
    }
    if dataset.ground_truth().is_none() {
        return Err(IoError::Dataset {
            path: source.join(crate::dataset::GT_FILE),
            reason: "missing: converting a dataset needs its ground truth".into(),
        });
    }
    let trajectory: std::collections::HashMap<TimestampUs, Pose2> = dataset
        .gt_trajectory()
        .into_iter()
        .map(|s| (s.radar_timestamp, s.pose))
        .collect();
    let target_res = match format {
        DatasetFormat::Oxford => dataset.range_resolution(),
        _ => format.range_resolution(dataset.scans()[0].radar_timestamp),
    };
    let resampled = (target_res - dataset.range_resolution()).abs() > 1e-12;
    let anchor = pose_from_xyyaw(options.east_m, options.north_m, options.heading_rad);
    let radar_dir = dest.join(format.radar_dir());
    create_dir(&radar_dir)?;

    // (pose time us, world pose of the radar in a y-left frame)
    let mut poses: Vec<(TimestampUs, Pose2)> = Vec::new();
    let mut names: Vec<i64> = Vec::new();
    let mut files = Vec::new();
    let mut oxford_listing = Vec::new();
    let mulran_names: Vec<i64> = dataset
        .scans()
        .iter()
        .map(|s| s.radar_timestamp.saturating_mul(1000))
        .collect();
    let sweeps = formats::mulran_sweeps(&mulran_names);
    for (i, scan) in dataset.stream(StreamOptions::default()) {
        let scan = scan?;
        let scan = if resampled {
            resample_range(&scan, target_res)
        } else {
            scan
        };
        let gt_pose = trajectory.get(&dataset.scans()[i].radar_timestamp);
        let world = gt_pose.map(|p| anchor * to_y_left(p));
        let path = match format {
            DatasetFormat::Oxford => {
                let path = radar_dir.join(format!("{}.png", scan.first_timestamp()));
                oxford_listing.push(scan.first_timestamp());
                scan.write_png(&path)?;
                path
            }
            DatasetFormat::Boreas => {
                let name = scan.timestamps[(scan.rows() / 2).saturating_sub(1)];
                let path = radar_dir.join(format!("{name}.png"));
                scan.write_png(&path)?;
                if let Some(w) = world {
                    poses.push((name, w));
                }
                path
            }
            DatasetFormat::Mulran => {
                let name_ns = scan.first_timestamp().saturating_mul(1000);
                let path = radar_dir.join(format!("{name_ns}.png"));
                if scan.rows() != formats::MULRAN_AZIMUTHS {
                    return Err(IoError::InvalidArgument(format!(
                        "{}: {} azimuths, but a MulRan scan has {}",
                        dataset.scans()[i].path.display(),
                        scan.rows(),
                        formats::MULRAN_AZIMUTHS
                    )));
                }
                write_atomically(&path, &mulran_png(&scan)?)?;
                names.push(name_ns);
                if let Some(w) = world {
                    let mid = formats::mulran_mid_timestamp(name_ns, scan.rows(), sweeps[i]);
                    poses.push((mid, w));
                }
                path
            }
        };
        files.push(path);
    }
    match format {
        DatasetFormat::Oxford => {
            crate::dataset::write_radar_timestamps(
                &dest.join(crate::dataset::TIMESTAMPS_FILE),
                &oxford_listing,
            )?;
            create_dir(&dest.join("gt"))?;
            let gt_path = dest.join(crate::dataset::GT_FILE);
            let bytes = std::fs::read(source.join(crate::dataset::GT_FILE))
                .map_err(|e| IoError::io(source.join(crate::dataset::GT_FILE), e))?;
            write_atomically(&gt_path, &bytes)?;
        }
        DatasetFormat::Boreas => write_boreas_poses(dest, &poses)?,
        DatasetFormat::Mulran => write_mulran_poses(dest, &poses, &names)?,
    }
    Ok(LayoutSummary {
        format,
        scans: files.len(),
        poses: match format {
            DatasetFormat::Oxford => dataset.gt_pairs_present().len() + 1,
            _ => poses.len(),
        },
        range_resolution_m: target_res,
        resampled,
        scan_files: files,
    })
}

/// Velocity (world, per second) and yaw rate (counter-clockwise, rad/s) at pose `i` by
/// central differences (one-sided at the ends); zero for a single pose.
fn rates(poses: &[(TimestampUs, Pose2)], i: usize) -> ([f64; 2], f64) {
    let (a, b) = (i.saturating_sub(1), (i + 1).min(poses.len() - 1));
    if a == b {
        return ([0.0; 2], 0.0);
    }
    let dt = (poses[b].0 - poses[a].0) as f64 * 1e-6;
    let (pa, pb) = (&poses[a].1, &poses[b].1);
    let d = pb.translation.vector - pa.translation.vector;
    let dyaw = (pa.inverse() * pb).rotation.angle();
    ([d.x / dt, d.y / dt], dyaw / dt)
}

/// Writes Boreas `applanix/radar_poses.csv`: roll pi (the radar's z axis down), pitch 0,
/// yaw the heading counter-clockwise from East; velocities and rates from differences.
fn write_boreas_poses(dest: &Path, poses: &[(TimestampUs, Pose2)]) -> Result<()> {
    let dir = dest.join("applanix");
    create_dir(&dir)?;
    let mut text = String::from(formats::BOREAS_POSES_HEADER);
    text.push('\n');
    for (i, (t, p)) in poses.iter().enumerate() {
        let ([ve, vn], yaw_rate) = rates(poses, i);
        let [x, y, heading] = pose_to_xyyaw(p);
        // angular velocity in the sensor frame, whose z points down
        let _ = writeln!(
            text,
            "{t},{x},{y},0,{ve},{vn},0,{},0,{heading},{},0,0",
            std::f64::consts::PI,
            -yaw_rate
        );
    }
    write_atomically(&dest.join(formats::BOREAS_POSES_FILE), text.as_bytes())
}

/// Writes MulRan `global_pose.csv` (base_link poses, the radar extrinsic removed) and
/// `sensor_data/navtech_top_stamp.csv`.
fn write_mulran_poses(dest: &Path, poses: &[(TimestampUs, Pose2)], names: &[i64]) -> Result<()> {
    let [ex, ey, eyaw] = formats::MULRAN_BASE_TO_RADAR;
    let radar_in_base = pose_from_xyyaw(ex, ey, eyaw);
    let mut text = String::new();
    for (t, p) in poses {
        let base = p * radar_in_base.inverse();
        let [x, y, h] = pose_to_xyyaw(&base);
        let (s, c) = h.sin_cos();
        let _ = writeln!(
            text,
            "{},{c},{},0,{x},{s},{c},0,{y},0,0,1,0",
            t.saturating_mul(1000),
            -s
        );
    }
    write_atomically(&dest.join(formats::MULRAN_POSES_FILE), text.as_bytes())?;
    let stamps: String = names.iter().map(|n| format!("{n}\n")).collect();
    write_atomically(&dest.join(formats::MULRAN_STAMPS_FILE), stamps.as_bytes())
}
