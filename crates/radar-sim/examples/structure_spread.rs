//! Structure statistics (issue 18) of the real tiny scans against simulated samples on
//! several routes and seeds, as one compact table per world model: per threshold and range
//! band the strong bins per scan and the share of azimuths with a strong return, and the
//! worst raw-byte difference. For checking a world model against more than one drive.
//!
//! `cargo run --release -p radar-sim --example structure_spread -- [models] [drives]`
//!
//! `models`: comma-separated world models (default `v2,v3`); `drives`: comma-separated
//! `tiny:<seed>` (the tiny traversal's gt route, 300 s), `loop:<seed>` (the default
//! procedural loop, 300 s) or `full:<seed>` (the full_seq_1 gt route, 22 scans spread over
//! the whole 9 km), default `tiny:1,loop:1,full:1`. Each sample is 22 scans without traffic
//! (as `sim_realism`'s tiny-route sample). `SIM_SET=path=value,...` overrides config fields (`;`-separated when a value has commas); `SIM_PNG=<path>` also writes a side-by-side
//! Cartesian PNG (real, then two scans of each sample, 0.4 m/px, +-163 m; `SIM_PNG_SCANS=3,12`
//! picks them, `SIM_PNG_RES=0.2` the metres per pixel); `SIM_RUNS=1` the shape and bearing of bright
//! returns per band (`SIM_RUNS=60`: of bins >= 60), `SIM_PROFILE=1` their range profile along
//! and across the street; `SIM_PSF=1` prints the width of bright peaks along azimuth and range,
//! `SIM_HIST=1` the bins per scan by byte decile and band, `SIM_PER_SCAN=1` the medium-power
//! bins beyond 100 m of each scan, `SIM_VERBOSE=1` the full byte and structure tables.

use radar_io::PolarScan;
use radar_sim::realism::{
    range_tail_excess, ScanStatistics, StructureStatistics, STRUCTURE_BANDS_M, STRUCTURE_THRESHOLDS,
};
use radar_sim::{RouteSource, SimConfig, Simulator, WorldModel};
use std::path::PathBuf;

fn model(name: &str) -> WorldModel {
    match name {
        "v1" => WorldModel::V1,
        "v2" => WorldModel::V2,
        _ => WorldModel::V3,
    }
}

fn sample(oxford: &std::path::Path, m: WorldModel, drive: &str) -> Vec<PolarScan> {
    let (kind, seed) = drive.split_once(':').unwrap_or((drive, "1"));
    let seed: u64 = seed.parse().unwrap_or(1);
    let mut config = SimConfig::quick(320.0, seed, 0.0);
    config.world.world_model = m;
    match kind {
        "tiny" => {
            config.route.source =
                RouteSource::GroundTruth(oxford.join("tiny/gt/radar_odometry.csv"))
        }
        "full" => {
            config.route.source =
                RouteSource::GroundTruth(oxford.join("full_seq_1/gt/radar_odometry.csv"));
            config.duration_s = None;
        }
        _ => {}
    }
    let config = patched(config);
    let sim = Simulator::new(config).unwrap();
    let picks: Vec<usize> = if kind == "full" {
        let step = (sim.len() - 80) / 22;
        (80..sim.len()).step_by(step).take(22).collect()
    } else {
        (80..sim.len()).step_by(55).take(22).collect()
    };
    sim.scans_parallel_at(&picks)
        .into_iter()
        .map(|s| s.scan)
        .collect()
}

