//! The dataset layouts [`Dataset`](crate::Dataset) reads: Oxford Radar RobotCar, Boreas
//! (UTIAS) and MulRan, and the conversion of their absolute poses into our relative ground
//! truth `T_{k-1,k}` (x forward, y right, z down, yaw positive = right turn).
//!
//! **Status**: the Boreas and MulRan readers are written from the formats' public
//! documentation and devkits and verified on simulated data written by
//! [`write_layout`](crate::layout::write_layout); they have not yet been run on real Boreas
//! or MulRan files.
//!
//! # Oxford Radar RobotCar
//! `radar/<t>.png` (8-bit grey, one row per azimuth: int64 LE UNIX us, uint16 LE encoder of
//! 5600 ticks, valid byte, then the power bins), `radar.timestamps`, and
//! `gt/radar_odometry.csv` with relative poses already in our convention. The file name is
//! row 0's timestamp. 0.0432 m bins (the official SDK). See [`crate::polar`] and
//! [`crate::gt`].
//!
//! # Boreas
//! Sources: `utiasASRL/pyboreas`, `DATA_REFERENCE.md` (folder layout, timestamps, pose
//! file, radar section), `pyboreas/utils/radar.py` (`load_radar`),
//! `pyboreas/utils/utils.py` (`get_transform`, `yawPitchRollToRot`, `roll`, `pitch`, `yaw`),
//! `pyboreas/utils/odometry.py` (`convert_line_to_pose`), `pyboreas/data/metadata_splits.py`
//! (`radar_resolution_upgrade_time`).
//!
//! - Layout: `radar/<t>.png` and `applanix/radar_poses.csv` (detected by the latter).
//! - Scans: the Oxford polar PNG layout (11 metadata bytes a row, 5600 encoder ticks); the
//!   Navtech CIR204-H gives 400 azimuths and 3360 bins. The file name `t` is **not** row 0's
//!   time but the scan's middle, the time of row `floor(M / 2) - 1` (DATA_REFERENCE
//!   "Timestamps"). The reader therefore reads each scan's row 0 when opening (one PNG row,
//!   not the whole image) and keys the scan by it, as the rest of radar-slam expects; the
//!   name must lie between the scan's first and last row times.
//! - Range: 0.0596 m per bin for scans before `1632182400` s UNIX (2021-09-21), 0.04381 m
//!   after (`load_radar`); [`BOREAS_RANGE_OFFSET_M`] (-0.31 m, DATA_REFERENCE) is documented
//!   but not applied, as `load_radar` does not apply it either.
//! - Poses: `t, x, y, z, vx, vy, vz, r, p, y, wz, wy, wx` after one header line; `t` is the
//!   scan's file name (UNIX us), `(x, y, z)` metres in the fixed ENU frame, `(r, p, y)`
//!   radians. The pose of the radar in ENU is `T_enu_radar = [C | (x, y, z)]` with
//!   `C = C1(r) C2(p) C3(y)`, the principal rotations of Barfoot's *State Estimation*
//!   (`C3(y) = [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]`, pyboreas `get_transform`). Our
//!   relative pose is `T_{k-1,k} = T_enu_radar(k-1)^-1 T_enu_radar(k)` projected onto the
//!   sensor's x-y plane (x, y of the translation; yaw = `atan2(R10, R00)`).
//! - Frame: the radar frame of the pose file is x forward along azimuth 0; its z axis points
//!   down (roll about pi: pyboreas' 2D evaluation rounds roll and pitch to multiples of pi,
//!   and its BEV transform `get_T_bev_metric` draws +y to the right of +x, as the Navtech
//!   azimuth turns), so it is our frame and a right turn has positive yaw. Should a file
//!   give the radar's z axis pointing up (y left), the reader turns it into ours with
//!   `diag(1, -1, -1)` on both sides (checked per pair), so the sign comes out right in
//!   either case.
//!
//! # MulRan
//! Sources: the MulRan dataset page (folder layout), `irapkaist/file_player_mulran` as
//! reimplemented in `amock/mulran2bag` (`src/mulran2bag.cpp`: `global_pose.csv` parsing, the
//! polar image read as mono8, the `base_link -> radar_polar` extrinsic).
//!
//! - Layout: `sensor_data/radar/polar/<t_ns>.png` and `global_pose.csv` at the root
//!   (detected by `sensor_data/radar/polar/`); `sensor_data/navtech_top_stamp.csv` lists the
//!   scan times (written by the writer, not needed by the reader).
//! - Scans: 8-bit grey, one row per azimuth and one column per range bin, **no metadata
//!   columns**. The reader requires [`MULRAN_AZIMUTHS`] (400) rows, gives them evenly spaced
//!   encoder values (`round(i * 5600 / rows)`) and times from the file name:
//!   row `i` at `t_ns / 1000 + i * sweep / rows` us, the sweep being the time to the next
//!   scan, at most 250 ms (4 Hz; [`mulran_sweeps`]). MulRan does not say whether the name is
//!   the start or the middle of the sweep; we take the start.
//!   All rows are marked valid. 0.0596 m per bin (the CIR204-H of Boreas; MulRan's own
//!   documentation gives no value, so this is an assumption worth checking on real data).
//! - Poses: no header; `t_ns, r00, r01, r02, tx, r10, r11, r12, ty, r20, r21, r22, tz`, the
//!   3x4 row-major pose of the vehicle's `base_link` (x forward, y left, z up) in a fixed
//!   world frame. The radar is at [`MULRAN_BASE_TO_RADAR`] (x 1.50 m, y -0.04 m, yaw 0.9
//!   deg in `base_link`, mulran2bag's static transform). The reader projects each pose onto
//!   the ground plane (heading `atan2(r10, r00)`), interpolates it linearly (position and
//!   heading) at each scan's mid-time, moves it to the radar with the extrinsic, forms
//!   `T_{k-1,k}` in the y-left frame and turns it into ours: `(x, y, yaw) -> (x, -y, -yaw)`.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

