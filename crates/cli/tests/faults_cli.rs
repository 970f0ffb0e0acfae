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
//! place, so it must be flagged), and a sensor restart: from the fault on every timestamp
//! is an hour earlier (the sensor's clock reset), in listing order, so time jumps back once
//! and then increases again; the step across it must be flagged (`clock_jump`), never a
//! negative time step in the motion model.
//!
//! Beside the table: a long stop in traffic (25 s standing at a junction among 15 moving
//! vehicles: no creep while standing, tracking as good after as before), and a kidnap onto a
//! place seen before (re-localised through a verified loop closure, see
//! [`a_kidnap_onto_a_place_seen_before_is_relocalised_through_loop_closure`]).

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

/// A sensor restart at scan `k`: the clock of every scan from `k` on is `back_us` earlier
/// (PNG names, row timestamps, listing and gt rewritten); the listing keeps the recording
/// order, so its timestamps jump back once.
fn restart_clock(dir: &Path, k: usize, back_us: i64) {
    let scans = scan_paths(dir);
    let first_restarted: i64 = scans[k]
        .file_stem()
        .unwrap()
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let mut order = Vec::new();
    for (i, p) in scans.iter().enumerate() {
        let mut s = PolarScan::read_png(p).unwrap();
        if i >= k {
            s.timestamps.iter_mut().for_each(|t| *t -= back_us);
            std::fs::remove_file(p).unwrap();
            s.write_png(
                dir.join("radar")
                    .join(format!("{}.png", s.first_timestamp())),
            )
            .unwrap();
        }
        order.push(s.first_timestamp());
    }
    radar_io::dataset::write_radar_timestamps(&dir.join("radar.timestamps"), &order).unwrap();
    let gt_path = dir.join("gt/radar_odometry.csv");
    let mut gt = radar_io::gt::read_odometry_csv(&gt_path).unwrap();
    for g in &mut gt {
        if g.source_radar_timestamp >= first_restarted {
            g.source_radar_timestamp -= back_us;
            g.source_timestamp -= back_us;
        }
        if g.destination_radar_timestamp >= first_restarted {
            g.destination_radar_timestamp -= back_us;
            g.destination_timestamp -= back_us;
        }
    }
    radar_io::gt::write_odometry_csv(&gt_path, &gt, false).unwrap();
}

/// The clock of the sensor restart fault goes back by an hour.
const RESTART_BACK_US: i64 = 3_600_000_000;