/// `config` with the `SIM_SET=path.to.field=json,...` overrides applied (e.g.
/// `world.skyline_fraction=0.1,artefacts.ghost_loss_db=10`).
fn patched(config: SimConfig) -> SimConfig {
    let Ok(set) = std::env::var("SIM_SET") else {
        return config;
    };
    let mut v = serde_json::to_value(&config).unwrap();
    let sep = if set.contains(';') { ';' } else { ',' };
    for item in set.split(sep).filter(|x| !x.is_empty()) {
        let (path, value) = item.split_once('=').expect("path=value");
        let mut node = &mut v;
        for key in path.split('.') {
            node = node
                .get_mut(key)
                .unwrap_or_else(|| panic!("no field {path}"));
        }
        *node = serde_json::from_str(value).unwrap_or_else(|_| value.into());
    }
    serde_json::from_value(v).unwrap()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let models = args.get(1).cloned().unwrap_or_else(|| "v2,v3".into());
    let drives = args
        .get(2)
        .cloned()
        .unwrap_or_else(|| "tiny:1,loop:1,full:1".into());
    let oxford = radar_io::test_data::oxford_root().ok_or("no Oxford data")?;
    let tiny = oxford.join("tiny/radar");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&tiny)?
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    files.sort();
    let real: Vec<PolarScan> = files
        .iter()
        .map(|p| PolarScan::read_png(p).unwrap())
        .collect();
    let rs = StructureStatistics::compute(&real);
    let rb = ScanStatistics::compute(&real);
    let cell = |s: &StructureStatistics, t: usize, b: usize| {
        format!(
            "{:>6.0} {:>4.1}%",
            s.strong_bins[t][b],
            100.0 * s.azimuth_share[t][b]
        )
    };
    let mut header = format!("{:<14}", "");
    for thr in STRUCTURE_THRESHOLDS {
        for (lo, hi) in STRUCTURE_BANDS_M {
            header.push_str(&format!(" {:>12}", format!(">={thr} {lo:.0}-{hi:.0}")));
        }
    }
    println!("{header}  worst(%) bytes(%)  cells outside +-30 % (of 16)");
    let mut line = format!("{:<14}", "real");
    for t in 0..2 {
        for b in 0..4 {
            line.push_str(&format!(" {:>12}", cell(&rs, t, b)));
        }
    }
    println!("{line}");
    if std::env::var("SIM_PSF").is_ok() {
        println!("{}", spread_line("real", &real));
    }
    if std::env::var("SIM_HIST").is_ok() {
        println!("{}", histogram_line("real", &real));
    }
    if std::env::var("SIM_RUNS").is_ok() {
        println!("{}", runs_line("real", &real));
    }
    if std::env::var("SIM_PROFILE").is_ok() {
        println!("{}", profile_line("real", &real));
    }
    let mut png_scans: Vec<PolarScan> = vec![real[0].clone()];
    for m in models.split(',') {
        for drive in drives.split(',') {
            let started = std::time::Instant::now();
            let s = sample(&oxford, model(m), drive);
            let secs = started.elapsed().as_secs_f64();
            let ss = StructureStatistics::compute(&s);
            let sb = ScanStatistics::compute(&s);
            let mut line = format!("{:<14}", format!("{m} {drive}"));
            let mut worst = 0f64;
            let mut outside = 0;
            for t in 0..2 {
                for b in 0..4 {
                    line.push_str(&format!(" {:>12}", cell(&ss, t, b)));
                    for (r, x) in [
                        (rs.strong_bins[t][b], ss.strong_bins[t][b]),
                        (rs.azimuth_share[t][b], ss.azimuth_share[t][b]),
                    ] {
                        let rel = (x - r) / r;
                        if rel.abs() > 0.3 {
                            outside += 1;
                        }
                        if rel.abs() > worst.abs() {
                            worst = rel;
                        }
                    }
                }
            }
            let mut wb = 0f64;
            let named_r = rb.named();
            for ((name, r), (_, x)) in named_r.iter().zip(sb.named()) {
                if name == "max" || name.starts_with("bright") || r.abs() < 1e-9 {
                    continue;
                }
                let rel = (x - r) / r;
                if rel.abs() > wb.abs() {
                    wb = rel;
                }
            }
            line.push_str(&format!(
                "  {:>+6.0} {:>+6.0}  out30={outside:>2}  ({secs:.1} s)",
                100.0 * worst,
                100.0 * wb
            ));
            println!("{line}");
            if std::env::var("SIM_PSF").is_ok() {
                println!("{}", spread_line(&format!("{m} {drive}"), &s));
            }
            if std::env::var("SIM_HIST").is_ok() {
                println!("{}", histogram_line(&format!("{m} {drive}"), &s));
            }
            if std::env::var("SIM_RUNS").is_ok() {
                println!("{}", runs_line(&format!("{m} {drive}"), &s));
            }
            if std::env::var("SIM_PROFILE").is_ok() {
                println!("{}", profile_line(&format!("{m} {drive}"), &s));
            }
            if std::env::var("SIM_VERBOSE").is_ok() {
                println!("{}", radar_sim::realism::comparison_table(&rb, &sb));
                println!("{}", radar_sim::realism::structure_table(&rs, &ss));
            }
            if std::env::var("SIM_PER_SCAN").is_ok() {
                // bins at >= 60 beyond 100 m, per scan (which scans make the band's mean)
                let per: Vec<String> = s
                    .iter()
                    .map(|x| {
                        let one = StructureStatistics::compute(std::slice::from_ref(x));
                        format!("{:.0}", one.strong_bins[0][3])
                    })
                    .collect();
                println!("  >=60 100-163 m per scan: {}", per.join(" "));
            }
            let picks: Vec<usize> = std::env::var("SIM_PNG_SCANS")
                .ok()
                .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect())
                .unwrap_or_else(|| vec![3, 12]);
            for k in picks {
                png_scans.push(s[k].clone());
            }
        }
    }
    if let Ok(p) = std::env::var("SIM_PNG") {
        let refs: Vec<&PolarScan> = png_scans.iter().collect();
        let res: f64 = std::env::var("SIM_PNG_RES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.4);
        radar_sim::realism::side_by_side_png(&refs, res, 817, 2.0, std::path::Path::new(&p))?;
        println!("wrote {p}");
    }
    Ok(())
}