use crate::error::{IoError, Result};
use crate::se2::{mid_timestamp, pose_from_xyyaw, Pose2, TimestampUs};

/// Boreas range bin before the radar upgrade, metres.
pub const BOREAS_RANGE_RESOLUTION_M: f64 = 0.0596;
/// Boreas range bin after the radar upgrade, metres.
pub const BOREAS_UPGRADED_RANGE_RESOLUTION_M: f64 = 0.04381;
/// UNIX time (seconds) of the Boreas radar upgrade (pyboreas `radar_resolution_upgrade_time`).
pub const BOREAS_UPGRADE_TIME_S: i64 = 1_632_182_400;
/// Range offset Boreas documents for its Navtech (metres; not applied, as in pyboreas).
pub const BOREAS_RANGE_OFFSET_M: f64 = -0.31;
/// Path of the Boreas radar pose file inside a sequence.
pub const BOREAS_POSES_FILE: &str = "applanix/radar_poses.csv";
/// Header line the writer gives the Boreas pose file (the reader skips line 1 whatever it is).
pub const BOREAS_POSES_HEADER: &str =
    "GPSTime,easting,northing,altitude,vel_east,vel_north,vel_up,roll,pitch,heading,angvel_z,angvel_y,angvel_x";
/// MulRan range bin, metres (assumed: the CIR204-H as in Boreas).
pub const MULRAN_RANGE_RESOLUTION_M: f64 = 0.0596;
/// Azimuth rows of a MulRan polar image.
pub const MULRAN_AZIMUTHS: usize = 400;
/// Rotation period the MulRan reader assumes to time the rows, microseconds (4 Hz).
pub const MULRAN_SWEEP_US: i64 = 250_000;
/// Folder of the MulRan polar scans inside a sequence.
pub const MULRAN_RADAR_DIR: &str = "sensor_data/radar/polar";
/// Path of the MulRan pose file inside a sequence.
pub const MULRAN_POSES_FILE: &str = "global_pose.csv";
/// Path of the MulRan radar scan list inside a sequence.
pub const MULRAN_STAMPS_FILE: &str = "sensor_data/navtech_top_stamp.csv";
/// Pose of the MulRan radar in `base_link` (x forward, y left, z up): x, y metres, yaw
/// radians (0.9 deg).
pub const MULRAN_BASE_TO_RADAR: [f64; 3] = [1.50, -0.04, 0.9 * std::f64::consts::PI / 180.0];

