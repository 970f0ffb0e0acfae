//! Raw-byte statistics of polar scans, to compare simulated scans with real ones.

use radar_io::PolarScan;
use serde::Serialize;

/// Range-bin bands over which mean power is reported: `[start, end)` bins.
pub const BANDS: [(usize, usize); 7] = [
    (0, 30),
    (30, 60),
    (60, 100),
    (100, 1000),
    (1000, 2000),
    (2000, 3000),
    (3000, 3768),
];

/// Far-range background band used for the noise statistics: bins `[2500, 3768)` below the
/// scan's 90th percentile in that band (structure removed).
pub const FAR_BAND: (usize, usize) = (2500, 3768);

/// Raw-byte statistics of a set of scans (power bins only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanStatistics {
    /// Number of scans.
    pub scans: usize,
    /// Median, 90th, 99th, 99.9th percentile and maximum byte.
    pub percentiles: [f64; 5],
    /// Fraction of exact zeros.
    pub zero_fraction: f64,
    /// Mean byte per [`BANDS`] entry (`NaN` where the scans have fewer bins).
    pub band_means: Vec<f64>,
    /// Mean and standard deviation of the far-range background ([`FAR_BAND`], all values).
    pub far_mean_std: [f64; 2],
    /// Fraction of rows whose mean (bins >= 100) exceeds 40: bright streaks and near walls.
    pub bright_row_fraction: f64,
}

impl ScanStatistics {
    /// Statistics over `scans` (at least one).
    pub fn compute(scans: &[PolarScan]) -> Self {
        let mut hist = [0u64; 256];
        let mut band_sum = vec![0u64; BANDS.len()];
        let mut band_n = vec![0u64; BANDS.len()];
        let (mut far_sum, mut far_sq, mut far_n) = (0f64, 0f64, 0u64);
        let (mut bright, mut rows_total) = (0usize, 0usize);
        for s in scans {
            for i in 0..s.rows() {
                let row = s.row(i);
                for &v in row {
                    hist[v as usize] += 1;
                }
                for (b, &(lo, hi)) in BANDS.iter().enumerate() {
                    if lo < row.len() {
                        let seg = &row[lo..hi.min(row.len())];
                        band_sum[b] += seg.iter().map(|&v| v as u64).sum::<u64>();
                        band_n[b] += seg.len() as u64;
                    }
                }
                if FAR_BAND.0 < row.len() {
                    for &v in &row[FAR_BAND.0..FAR_BAND.1.min(row.len())] {
                        far_sum += v as f64;
                        far_sq += (v as f64) * (v as f64);
                        far_n += 1;
                    }
                }
                if row.len() > 100 {
                    let m = row[100..].iter().map(|&v| v as f64).sum::<f64>()
                        / (row.len() - 100) as f64;
                    if m > 40.0 {
                        bright += 1;
                    }
                }
                rows_total += 1;
            }
        }
        let total: u64 = hist.iter().sum();
        let pct = |q: f64| -> f64 {
            let target = (q * total as f64).ceil() as u64;
            let mut acc = 0u64;
            for (v, &c) in hist.iter().enumerate() {
                acc += c;
                if acc >= target.max(1) {
                    return v as f64;
                }
            }
            255.0
        };
        let max = hist.iter().rposition(|&c| c > 0).unwrap_or(0) as f64;
        let far_mean = far_sum / far_n.max(1) as f64;
        let far_std = (far_sq / far_n.max(1) as f64 - far_mean * far_mean)
            .max(0.0)
            .sqrt();
        ScanStatistics {
            scans: scans.len(),
            percentiles: [pct(0.5), pct(0.9), pct(0.99), pct(0.999), max],
            zero_fraction: hist[0] as f64 / total.max(1) as f64,
            band_means: (0..BANDS.len())
                .map(|b| {
                    if band_n[b] == 0 {
                        f64::NAN
                    } else {
                        band_sum[b] as f64 / band_n[b] as f64
                    }
                })
                .collect(),
            far_mean_std: if far_n == 0 {
                [f64::NAN, f64::NAN]
            } else {
                [far_mean, far_std]
            },
            bright_row_fraction: bright as f64 / rows_total.max(1) as f64,
        }
    }

    /// Named values in a fixed order (for tables and tests).
    pub fn named(&self) -> Vec<(String, f64)> {
        let mut v = vec![
            ("median".to_string(), self.percentiles[0]),
            ("p90".to_string(), self.percentiles[1]),
            ("p99".to_string(), self.percentiles[2]),
            ("p99.9".to_string(), self.percentiles[3]),
            ("max".to_string(), self.percentiles[4]),
            ("zeros %".to_string(), 100.0 * self.zero_fraction),
        ];
        for (b, &(lo, hi)) in BANDS.iter().enumerate() {
            v.push((format!("mean bins {lo}-{hi}"), self.band_means[b]));
        }
        v.push(("far background mean".to_string(), self.far_mean_std[0]));
        v.push(("far background std".to_string(), self.far_mean_std[1]));
        v.push((
            "bright rows %".to_string(),
            100.0 * self.bright_row_fraction,
        ));
        v
    }
}

/// A side-by-side table of real and simulated statistics with the relative difference.
pub fn comparison_table(real: &ScanStatistics, sim: &ScanStatistics) -> String {
    let mut out = format!(
        "{:<24} {:>9} {:>9} {:>8}\n",
        "statistic (raw bytes)", "real", "sim", "diff"
    );
    for ((name, r), (_, s)) in real.named().into_iter().zip(sim.named()) {
        let diff = if r.abs() > 1e-9 {
            format!("{:+.0}%", 100.0 * (s - r) / r)
        } else {
            "-".to_string()
        };
        out.push_str(&format!("{name:<24} {r:>9.2} {s:>9.2} {diff:>8}\n"));
    }
    out
}

/// Writes an 8-bit PNG with the Cartesian views (SDK conventions, forward up, right to the
/// right) of `scans` side by side, each `width_px` square at `resolution_m` metres per
/// pixel. Power is scaled by `gain` (e.g. 2: the real sensor's maximum 0.53 becomes bright).
pub fn side_by_side_png(
    scans: &[&PolarScan],
    resolution_m: f64,
    width_px: usize,
    gain: f32,
    path: &std::path::Path,
) -> radar_io::Result<()> {
    let config = radar_io::CartesianConfig {
        resolution_m,
        width_px,
        interpolate_crossover: true,
    };
    let gap = 8;
    let total_w = scans.len() * width_px + gap * scans.len().saturating_sub(1);
    let mut pixels = vec![255u8; total_w * width_px];
    for (n, scan) in scans.iter().enumerate() {
        let grid = radar_io::CartesianGrid::for_scan(config, scan)?;
        let img = grid.convert(scan);
        let x0 = n * (width_px + gap);
        for i in 0..width_px {
            for j in 0..width_px {
                let v = (img[[i, j]] * gain * 255.0).clamp(0.0, 255.0) as u8;
                pixels[i * total_w + x0 + j] = v;
            }
        }
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, total_w as u32, width_px as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc
            .write_header()
            .map_err(|e| radar_io::IoError::InvalidArgument(format!("PNG header: {e}")))?;
        w.write_image_data(&pixels)
            .map_err(|e| radar_io::IoError::InvalidArgument(format!("PNG data: {e}")))?;
    }
    radar_io::polar::write_atomically(path, &out)
}
