//! The fault-injection suite of issue 15: a short simulated drive (20 s, about 80 scans)
//! altered the way sensors and recorders fail, each run through `radar-slam run`. Every
//! fault must leave a run that finishes, writes every output, accounts for every scan
//! (processed, or skipped with a reason in `summary.json`) and tracks again after the fault
//! as well as on the clean drive.
//!
//! `cargo test -p radar-slam-cli --test faults_cli -- --nocapture` prints the table: frames
//! affected (estimates not `ok` plus scans skipped), KITTI drift and ATE of the odometry
//! against the clean drive's, and the per-frame error after the fault.
//!
//! Faults: blank scan, saturated scan, frozen sensor (5 scans), a gap of 1 and of 10 missing
//! scans, a duplicated scan file, a corrupt (truncated) PNG, an abrupt 180 degree pivot, and a kidnap (26 scans,
//! about 50 m, cut out and the rest turned by 90 degrees; the drive does not revisit the
//! place, so it must be flagged). Not yet here: timestamps jumping back (a folder is sorted
//! by file name, and `PolarScan::write_png` refuses rows going back) and a long stop in
//! traffic.

use std::path::{Path, PathBuf};
use std::process::Command;

use radar_io::{PolarScan, Pose2, RelativePose};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_radar-slam"))
}

/// The clean drive's scans (sorted) and gt.
struct Clean {
    dir: PathBuf,
    scans: Vec<PathBuf>,
}