/// Which layout a dataset folder is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetFormat {
    /// Oxford Radar RobotCar: `radar/<t>.png`, `radar.timestamps`, `gt/radar_odometry.csv`.
    Oxford,
    /// Boreas (UTIAS): `radar/<t>.png`, `applanix/radar_poses.csv`.
    Boreas,
    /// MulRan: `sensor_data/radar/polar/<t_ns>.png`, `global_pose.csv`.
    Mulran,
}

impl DatasetFormat {
    /// All formats, in detection order.
    pub const ALL: [DatasetFormat; 3] = [
        DatasetFormat::Mulran,
        DatasetFormat::Boreas,
        DatasetFormat::Oxford,
    ];

    /// Lower-case name (`oxford`, `boreas`, `mulran`), as printed by `radar-slam info`.
    pub fn name(self) -> &'static str {
        match self {
            DatasetFormat::Oxford => "oxford",
            DatasetFormat::Boreas => "boreas",
            DatasetFormat::Mulran => "mulran",
        }
    }

    /// Guesses the layout of a folder from the files it has: `sensor_data/radar/polar/` is
    /// MulRan, `applanix/radar_poses.csv` or an `applanix/` folder beside `radar/` is Boreas,
    /// anything else Oxford (whose own checks then report what is missing).
    pub fn detect(root: &Path) -> DatasetFormat {
        if root.join(MULRAN_RADAR_DIR).is_dir() {
            DatasetFormat::Mulran
        } else if root.join(BOREAS_POSES_FILE).is_file() || root.join("applanix").is_dir() {
            DatasetFormat::Boreas
        } else {
            DatasetFormat::Oxford
        }
    }

    /// The folder holding the scans, relative to the dataset root.
    pub fn radar_dir(self) -> &'static str {
        match self {
            DatasetFormat::Oxford | DatasetFormat::Boreas => "radar",
            DatasetFormat::Mulran => MULRAN_RADAR_DIR,
        }
    }

    /// The ground-truth file, relative to the dataset root.
    pub fn ground_truth_file(self) -> &'static str {
        match self {
            DatasetFormat::Oxford => crate::dataset::GT_FILE,
            DatasetFormat::Boreas => BOREAS_POSES_FILE,
            DatasetFormat::Mulran => MULRAN_POSES_FILE,
        }
    }

    /// Metres per range bin of a scan recorded at `time_us` (UNIX us): Oxford 0.0432,
    /// Boreas 0.0596 (0.04381 after the 2021-09-21 upgrade), MulRan 0.0596.
    pub fn range_resolution(self, time_us: TimestampUs) -> f64 {
        match self {
            DatasetFormat::Oxford => crate::polar::DEFAULT_RANGE_RESOLUTION_M,
            DatasetFormat::Boreas if time_us.div_euclid(1_000_000) > BOREAS_UPGRADE_TIME_S => {
                BOREAS_UPGRADED_RANGE_RESOLUTION_M
            }
            DatasetFormat::Boreas => BOREAS_RANGE_RESOLUTION_M,
            DatasetFormat::Mulran => MULRAN_RANGE_RESOLUTION_M,
        }
    }

    /// Range bins of the format's radar (Oxford CTS350-X 3768, Boreas and MulRan CIR204-H
    /// 3360). Informative: scans are read with the bins their images have.
    pub fn nominal_bins(self) -> usize {
        match self {
            DatasetFormat::Oxford => 3768,
            DatasetFormat::Boreas | DatasetFormat::Mulran => 3360,
        }
    }
}

impl std::fmt::Display for DatasetFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for DatasetFormat {
    type Err = IoError;

    fn from_str(s: &str) -> Result<Self> {
        DatasetFormat::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                IoError::InvalidArgument(format!(
                    "unknown dataset format `{s}` (expected oxford, boreas or mulran)"
                ))
            })
    }
}

/// One absolute pose read from a Boreas or MulRan pose file, already in our frame
/// conventions for the radar: the pose `T_world_radar` with the radar's x forward, y right,
/// z down, as a 3D rotation and translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbsolutePose {
    /// Time of the pose, UNIX us (Boreas: the scan's file name; MulRan: the row's time).
    pub time_us: TimestampUs,
    /// Rotation of the radar frame into the world frame.
    pub rotation: Matrix3<f64>,
    /// Position of the radar in the world frame, metres.
    pub translation: Vector3<f64>,
}