/// Range bands of [`spread_line`], metres.
const SPREAD_BANDS_M: [(f64, f64); 3] = [(10.0, 50.0), (50.0, 100.0), (100.0, 160.0)];

/// The spread of bright peaks (`SIM_PSF=1`): per range band, the number of peaks per scan
/// (local maxima of 100-130 bytes over 5 rows x 31 bins) and their mean extent through the
/// peak at -3 dB (peak - 6 bytes) and -10 dB (peak - 20 bytes), along azimuth (rows) and
/// range (bins): the beam and range response the scans show, speckle included; and the
/// range tail, the mean byte excess 16-40 bins beyond the peak over as far before it.
fn spread_line(name: &str, scans: &[PolarScan]) -> String {
    let nb = SPREAD_BANDS_M.len();
    let mut n = vec![0f64; nb];
    let mut sum = vec![[0f64; 8]; nb];
    for s in scans {
        let (rows, bins) = (s.rows(), s.bins);
        let at = |i: isize, k: usize| s.power[(i.rem_euclid(rows as isize) as usize) * bins + k];
        for i in 0..rows as isize {
            for k in 15..bins - 15 {
                let r = (k as f64 + 0.5) * s.range_resolution;
                let Some(b) = SPREAD_BANDS_M
                    .iter()
                    .position(|&(lo, hi)| r >= lo && r < hi)
                else {
                    continue;
                };
                let p = at(i, k);
                if !(100..=130).contains(&p) {
                    continue;
                }
                let is_max = (-2..=2isize).all(|di| {
                    (k - 15..=k + 15).all(|kk| {
                        let q = at(i + di, kk);
                        q < p || (q == p && (di, kk as isize) >= (0, k as isize))
                    })
                });
                if !is_max {
                    continue;
                }
                n[b] += 1.0;
                for (c, drop) in [6u8, 20].iter().enumerate() {
                    let lvl = p - drop;
                    let mut w = 1;
                    for dir in [-1isize, 1] {
                        let mut d = 1;
                        while d < 40 && at(i + dir * d, k) >= lvl {
                            d += 1;
                        }
                        w += d - 1;
                    }
                    sum[b][c] += w as f64;
                    let mut kk = k;
                    while kk > 0 && k - kk < 200 && at(i, kk - 1) >= lvl {
                        kk -= 1;
                    }
                    let near = k - kk;
                    let mut kk = k;
                    while kk + 1 < bins && kk - k < 200 && at(i, kk + 1) >= lvl {
                        kk += 1;
                    }
                    let far = kk - k;
                    sum[b][2 + c] += (1 + near + far) as f64;
                    sum[b][4 + c] += near as f64;
                    sum[b][6 + c] += far as f64;
                }
            }
        }
    }
    let mut line = format!(
        "{name:<14} peaks/scan, rows -3/-10 dB, bins -3/-10 dB (-10 dB before/after the peak), tail:"
    );
    for b in 0..nb {
        let c = n[b].max(1.0);
        line.push_str(&format!(
            "  {:.0}-{:.0} m: {:.0}, {:.1}/{:.1}, {:.1}/{:.1} ({:.1}/{:.1}), {:+.1}",
            SPREAD_BANDS_M[b].0,
            SPREAD_BANDS_M[b].1,
            n[b] / scans.len() as f64,
            sum[b][0] / c,
            sum[b][1] / c,
            sum[b][2] / c,
            sum[b][3] / c,
            sum[b][5] / c,
            sum[b][7] / c,
            range_tail_excess(scans, SPREAD_BANDS_M[b].0, SPREAD_BANDS_M[b].1).unwrap_or(f64::NAN)
        ));
    }
    line
}

