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
        slant_height_m: 0.0,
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

/// The range tail of bright returns: over the bright peaks of `scans` between `min_range_m`
/// and `max_range_m` (bytes 100-130, the maximum over 5 azimuths x 31 bins), the mean byte
/// excess 16-40 bins beyond the peak over the same distances before it. A reflector's
/// return trails outwards (volume behind a surface, the range window), so the k strongest
/// bins of an azimuth sit outwards of it; scan matchers are biased by it (the dense
/// odometry's `peak_window_bins`). `None` without peaks.
pub fn range_tail_excess(scans: &[PolarScan], min_range_m: f64, max_range_m: f64) -> Option<f64> {
    let (mut n, mut sum) = (0usize, 0f64);
    for s in scans {
        let (rows, bins) = (s.rows() as isize, s.bins);
        let at = |i: isize, k: usize| s.power[(i.rem_euclid(rows) as usize) * bins + k];
        for i in 0..rows {
            for k in 40..bins.saturating_sub(40) {
                let r = (k as f64 + 0.5) * s.range_resolution;
                let p = at(i, k);
                if r < min_range_m || r >= max_range_m || !(100..=130).contains(&p) {
                    continue;
                }
                let is_max = (-2..=2isize).all(|di| {
                    (k - 15..=k + 15).all(|kk| {
                        let q = at(i + di, kk);
                        q < p || (q == p && (di, kk as isize) >= (0, k as isize))
                    })
                });
                if is_max {
                    let excess: f64 = (16..=40)
                        .map(|d| at(i, k + d) as f64 - at(i, k - d) as f64)
                        .sum();
                    sum += excess / 25.0;
                    n += 1;
                }
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Range bands of the structure statistics, metres: `[start, end)` (issue 18).
pub const STRUCTURE_BANDS_M: [(f64, f64); 4] =
    [(2.0, 25.0), (25.0, 50.0), (50.0, 100.0), (100.0, 163.0)];

/// Byte thresholds of the strong-return statistics (a bin at or above is "strong").
pub const STRUCTURE_THRESHOLDS: [u8; 2] = [60, 90];

/// Byte threshold of the bright runs and isolated point returns.
pub const BRIGHT_BYTE: u8 = 90;

/// Range cell (bins) over which bins are merged (maximum) before azimuth runs are counted,
/// so that a wall whose range changes slowly with azimuth still forms one run.
const AZIMUTH_RUN_CELL_BINS: usize = 12;

/// Where the strong returns of a set of scans are: per range band and threshold, the
/// density and the azimuth coverage; the shape of bright structure (runs along range and
/// azimuth, isolated points). Computed on power bytes, so real and simulated scans compare
/// directly. Ranges are bin centres `(k + 0.5) * range_resolution`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StructureStatistics {
    /// Number of scans.
    pub scans: usize,
    /// `[threshold][band]` ([`STRUCTURE_THRESHOLDS`], [`STRUCTURE_BANDS_M`]): mean number of
    /// bins per scan at or above the threshold.
    pub strong_bins: Vec<Vec<f64>>,
    /// `[threshold][band]`: fraction of azimuth rows with at least one bin at or above the
    /// threshold in the band (0-1).
    pub azimuth_share: Vec<Vec<f64>>,
    /// Bright (>= [`BRIGHT_BYTE`]) runs along range beyond 2 m: mean length, metres.
    pub range_run_mean_m: f64,
    /// Fraction of those range runs at least 2 m long (grazing-incidence facade streaks).
    pub range_run_long_fraction: f64,
    /// Bright runs along azimuth (consecutive rows, per 0.5 m range cell) beyond 2 m: mean
    /// length, rows.
    pub azimuth_run_mean_rows: f64,
    /// Fraction of those azimuth runs at least 8 rows (7.2 deg) long (walls across the beam).
    pub azimuth_run_long_fraction: f64,
    /// Per band: mean number per scan of isolated point returns, i.e. 8-connected bright
    /// blobs at most 1 m along range and 4 rows along azimuth (poles, signs, trunks),
    /// counted in the band of their nearest bin.
    pub isolated_points: Vec<f64>,
    /// Near-to-far ratio: bright bins at 2-25 m over bright bins at 50-163 m.
    pub near_far_ratio: f64,
}

impl StructureStatistics {
    /// Statistics over `scans` (at least one).
    pub fn compute(scans: &[PolarScan]) -> Self {
        let nb = STRUCTURE_BANDS_M.len();
        let nt = STRUCTURE_THRESHOLDS.len();
        let mut strong = vec![vec![0f64; nb]; nt];
        let mut share = vec![vec![0f64; nb]; nt];
        let mut rows_total = 0usize;
        let (mut rr_n, mut rr_sum, mut rr_long) = (0usize, 0f64, 0usize);
        let (mut ar_n, mut ar_sum, mut ar_long) = (0usize, 0f64, 0usize);
        let mut isolated = vec![0f64; nb];
        for s in scans {
            let res = s.range_resolution;
            let band_of = |k: usize| -> Option<usize> {
                let r = (k as f64 + 0.5) * res;
                STRUCTURE_BANDS_M
                    .iter()
                    .position(|&(lo, hi)| r >= lo && r < hi)
            };
            let bands: Vec<Option<usize>> = (0..s.bins).map(band_of).collect();
            let k_min = bands.iter().position(|b| b.is_some()).unwrap_or(s.bins);
            let rows = s.rows();
            let cells = s.bins.div_ceil(AZIMUTH_RUN_CELL_BINS);
            let mut cell_bright = vec![false; rows * cells];
            for i in 0..rows {
                let row = s.row(i);
                rows_total += 1;
                let mut hit = vec![[false; 4]; nt];
                for (k, &v) in row.iter().enumerate() {
                    let Some(b) = bands[k] else { continue };
                    for (t, &thr) in STRUCTURE_THRESHOLDS.iter().enumerate() {
                        if v >= thr {
                            strong[t][b] += 1.0;
                            hit[t][b] = true;
                        }
                    }
                    if v >= BRIGHT_BYTE {
                        cell_bright[i * cells + k / AZIMUTH_RUN_CELL_BINS] = true;
                    }
                }
                for t in 0..nt {
                    for b in 0..nb {
                        if hit[t][b] {
                            share[t][b] += 1.0;
                        }
                    }
                }
                // range runs
                let mut run = 0usize;
                for k in k_min..=row.len() {
                    let bright = k < row.len() && bands[k].is_some() && row[k] >= BRIGHT_BYTE;
                    if bright {
                        run += 1;
                    } else if run > 0 {
                        let m = run as f64 * res;
                        rr_n += 1;
                        rr_sum += m;
                        rr_long += usize::from(m >= 2.0);
                        run = 0;
                    }
                }
            }
            // azimuth runs per range cell (not wrapped: a run through row 0 counts twice)
            let c_min = k_min / AZIMUTH_RUN_CELL_BINS + 1;
            for c in c_min..cells {
                let mut run = 0usize;
                for i in 0..=rows {
                    if i < rows && cell_bright[i * cells + c] {
                        run += 1;
                    } else if run > 0 {
                        ar_n += 1;
                        ar_sum += run as f64;
                        ar_long += usize::from(run >= 8);
                        run = 0;
                    }
                }
            }
            for (b, n) in isolated_points(s, &bands).into_iter().enumerate() {
                isolated[b] += n as f64;
            }
        }
        let n = scans.len().max(1) as f64;
        let rows_total = rows_total.max(1) as f64;
        for t in 0..nt {
            for b in 0..nb {
                strong[t][b] /= n;
                share[t][b] /= rows_total;
            }
        }
        let bright = STRUCTURE_THRESHOLDS
            .iter()
            .position(|&t| t == BRIGHT_BYTE)
            .unwrap_or(nt - 1);
        let far = strong[bright][2] + strong[bright][3];
        StructureStatistics {
            scans: scans.len(),
            range_run_mean_m: rr_sum / rr_n.max(1) as f64,
            range_run_long_fraction: rr_long as f64 / rr_n.max(1) as f64,
            azimuth_run_mean_rows: ar_sum / ar_n.max(1) as f64,
            azimuth_run_long_fraction: ar_long as f64 / ar_n.max(1) as f64,
            isolated_points: isolated.into_iter().map(|v| v / n).collect(),
            near_far_ratio: if far > 0.0 {
                strong[bright][0] / far
            } else {
                f64::INFINITY
            },
            strong_bins: strong,
            azimuth_share: share,
        }
    }

    /// Named values in a fixed order (for tables and tests): per threshold and band the
    /// strong bins per scan and the azimuth share (percent), then the run, point and
    /// near/far statistics.
    pub fn named(&self) -> Vec<(String, f64)> {
        let mut v = Vec::new();
        for (t, thr) in STRUCTURE_THRESHOLDS.iter().enumerate() {
            for (b, (lo, hi)) in STRUCTURE_BANDS_M.iter().enumerate() {
                v.push((
                    format!(">={thr} bins {lo:.0}-{hi:.0} m"),
                    self.strong_bins[t][b],
                ));
                v.push((
                    format!(">={thr} azimuth % {lo:.0}-{hi:.0} m"),
                    100.0 * self.azimuth_share[t][b],
                ));
            }
        }
        v.push(("range run mean m".into(), self.range_run_mean_m));
        v.push((
            "range runs >= 2 m %".into(),
            100.0 * self.range_run_long_fraction,
        ));
        v.push(("azimuth run mean rows".into(), self.azimuth_run_mean_rows));
        v.push((
            "azimuth runs >= 8 rows %".into(),
            100.0 * self.azimuth_run_long_fraction,
        ));
        for (b, (lo, hi)) in STRUCTURE_BANDS_M.iter().enumerate() {
            v.push((
                format!("point returns {lo:.0}-{hi:.0} m"),
                self.isolated_points[b],
            ));
        }
        v.push(("near/far ratio".into(), self.near_far_ratio));
        v
    }
}

/// Isolated point returns per band of one scan (see [`StructureStatistics::isolated_points`]).
fn isolated_points(s: &PolarScan, bands: &[Option<usize>]) -> Vec<usize> {
    let (rows, bins) = (s.rows(), s.bins);
    let mut out = vec![0usize; STRUCTURE_BANDS_M.len()];
    let bright = |i: usize, k: usize| bands[k].is_some() && s.power[i * bins + k] >= BRIGHT_BYTE;
    let mut seen = vec![false; rows * bins];
    let max_bins = (1.0 / s.range_resolution).ceil() as usize;
    let mut stack = Vec::new();
    for i in 0..rows {
        for k in 0..bins {
            if seen[i * bins + k] || !bright(i, k) {
                continue;
            }
            seen[i * bins + k] = true;
            stack.push((i, k));
            let (mut k_lo, mut k_hi, mut rows_in) = (k, k, Vec::new());
            while let Some((a, b)) = stack.pop() {
                k_lo = k_lo.min(b);
                k_hi = k_hi.max(b);
                if !rows_in.contains(&a) && rows_in.len() <= 8 {
                    rows_in.push(a);
                }
                for da in [rows - 1, 0, 1] {
                    let a2 = (a + da) % rows;
                    for b2 in [b.wrapping_sub(1), b, b + 1] {
                        if b2 >= bins || seen[a2 * bins + b2] || !bright(a2, b2) {
                            continue;
                        }
                        seen[a2 * bins + b2] = true;
                        stack.push((a2, b2));
                    }
                }
            }
            if k_hi - k_lo < max_bins && rows_in.len() <= 4 {
                if let Some(b) = bands[k_lo] {
                    out[b] += 1;
                }
            }
        }
    }
    out
}

/// A side-by-side table of real and simulated structure statistics with the relative
/// difference.
pub fn structure_table(real: &StructureStatistics, sim: &StructureStatistics) -> String {
    let mut out = format!(
        "{:<28} {:>9} {:>9} {:>8}\n",
        "structure (per scan)", "real", "sim", "diff"
    );
    for ((name, r), (_, s)) in real.named().into_iter().zip(sim.named()) {
        let diff = if r.abs() > 1e-9 && r.is_finite() && s.is_finite() {
            format!("{:+.0}%", 100.0 * (s - r) / r)
        } else {
            "-".to_string()
        };
        out.push_str(&format!("{name:<28} {r:>9.2} {s:>9.2} {diff:>8}\n"));
    }
    out
}