/// `diag(1, -1, -1)`: turns a y-left, z-up frame into y-right, z-down (and back).
fn flip() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
}

/// Barfoot's principal rotation about x (pyboreas `roll`).
fn c1(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// Barfoot's principal rotation about y (pyboreas `pitch`).
fn c2(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Barfoot's principal rotation about z (pyboreas `yaw`).
fn c3(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `C_enu_sensor` of a Boreas pose row from roll, pitch and yaw (pyboreas
/// `yawPitchRollToRot(y, p, r) = roll(r) @ pitch(p) @ yaw(y)`).
pub fn boreas_rotation(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    c1(roll) * c2(pitch) * c3(yaw)
}

/// The relative pose `T_{a,b}` (pose of b in a) of two absolute poses, projected onto a's
/// x-y plane, in our convention. If a's z axis points up in the world (a y-left frame), the
/// pair is first turned into y-right, z-down frames.
pub fn relative_planar(a: &AbsolutePose, b: &AbsolutePose) -> Pose2 {
    let (mut ra, mut rb) = (a.rotation, b.rotation);
    // world z is up for both ENU (Boreas) and MulRan's world frame
    if ra[(2, 2)] > 0.0 {
        ra *= flip();
        rb *= flip();
    }
    let r = ra.transpose() * rb;
    let t = ra.transpose() * (b.translation - a.translation);
    pose_from_xyyaw(t.x, t.y, r[(1, 0)].atan2(r[(0, 0)]))
}

fn parse_f64(field: &str, what: &str) -> std::result::Result<f64, String> {
    let v: f64 = field
        .trim()
        .parse()
        .map_err(|_| format!("{what} `{}` is not a number", field.trim()))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{what} `{}` is not finite", field.trim()))
    }
}

/// A pose file's rows: skips `header` lines and blank ones; each row must have a count of
/// comma-separated fields in `fields` (`expected` says which), an integer time (`unit`) in
/// strictly increasing order, then `names.len()` finite numbers. Errors name the file and line.
fn read_timed_rows(
    path: &Path,
    header: usize,
    fields: impl std::ops::RangeBounds<usize>,
    expected: &str,
    unit: &str,
    names: &[&str],
) -> Result<Vec<(i64, Vec<f64>)>> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    let mut out: Vec<(i64, Vec<f64>)> = Vec::new();
    for (k, line) in text.lines().enumerate().skip(header) {
        let err = |reason: String| IoError::Parse {
            path: path.to_path_buf(),
            line: k + 1,
            reason,
        };
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if !fields.contains(&f.len()) {
            return Err(err(format!("expected {expected}, found {}", f.len())));
        }
        let time: i64 = f[0]
            .trim()
            .parse()
            .map_err(|_| err(format!("time `{}` is not an integer ({unit})", f[0].trim())))?;
        let values = names
            .iter()
            .enumerate()
            .map(|(j, name)| parse_f64(f[j + 1], name).map_err(err))
            .collect::<Result<Vec<f64>>>()?;
        if let Some((prev, _)) = out.last() {
            if time <= *prev {
                return Err(err(format!(
                    "time {time} does not come after the previous row's {prev}"
                )));
            }
        }
        out.push((time, values));
    }
    Ok(out)
}

/// Reads a Boreas `applanix/radar_poses.csv`: one header line, then
/// `t, x, y, z, vx, vy, vz, r, p, y, wz, wy, wx` per scan (see the module documentation).
/// Rows must be in strictly increasing time order.
pub fn read_boreas_poses(path: &Path) -> Result<Vec<AbsolutePose>> {
    let names = ["x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw"];
    let rows = read_timed_rows(
        path,
        1,
        10..,
        "13 fields `t,x,y,z,vx,vy,vz,r,p,y,wz,wy,wx`",
        "UNIX us",
        &names,
    )?;
    Ok(rows
        .into_iter()
        .map(|(time_us, v)| AbsolutePose {
            time_us,
            rotation: boreas_rotation(v[6], v[7], v[8]),
            translation: Vector3::new(v[0], v[1], v[2]),
        })
        .collect())
}

/// One row of MulRan's `global_pose.csv`, projected onto the ground plane: `base_link` in the
/// world frame (y left, z up), x, y metres and heading radians (counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MulranPose {
    /// Time, UNIX ns.
    pub time_ns: i64,
    /// `(x, y, heading)` of `base_link` in the world, y-left convention.
    pub xy_heading: [f64; 3],
}

/// Reads MulRan's `global_pose.csv` (no header; `t_ns` and a row-major 3x4 pose per line).
pub fn read_mulran_poses(path: &Path) -> Result<Vec<MulranPose>> {
    const NAMES: [&str; 12] = [
        "pose element 1",
        "pose element 2",
        "pose element 3",
        "pose element 4",
        "pose element 5",
        "pose element 6",
        "pose element 7",
        "pose element 8",
        "pose element 9",
        "pose element 10",
        "pose element 11",
        "pose element 12",
    ];
    let rows = read_timed_rows(
        path,
        0,
        13..=13,
        "13 fields (t_ns and a 3x4 pose)",
        "UNIX ns",
        &NAMES,
    )?;
    // row-major [r00 r01 r02 tx; r10 r11 r12 ty; r20 r21 r22 tz]
    Ok(rows
        .into_iter()
        .map(|(time_ns, m)| MulranPose {
            time_ns,
            xy_heading: [m[3], m[7], m[4].atan2(m[0])],
        })
        .collect())
}

/// Wraps an angle to `(-pi, pi]`.
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * std::f64::consts::PI);
    if w > std::f64::consts::PI {
        w - 2.0 * std::f64::consts::PI
    } else {
        w
    }
}