/// Bins per scan by byte decile (30-39, ..., 100+) per structure band (`SIM_HIST=1`): how
/// the power of what is seen is distributed, beyond the two thresholds.
fn histogram_line(name: &str, scans: &[PolarScan]) -> String {
    let mut h = vec![[0f64; 8]; STRUCTURE_BANDS_M.len()];
    for s in scans {
        for i in 0..s.rows() {
            for (k, &v) in s.row(i).iter().enumerate() {
                let r = (k as f64 + 0.5) * s.range_resolution;
                let Some(b) = STRUCTURE_BANDS_M
                    .iter()
                    .position(|&(lo, hi)| r >= lo && r < hi)
                else {
                    continue;
                };
                if v >= 30 {
                    h[b][((v as usize - 30) / 10).min(7)] += 1.0;
                }
            }
        }
    }
    let mut line = format!("{name:<14} bins/scan at 30-39 ... 90-99, 100+:");
    for (b, (lo, hi)) in STRUCTURE_BANDS_M.iter().enumerate() {
        line.push_str(&format!("\n    {lo:.0}-{hi:.0} m:"));
        for x in h[b] {
            line.push_str(&format!(" {:>6.0}", x / scans.len() as f64));
        }
    }
    line
}

/// The shape of bright (>= 90) returns per structure band (`SIM_RUNS=1`): the share of bright
/// bins in range runs of 1-4, 5-9, 10-19, 20-39 and 40+ bins, the range runs per azimuth
/// that has one, and the share of bright bins per 45 deg sector of azimuth (0 = ahead,
/// clockwise): whether far bright returns lie down the street or across it.
fn runs_line(name: &str, scans: &[PolarScan]) -> String {
    let threshold: u8 = std::env::var("SIM_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&t| t > 1)
        .unwrap_or(90);
    let nb = STRUCTURE_BANDS_M.len();
    let mut len_hist = vec![[0f64; 5]; nb];
    let mut runs = vec![0f64; nb];
    let mut lit_rows = vec![0f64; nb];
    let mut sectors = vec![[0f64; 8]; nb];
    for s in scans {
        let rows = s.rows();
        for i in 0..rows {
            let row = s.row(i);
            let sector = ((s.encoders[i] as f64 / 5600.0 * 8.0 + 0.5).floor() as usize) % 8;
            let mut lit = vec![false; nb];
            let mut run = 0usize;
            let mut run_band = 0usize;
            for k in 0..=row.len() {
                let b = (k < row.len())
                    .then(|| {
                        let r = (k as f64 + 0.5) * s.range_resolution;
                        STRUCTURE_BANDS_M
                            .iter()
                            .position(|&(lo, hi)| r >= lo && r < hi)
                    })
                    .flatten();
                let bright = b.is_some() && row[k] >= threshold;
                if bright {
                    let b = b.unwrap();
                    if run == 0 {
                        run_band = b;
                    }
                    run += 1;
                    lit[b] = true;
                    sectors[b][sector] += 1.0;
                } else if run > 0 {
                    let c = match run {
                        1..=4 => 0,
                        5..=9 => 1,
                        10..=19 => 2,
                        20..=39 => 3,
                        _ => 4,
                    };
                    len_hist[run_band][c] += run as f64;
                    runs[run_band] += 1.0;
                    run = 0;
                }
            }
            for b in 0..nb {
                if lit[b] {
                    lit_rows[b] += 1.0;
                }
            }
        }
    }
    let mut line = format!("{name:<14} bright runs (>= {threshold}): % of bins in runs 1-4/5-9/10-19/20-39/40+ bins, runs per lit row, % per 45-deg sector (ahead, cw):");
    for b in 0..nb {
        let tot: f64 = len_hist[b].iter().sum::<f64>().max(1.0);
        let st: f64 = sectors[b].iter().sum::<f64>().max(1.0);
        line.push_str(&format!(
            "\n    {:.0}-{:.0} m: {} | {:.2} | {}",
            STRUCTURE_BANDS_M[b].0,
            STRUCTURE_BANDS_M[b].1,
            len_hist[b]
                .iter()
                .map(|x| format!("{:>3.0}", 100.0 * x / tot))
                .collect::<Vec<_>>()
                .join(" "),
            runs[b] / lit_rows[b].max(1.0),
            sectors[b]
                .iter()
                .map(|x| format!("{:>3.0}", 100.0 * x / st))
                .collect::<Vec<_>>()
                .join(" "),
        ));
    }
    line
}

/// Range profile of strong returns along and across the street (`SIM_PROFILE=1`): bins per
/// scan at >= 60 and >= 90 per 12.5 m of range, within 22.5 deg of the scan's forward or
/// backward axis (along) and the rest (across).
fn profile_line(name: &str, scans: &[PolarScan]) -> String {
    const STEP: f64 = 12.5;
    const N: usize = 13;
    let mut c = [[[0f64; N]; 2]; 2];
    for s in scans {
        for i in 0..s.rows() {
            let sector = ((s.encoders[i] as f64 / 5600.0 * 8.0 + 0.5).floor() as usize) % 8;
            let a = usize::from(sector != 0 && sector != 4);
            for (k, &v) in s.row(i).iter().enumerate() {
                let r = (k as f64 + 0.5) * s.range_resolution;
                let b = (r / STEP) as usize;
                if b >= N {
                    break;
                }
                if v >= 60 {
                    c[a][0][b] += 1.0;
                }
                if v >= 90 {
                    c[a][1][b] += 1.0;
                }
            }
        }
    }
    let n = scans.len() as f64;
    let mut line =
        format!("{name:<14} range profile, bins per scan per 12.5 m (0-12.5, 12.5-25, ...):");
    for (a, side) in ["along", "across"].iter().enumerate() {
        for (t, thr) in [60, 90].iter().enumerate() {
            line.push_str(&format!("\n    {side:>6} >={thr}:"));
            for v in &c[a][t] {
                line.push_str(&format!(" {:>5.0}", v / n));
            }
        }
    }
    line
}