fn scan_paths(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("radar"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    v.sort();
    v
}

fn copy_dataset(from: &Path, to: &Path) {
    std::fs::create_dir_all(to.join("radar")).unwrap();
    std::fs::create_dir_all(to.join("gt")).unwrap();
    for p in scan_paths(from) {
        std::fs::copy(&p, to.join("radar").join(p.file_name().unwrap())).unwrap();
    }
    std::fs::copy(from.join("radar.timestamps"), to.join("radar.timestamps")).unwrap();
    std::fs::copy(
        from.join("gt/radar_odometry.csv"),
        to.join("gt/radar_odometry.csv"),
    )
    .unwrap();
}

fn edit_scan(path: &Path, f: impl FnOnce(&mut PolarScan)) {
    let mut s = PolarScan::read_png(path).unwrap();
    f(&mut s);
    s.write_png(path).unwrap();
}

/// Row i shows what row i + rows showed: the sensor yawed by `rows` azimuth steps.
fn turn(scan: &mut PolarScan, rows: usize) {
    let (n, b) = (scan.rows(), scan.bins);
    let old = scan.power.clone();
    for i in 0..n {
        let src = (i + rows) % n;
        scan.power[i * b..(i + 1) * b].copy_from_slice(&old[src * b..(src + 1) * b]);
    }
}

/// Turns every scan from index `k` on by `rows` azimuth steps and rewrites the gt to match
/// (`T_{k-1,k} R(psi)` for the pivot, `R(-psi) T R(psi)` after it).
fn pivot_from(dir: &Path, k: usize, rows: usize) {
    let scans = scan_paths(dir);
    let mut n = 400;
    for p in &scans[k..] {
        edit_scan(p, |s| {
            n = s.rows();
            turn(s, rows)
        });
    }
    let psi = rows as f64 * std::f64::consts::TAU / n as f64;
    let r = Pose2::new(nalgebra::Vector2::zeros(), psi);
    let first_turned = radar_io::dataset::Dataset::open(dir).unwrap().scans()[k].radar_timestamp;
    let gt_path = dir.join("gt/radar_odometry.csv");
    let mut gt = radar_io::gt::read_odometry_csv(&gt_path).unwrap();
    for g in &mut gt {
        if g.source_radar_timestamp == first_turned {
            g.pose *= r;
        } else if g.destination_radar_timestamp >= first_turned {
            g.pose = r.inverse() * g.pose * r;
        }
    }
    radar_io::gt::write_odometry_csv(&gt_path, &gt, false).unwrap();
}

/// Removes scans `range` (PNG and listing line).
fn remove_scans(dir: &Path, range: std::ops::Range<usize>) {
    let scans = scan_paths(dir);
    let mut gone = Vec::new();
    for p in &scans[range] {
        gone.push(p.file_stem().unwrap().to_str().unwrap().to_string());
        std::fs::remove_file(p).unwrap();
    }
    let listing = std::fs::read_to_string(dir.join("radar.timestamps")).unwrap();
    let kept: String = listing
        .lines()
        .filter(|l| !gone.iter().any(|g| l.starts_with(g.as_str())))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(dir.join("radar.timestamps"), kept).unwrap();
}

/// The outcome of one run.
struct Outcome {
    ok: bool,
    stderr: String,
    summary: serde_json::Value,
    odometry: Vec<RelativePose>,
    health: Vec<(String, String)>,
}

fn run(dataset: &Path, out: &Path) -> Outcome {
    let o = bin()
        .args([
            "run",
            dataset.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    let odometry = radar_io::gt::read_odometry_csv(out.join("odometry.csv")).unwrap_or_default();
    let text = std::fs::read_to_string(out.join("odometry.csv")).unwrap_or_default();
    let health = text
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[c.len() - 2].to_string(), c[c.len() - 1].to_string())
        })
        .collect();
    Outcome {
        ok: o.status.success(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        summary,
        odometry,
        health,
    }
}

const OUTPUTS: &[&str] = &[
    "odometry.csv",
    "poses.csv",
    "poses_kitti.txt",
    "poses_tum.txt",
    "loop_closures.csv",
    "run.mcap",
    "trajectory.png",
    "summary.json",
];

/// Median per-frame translation error of the odometry rows whose source scan comes at or
/// after `from_ts`, against `gt` (composed over missing scans).
fn median_error_after(gt: &[RelativePose], est: &[RelativePose], from_ts: i64) -> f64 {
    let later: Vec<RelativePose> = est
        .iter()
        .filter(|r| r.destination_radar_timestamp >= from_ts)
        .copied()
        .collect();
    let m = radar_eval::match_to_ground_truth(gt, &later);
    let mut e: Vec<f64> = m
        .sequences
        .iter()
        .flat_map(|s| {
            s.gt_relative
                .iter()
                .zip(&s.est_relative)
                .map(|(g, e)| (g.inverse() * e).translation.vector.norm())
        })
        .collect();
    if e.is_empty() {
        return f64::NAN;
    }
    e.sort_by(f64::total_cmp);
    e[e.len() / 2]
}

fn metric(s: &serde_json::Value, what: &str) -> f64 {
    let r = &s["odometry_metrics"]["report"];
    match what {
        "drift" => r["drift"]["pooled"]["translation_pct"].as_f64(),
        _ => r["ate_rmse_m"].as_f64(),
    }
    .unwrap_or(f64::NAN)
}

type Inject = fn(&Path, &Clean, usize);

/// Every fault is survived, accounted for and tracked again. The whole-drive drift bound
/// holds for every fault but the kidnap, whose teleport no odometry can measure: the drive
/// never revisits the place, so what is asked of it is to be flagged (at least one frame not
/// `ok`) and tracked again afterwards (re-localisation through loop closure is not built yet).
/// About 15-30 s; `--nocapture` prints the table.
#[test]
fn every_injected_fault_is_survived_accounted_for_and_recovered_from() {
    let tmp = tempfile::tempdir().unwrap();
    let clean_dir = tmp.path().join("clean");
    radar_sim::quick_dataset(&clean_dir, 20.0, 9, 4.0).unwrap();
    let clean = Clean {
        scans: scan_paths(&clean_dir),
        dir: clean_dir.clone(),
    };
    let n = clean.scans.len();
    let k = n / 3;
    let base = run(&clean.dir, &tmp.path().join("out-clean"));
    assert!(base.ok, "clean run failed: {}", base.stderr);
    let gt_clean =
        radar_io::gt::read_odometry_csv(clean.dir.join("gt/radar_odometry.csv")).unwrap();

    let faults: Vec<(&str, Inject)> = vec![
        ("blank scan", |d, _, k| {
            edit_scan(&scan_paths(d)[k], |s| s.power.fill(0))
        }),
        ("saturated scan", |d, _, k| {
            edit_scan(&scan_paths(d)[k], |s| s.power.fill(255))
        }),
        ("frozen sensor (5 scans)", |d, _, k| {
            let scans = scan_paths(d);
            let frozen = PolarScan::read_png(&scans[k]).unwrap().power;
            for p in &scans[k + 1..k + 6] {
                edit_scan(p, |s| s.power = frozen.clone());
            }
        }),
        ("gap of 1 scan", |d, _, k| remove_scans(d, k..k + 1)),
        ("gap of 10 scans", |d, _, k| remove_scans(d, k..k + 10)),
        ("duplicated scan file", |d, _, k| {
            let p = &scan_paths(d)[k];
            let ts: i64 = p.file_stem().unwrap().to_str().unwrap().parse().unwrap();
            std::fs::copy(p, d.join("radar").join(format!("{}.png", ts + 1))).unwrap();
        }),
        ("corrupt PNG", |d, _, k| {
            let p = &scan_paths(d)[k];
            let bytes = std::fs::read(p).unwrap();
            std::fs::write(p, &bytes[..bytes.len() / 3]).unwrap();
        }),
        ("abrupt pivot 180 deg", |d, _, k| {
            let rows = PolarScan::read_png(&scan_paths(d)[0]).unwrap().rows();
            pivot_from(d, k, rows / 2);
        }),
        ("kidnap 50 m / 90 deg", |d, _, k| {
            let rows = PolarScan::read_png(&scan_paths(d)[0]).unwrap().rows();
            remove_scans(d, k..k + 26);
            pivot_from(d, k, rows / 4);
        }),
    ];

    println!(
        "{:<24} | {:>6} | {:>7} {:>7} | {:>7} {:>7} | {:>9}",
        "fault", "frames", "drift %", "clean", "ATE m", "clean", "after m"
    );
    let (clean_drift, clean_ate) = (metric(&base.summary, "drift"), metric(&base.summary, "ate"));
    let fault_ts = radar_io::dataset::Dataset::open(&clean.dir)
        .unwrap()
        .scans()[k]
        .radar_timestamp;
    let clean_after = median_error_after(&gt_clean, &base.odometry, fault_ts + 2_500_000);
    println!(
        "{:<24} | {:>6} | {:>7.2} {:>7.2} | {:>7.3} {:>7.3} | {:>9.3}",
        "(clean)", 0, clean_drift, clean_drift, clean_ate, clean_ate, clean_after
    );
    let mut problems = Vec::new();
    for (name, inject) in faults {
        let dir = tmp.path().join(name.replace([' ', '/'], "_"));
        copy_dataset(&clean.dir, &dir);
        inject(&dir, &clean, k);
        let out = dir.join("out");
        let o = run(&dir, &out);
        let mut fail = |what: String| problems.push(format!("{name}: {what}"));
        if !o.ok {
            fail(format!("the run failed: {}", o.stderr));
            continue;
        }
        for f in OUTPUTS {
            if !out.join(f).is_file() {
                fail(format!("missing {f}"));
            }
        }
        let s = &o.summary;
        let in_dataset = s["scans_in_dataset"].as_u64().unwrap_or(0) as usize;
        let processed = s["scans_processed"].as_u64().unwrap_or(0) as usize;
        let skipped = s["scans_skipped"].as_array().map_or(0, |a| a.len());
        if processed + skipped != in_dataset {
            fail(format!(
                "{processed} processed + {skipped} skipped != {in_dataset} scans"
            ));
        }
        if o.odometry.len() + 1 != processed {
            fail(format!(
                "{} odometry rows for {processed} scans",
                o.odometry.len()
            ));
        }
        let flagged = o.health.iter().filter(|(v, _)| v != "ok").count();
        let gt = radar_io::gt::read_odometry_csv(dir.join("gt/radar_odometry.csv")).unwrap();
        let after = median_error_after(&gt, &o.odometry, fault_ts + 2_500_000);
        let (drift, ate) = (metric(s, "drift"), metric(s, "ate"));
        println!(
            "{name:<24} | {:>6} | {drift:>7.2} {clean_drift:>7.2} | {ate:>7.3} {clean_ate:>7.3} | {after:>9.3}",
            flagged + skipped
        );
        // tracking after the fault is as good as on the clean drive
        if after.is_nan() || after > 2.0 * clean_after + 0.05 {
            fail(format!(
                "median frame error after the fault {after:.3} m (clean {clean_after:.3} m)"
            ));
        }
        // a fault the data shows is flagged or skipped, never silent; it costs few frames
        if flagged + skipped == 0 && !name.starts_with("gap") {
            fail("nothing flagged or skipped".into());
        }
        if flagged + skipped > 12 {
            fail(format!("{} frames affected", flagged + skipped));
        }
        // the whole drive stays close to the clean one (the rotations' gt included)
        if !name.starts_with("kidnap") && (drift.is_nan() || drift > clean_drift + 3.0) {
            fail(format!("drift {drift:.2} % (clean {clean_drift:.2} %)"));
        }
    }
    assert!(problems.is_empty(), "{problems:#?}");
}