/// MulRan's `base_link` pose at `time_ns`, linearly interpolated (heading along the shorter
/// way) between the rows around it; `None` outside the rows' span. An exact time gives its
/// row unchanged.
pub fn interpolate_mulran(poses: &[MulranPose], time_ns: i64) -> Option<[f64; 3]> {
    let i = poses.partition_point(|p| p.time_ns < time_ns);
    let hit = poses.get(i)?;
    if hit.time_ns == time_ns {
        return Some(hit.xy_heading);
    }
    let before = poses.get(i.checked_sub(1)?)?;
    let f = (time_ns - before.time_ns) as f64 / (hit.time_ns - before.time_ns) as f64;
    let [x0, y0, h0] = before.xy_heading;
    let [x1, y1, h1] = hit.xy_heading;
    Some([
        x0 + f * (x1 - x0),
        y0 + f * (y1 - y0),
        h0 + f * wrap(h1 - h0),
    ])
}

/// The MulRan radar's absolute pose from a `base_link` pose (both y-left, counter-clockwise).
pub fn mulran_radar_pose(base: [f64; 3]) -> Pose2 {
    let [ex, ey, eyaw] = MULRAN_BASE_TO_RADAR;
    pose_from_xyyaw(base[0], base[1], base[2]) * pose_from_xyyaw(ex, ey, eyaw)
}

/// The sweep time (us) the MulRan reader gives each scan of a sequence named `names_ns`
/// (sorted): the time to the next scan, at most [`MULRAN_SWEEP_US`] (a longer gap is a
/// dropped scan); the last scan takes the previous one's; a lone scan 250 ms.
pub fn mulran_sweeps(names_ns: &[i64]) -> Vec<i64> {
    let us: Vec<i64> = names_ns.iter().map(|n| n.div_euclid(1000)).collect();
    let mut out: Vec<i64> = us
        .windows(2)
        .map(|w| (w[1] - w[0]).clamp(0, MULRAN_SWEEP_US))
        .collect();
    if !us.is_empty() {
        out.push(out.last().copied().unwrap_or(MULRAN_SWEEP_US));
    }
    out
}

/// Row timestamps the MulRan reader gives a scan named `name_ns` with `rows` azimuths and a
/// sweep of `sweep_us` ([`mulran_sweeps`]): row `i` at `name_ns / 1000 + i * sweep_us / rows`
/// us (rounded down), so the last row comes before the next scan.
pub fn mulran_row_timestamps(name_ns: i64, rows: usize, sweep_us: i64) -> Vec<TimestampUs> {
    let t0 = name_ns.div_euclid(1000);
    (0..rows as i64)
        .map(|i| t0 + i * sweep_us / rows.max(1) as i64)
        .collect()
}