/// The outcome of one run.
struct Outcome {
    ok: bool,
    stderr: String,
    summary: serde_json::Value,
    odometry: Vec<RelativePose>,
    /// The optimised trajectory (`poses.csv`) as consecutive relative poses.
    poses: Vec<RelativePose>,
    health: Vec<(String, String)>,
    /// Accepted loop closures: query and match radar timestamps, `T_match_query`.
    loop_closures: Vec<(i64, i64, Pose2)>,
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
    let loops = std::fs::read_to_string(out.join("loop_closures.csv")).unwrap_or_default();
    let loop_closures = loops
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let f = |i: usize| c[i].parse::<f64>().unwrap();
            (c[12] == "accepted").then(|| {
                let pose = radar_io::pose_from_xyyaw(f(6), f(7), f(8));
                (c[0].parse().unwrap(), c[1].parse().unwrap(), pose)
            })
        })
        .collect();
    Outcome {
        ok: o.status.success(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        summary,
        odometry,
        poses: radar_io::gt::read_odometry_csv(out.join("poses.csv")).unwrap_or_default(),
        health,
        loop_closures,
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

/// Median per-frame translation error of the odometry rows whose earlier scan comes at or
/// after `from_ts` (and before `until_ts`), against `gt` (composed over missing scans).
fn median_error_between(
    gt: &[RelativePose],
    est: &[RelativePose],
    from_ts: i64,
    until_ts: i64,
) -> f64 {
    let later: Vec<RelativePose> = est
        .iter()
        .filter(|r| (from_ts..until_ts).contains(&r.destination_radar_timestamp))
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
    metric_of(s, "odometry_metrics", what)
}

/// `what` (`drift` or `ate`) of `section` (`odometry_metrics`, `optimised_metrics`).
fn metric_of(s: &serde_json::Value, section: &str, what: &str) -> f64 {
    let r = &s[section]["report"];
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
        ("sensor restart (clock -1 h)", |d, _, k| {
            restart_clock(d, k, RESTART_BACK_US)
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
    let clean_after =
        median_error_between(&gt_clean, &base.odometry, fault_ts + 2_500_000, i64::MAX);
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
        // after a restart the later scans are an hour earlier
        let after = if name.starts_with("sensor restart") {
            let from = fault_ts - RESTART_BACK_US + 2_500_000;
            median_error_between(&gt, &o.odometry, from, fault_ts - RESTART_BACK_US / 2)
        } else {
            median_error_between(&gt, &o.odometry, fault_ts + 2_500_000, i64::MAX)
        };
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
        if name.starts_with("sensor restart") {
            // the step across the restart is flagged as such and nothing is skipped
            let jumps = o.health.iter().filter(|(_, r)| r == "clock_jump").count();
            if jumps != 1 || skipped != 0 {
                fail(format!("{jumps} clock_jump frames, {skipped} skipped"));
            }
        }
        if name.starts_with("kidnap") && !o.loop_closures.is_empty() {
            // the drive never comes back: any closure is a false one
            fail(format!(
                "{} loop closures on a drive without revisits",
                o.loop_closures.len()
            ));
        }
        // the whole drive stays close to the clean one (the rotations' gt included)
        if !name.starts_with("kidnap") && (drift.is_nan() || drift > clean_drift + 3.0) {
            fail(format!("drift {drift:.2} % (clean {clean_drift:.2} %)"));
        }
    }
    assert!(problems.is_empty(), "{problems:#?}");
}

/// The absolute trajectory `T_0_k` of chained relative poses, by first-row timestamp (the
/// first scan at the identity).
fn chained(relative: &[RelativePose]) -> std::collections::HashMap<i64, Pose2> {
    let mut out = std::collections::HashMap::new();
    let mut pose = Pose2::identity();
    if let Some(r) = relative.first() {
        out.insert(r.destination_radar_timestamp, pose);
    }
    for r in relative {
        pose *= r.pose;
        out.insert(r.source_radar_timestamp, pose);
    }
    out
}

/// ATE (rms after alignment, metres) of `relative` chained, against the dataset's gt
/// trajectory (chained over missing scans), on the scans both have.
fn ate_against_gt(dir: &Path, relative: &[RelativePose]) -> f64 {
    let gt = radar_io::dataset::Dataset::open(dir)
        .unwrap()
        .gt_trajectory();
    let est = chained(relative);
    let (g, e): (Vec<Pose2>, Vec<Pose2>) = gt
        .iter()
        .filter_map(|p| est.get(&p.radar_timestamp).map(|e| (p.pose, *e)))
        .unzip();
    radar_eval::ate(&g, &e).unwrap().translation_m.rmse
}

/// Every accepted closure agrees with the gt within 1 m / 3 deg (a false one is off by metres
/// or tens of degrees); returns the messages of those that do not.
fn false_closures(dir: &Path, closures: &[(i64, i64, Pose2)]) -> Vec<String> {
    let gt: std::collections::HashMap<i64, Pose2> = radar_io::dataset::Dataset::open(dir)
        .unwrap()
        .gt_trajectory()
        .iter()
        .map(|p| (p.radar_timestamp, p.pose))
        .collect();
    closures
        .iter()
        .filter_map(|(q, m, pose)| {
            let truth = gt[m].inverse() * gt[q];
            let e = truth.inverse() * pose;
            let (t, r) = (
                e.translation.vector.norm(),
                e.rotation.angle().abs().to_degrees(),
            );
            (t > 1.0 || r > 3.0).then(|| format!("closure {q} -> {m} off by {t:.2} m / {r:.1} deg"))
        })
        .collect()
}

/// A long stop in traffic: the car stands 25 s at a junction (100 scans) among 15 moving
/// vehicles, between 19 s of driving before and 16 s after. Standing, the odometry must not
/// creep (moving vehicles pull a matcher along); the run accounts for every scan; the
/// frame error after the stop is as small as before it. About 15 s.
#[test]
fn a_long_stop_in_traffic_neither_creeps_nor_loses_track() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("stop");
    let mut config = radar_sim::SimConfig::quick(60.0, 9, 15.0);
    config.route.stop_probability = 1.0;
    config.route.stop_duration_s = [25.0, 25.0];
    radar_sim::simulate(&config, &dir).unwrap();
    let out = tmp.path().join("out");
    let o = run(&dir, &out);
    assert!(o.ok, "run failed: {}", o.stderr);
    for f in OUTPUTS {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let s = &o.summary;
    let processed = s["scans_processed"].as_u64().unwrap() as usize;
    assert_eq!(processed, s["scans_in_dataset"].as_u64().unwrap() as usize);
    assert_eq!(o.odometry.len() + 1, processed);
    let gt = radar_io::gt::read_odometry_csv(dir.join("gt/radar_odometry.csv")).unwrap();
    let standing: std::collections::HashSet<i64> = gt
        .iter()
        .filter(|g| g.pose.translation.vector.norm() < 1e-3 && g.pose.rotation.angle().abs() < 1e-5)
        .map(|g| g.source_radar_timestamp)
        .collect();
    // the longest standing stretch is the stop
    let mut stretch: Vec<&RelativePose> = Vec::new();
    let mut best: Vec<&RelativePose> = Vec::new();
    for r in &o.odometry {
        if standing.contains(&r.source_radar_timestamp) {
            stretch.push(r);
        } else {
            if stretch.len() > best.len() {
                best = std::mem::take(&mut stretch);
            }
            stretch.clear();
        }
    }
    assert!(best.len() >= 90, "the stop is {} scans", best.len());
    let mut creep = Pose2::identity();
    for r in &best {
        creep *= r.pose;
    }
    let (creep_m, creep_deg) = (
        creep.translation.vector.norm(),
        creep.rotation.angle().abs().to_degrees(),
    );
    let (start, end) = (
        best[0].destination_radar_timestamp,
        best[best.len() - 1].source_radar_timestamp,
    );
    let before = median_error_between(&gt, &o.odometry, i64::MIN, start);
    let after = median_error_between(&gt, &o.odometry, end, i64::MAX);
    let flagged = o.health.iter().filter(|(v, _)| v != "ok").count();
    let (drift, ate) = (metric(s, "drift"), metric(s, "ate"));
    println!(
        "long stop in traffic: {} scans standing, creep {creep_m:.3} m / {creep_deg:.2} deg, \
         {flagged} frames flagged, drift {drift:.2} %, ATE {ate:.3} m, median error before \
         {before:.3} m, after {after:.3} m",
        best.len()
    );
    assert!(
        creep_m < 0.5 && creep_deg < 1.0,
        "crept {creep_m:.3} m / {creep_deg:.2} deg"
    );
    assert!(
        after <= 2.0 * before + 0.05,
        "frame error {before:.3} m before, {after:.3} m after"
    );
    assert!(drift < 4.0, "drift {drift:.2} %");
    assert!(flagged <= 12, "{flagged} frames flagged");
}

/// Two laps of a small block (the loop of `run_slam_loop`), cut so that the platform is
/// teleported from mid-lap 1 (scan 150) onto lap 2 at scan 360 (93 m / 132 deg away), which
/// then re-drives the street lap 1 drove at scans 11-34, 88 s earlier: the kidnap must be
/// flagged, its odometry step must say it is unknown (a huge covariance), and a verified
/// loop closure must pull the trajectory back; no accepted closure may be false. Drive 130 s
/// simulated, 310 scans run; about 30-60 s.
#[test]
fn a_kidnap_onto_a_place_seen_before_is_relocalised_through_loop_closure() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("laps");
    let mut config = radar_sim::SimConfig::quick(130.0, 1, 4.0);
    config.route.block_size_m = [40.0, 50.0];
    config.sensor.bins = 1600;
    // on the default world model (v3): with the earlier appearance bar (cosine 0.97) place
    // recognition proposed no candidate over the whole run (same place 0.92-0.955 on v3),
    // so nothing relocalised it (ATE 263 m); at 0.95 it finds 7 closures after the kidnap
    // (errors against the truth at most 0.07 m with sweep-compensated registration)
    radar_sim::simulate(&config, &dir).unwrap();
    let (a, b) = (150, 360);
    remove_scans(&dir, a + 1..b);
    let gt_traj = radar_io::dataset::Dataset::open(&dir)
        .unwrap()
        .gt_trajectory();
    let jump = gt_traj[a].pose.inverse() * gt_traj[a + 1].pose;
    let out = tmp.path().join("out");
    let o = run(&dir, &out);
    assert!(o.ok, "run failed: {}", o.stderr);
    for f in OUTPUTS {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    // the step across the kidnap: flagged, and its covariance admits the jump
    let step = &o.odometry[a];
    assert_eq!(step.source_radar_timestamp, gt_traj[a + 1].radar_timestamp);
    let (verdict, reason) = &o.health[a];
    let sigma_m = step.covariance.unwrap()[(0, 0)].sqrt();
    let odometry_ate = ate_against_gt(&dir, &o.odometry);
    let optimised_ate = ate_against_gt(&dir, &o.poses);
    println!(
        "kidnap onto a seen place: jump {:.1} m / {:.0} deg, step {verdict} ({reason}) sigma \
         {sigma_m:.1} m, {} closures, ATE odometry {odometry_ate:.2} m -> optimised \
         {optimised_ate:.2} m",
        jump.translation.vector.norm(),
        jump.rotation.angle().to_degrees(),
        o.loop_closures.len()
    );
    assert_eq!(verdict, "failed", "the kidnap step is {verdict} ({reason})");
    assert!(
        sigma_m >= jump.translation.vector.norm() / 3.0,
        "sigma {sigma_m:.1} m"
    );
    let wrong = false_closures(&dir, &o.loop_closures);
    assert!(wrong.is_empty(), "{wrong:#?}");
    let after_kidnap = o
        .loop_closures
        .iter()
        .filter(|(q, _, _)| *q > gt_traj[a].radar_timestamp)
        .count();
    assert!(after_kidnap > 0, "no loop closure after the kidnap");
    assert!(
        optimised_ate < 2.0 && optimised_ate < 0.25 * odometry_ate,
        "ATE {odometry_ate:.2} -> {optimised_ate:.2} m"
    );
}
