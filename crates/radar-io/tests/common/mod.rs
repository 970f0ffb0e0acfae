//! Helpers shared by the radar-io integration tests: small synthetic scans and datasets.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use radar_io::{PolarScan, DEFAULT_RANGE_RESOLUTION_M};

/// A small valid scan starting at `t0` (us): `rows` azimuths 250 ms apart in total.
pub fn synthetic_scan(t0: i64, rows: usize, bins: usize) -> PolarScan {
    PolarScan {
        timestamps: (0..rows as i64).map(|i| t0 + 600 * i).collect(),
        encoders: (0..rows)
            .map(|i| ((i * 5600 / rows) as u16 + 13) % 5600)
            .collect(),
        valid_bytes: vec![255; rows],
        power: (0..rows * bins).map(|k| (k * 13 % 200) as u8).collect(),
        bins,
        range_resolution: DEFAULT_RANGE_RESOLUTION_M,
    }
}

/// First-row timestamps of `n` scans 250 ms apart.
pub fn scan_times(n: usize) -> Vec<i64> {
    (0..n as i64)
        .map(|k| 1_500_000_000_000_000 + 250_000 * k)
        .collect()
}

/// Writes a dataset of `n` synthetic scans (radar/ and radar.timestamps) into `dir`.
pub fn write_dataset(dir: &Path, n: usize) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir.join("radar")).unwrap();
    let times = scan_times(n);
    let mut paths = vec![];
    for &t in &times {
        let p = dir.join(format!("radar/{t}.png"));
        synthetic_scan(t, 40, 30).write_png(&p).unwrap();
        paths.push(p);
    }
    radar_io::dataset::write_radar_timestamps(&dir.join("radar.timestamps"), &times).unwrap();
    paths
}

/// A gt CSV row between consecutive scans (mid-times derived from the synthetic layout).
pub fn gt_row(src: i64, dst: i64, x: f64) -> String {
    let mid = |t: i64| radar_io::mid_timestamp(t, t + 600 * 39);
    format!(
        "{},{},{x},0.0,0,0,0,0.001,{src},{dst}\n",
        mid(src),
        mid(dst)
    )
}

/// The gt header line.
pub const GT_HEADER: &str = "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw,source_radar_timestamp,destination_radar_timestamp\n";