/// Mid-time (us) of a MulRan scan, as the reader times it ([`mulran_row_timestamps`]).
pub fn mulran_mid_timestamp(name_ns: i64, rows: usize, sweep_us: i64) -> TimestampUs {
    let t = mulran_row_timestamps(name_ns, rows, sweep_us);
    mid_timestamp(t[0], t[t.len() - 1])
}

/// Evenly spaced encoder values of `rows` azimuths: `round(i * 5600 / rows)`.
pub fn even_encoders(rows: usize) -> Vec<u16> {
    let n = crate::polar::ENCODER_SIZE as usize;
    (0..rows)
        .map(|i| (((i * n) as f64 / rows as f64).round() as usize % n) as u16)
        .collect()
}

/// Decodes a MulRan polar PNG (8-bit grey, rows = azimuths, columns = range bins) named
/// `name_ns` with a sweep of `sweep_us` into a scan with even azimuths and times from the
/// name (module documentation).
pub fn read_mulran_scan(
    path: &Path,
    name_ns: i64,
    sweep_us: i64,
    range_resolution: f64,
) -> Result<crate::PolarScan> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    let bad = |reason: String| IoError::BadScan {
        path: path.to_path_buf(),
        reason,
    };
    let decoded =
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).map_err(|e| {
            IoError::Png {
                path: path.to_path_buf(),
                reason: e.to_string(),
            }
        })?;
    let image::DynamicImage::ImageLuma8(grey) = decoded else {
        return Err(bad(format!(
            "not a MulRan polar scan: expected 8-bit greyscale, found {:?}",
            decoded.color()
        )));
    };
    let (bins, rows) = (grey.width() as usize, grey.height() as usize);
    if rows != MULRAN_AZIMUTHS || bins == 0 {
        return Err(bad(format!(
            "not a MulRan polar scan: image is {bins} x {rows} (bins x azimuths), \
             expected {MULRAN_AZIMUTHS} azimuth rows"
        )));
    }
    let scan = crate::PolarScan {
        timestamps: mulran_row_timestamps(name_ns, rows, sweep_us),
        encoders: even_encoders(rows),
        valid_bytes: vec![crate::polar::VALID_BYTE; rows],
        power: grey.into_raw(),
        bins,
        range_resolution,
    };
    scan.validate(path)?;
    Ok(scan)
}

/// Reads row 0's timestamp of an Oxford-layout polar PNG (a Boreas scan) without decoding
/// the rest of the image.
pub fn peek_first_timestamp(path: &Path) -> Result<TimestampUs> {
    let file = std::fs::File::open(path).map_err(|e| IoError::io(path, e))?;
    let png_err = |reason: String| IoError::Png {
        path: path.to_path_buf(),
        reason,
    };
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(|e| png_err(e.to_string()))?;
    let (color, depth) = reader.output_color_type();
    if color != png::ColorType::Grayscale
        || depth != png::BitDepth::Eight
        || reader.info().interlaced
        || reader.info().width as usize <= crate::polar::METADATA_COLUMNS
    {
        return Err(IoError::BadScan {
            path: path.to_path_buf(),
            reason: format!(
                "not a polar radar scan: expected non-interlaced 8-bit greyscale wider than \
                 {} columns, found {color:?} {} bits, {} columns",
                crate::polar::METADATA_COLUMNS,
                depth as u8,
                reader.info().width
            ),
        });
    }
    let row = reader
        .next_row()
        .map_err(|e| png_err(e.to_string()))?
        .ok_or_else(|| png_err("no image rows".into()))?;
    let data = row.data();
    Ok(i64::from_le_bytes(data[0..8].try_into().expect("8 bytes")))
}

/// Parses a scan file name `<integer>.png` into its number, or `None`.
pub fn parse_png_name(path: &Path) -> Option<i64> {
    path.extension()
        .filter(|e| *e == "png")
        .and(path.file_stem())
        .and_then(|s| s.to_str())
        .and_then(|s| s.parse::<i64>().ok())
}

/// The pose file of a format inside `root`, or an error naming it when it is absent.
pub fn require_file(root: &Path, relative: &str, format: DatasetFormat) -> Result<PathBuf> {
    let path = root.join(relative);
    if path.is_file() {
        Ok(path)
    } else {
        Err(IoError::Dataset {
            path,
            reason: format!("missing: a {format} dataset needs its pose file `{relative}`"),
        })
    }
}
