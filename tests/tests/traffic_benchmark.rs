//! Traffic robustness benchmark (issue 13): simulated drives on two routes (the procedural
//! loop and a real Oxford ground-truth route), each with its own seed, at 0 / 4 / 10 / 20
//! moving vehicles in range (same world and route, only the traffic changes), run through the
//! dense odometry and evaluated against the simulator's ground truth: KITTI drift, deg/100 m,
//! ATE, mean Mahalanobis d^2 and scans/s. KISS-ICP runs on the same drives, side by side,
//! when its Python package is importable from the project's `.venv` (else it says it skipped).
//!
//! Run (a few minutes on 2 cores; it is `#[ignore]`d for that reason):
//!
//! ```text
//! cargo test --release -p radar-tests --test traffic_benchmark -- --ignored --nocapture
//! ```
//!
//! Environment (all optional):
//! - `TRAFFIC_SECONDS`: drive length, seconds (default 150).
//! - `TRAFFIC_LEVELS`: vehicles in range, comma-separated (default `0,4,10,20`).
//! - `TRAFFIC_DRIVES`: `route:seed` pairs, comma-separated; `route` is `loop` or `oxford`
//!   (the `full_seq_1` ground-truth route; skipped when the Oxford data is absent) or a path
//!   to a ground-truth CSV (default `loop:101,oxford:202`).
//! - `TRAFFIC_CONFIGS`: odometry configurations, comma-separated `name=file.toml` (a
//!   `DenseOdometryConfig` document) or `default` (default `default`).
//! - `TRAFFIC_ORACLE=1`: also run the first configuration with the moving returns zeroed
//!   (the simulator's per-bin labels), the upper bound of any moving-return rejection.
//! - `TRAFFIC_KISS=0`: do not run KISS-ICP even when it is installed.
//! - `TRAFFIC_KEEP=<dir>`: where KISS-ICP's dataset folders go (default a temporary folder).
//! - `TRAFFIC_WORLD`: simulator world models, comma-separated (`v1`, `v2`, `v3`; default
//!   the simulator's default, v3), each drive run on each (issue 18: how the world model
//!   changes the traffic sensitivity).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use radar_eval::{evaluate, match_to_ground_truth, EvalOptions, EvaluationReport};
use radar_io::RelativePose;
use radar_odom::{DenseOdometry, DenseOdometryConfig};
use radar_sim::{RouteSource, SimConfig, SimScan, Simulator, TrafficConfig, WorldModel};

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

/// One row of the table.
struct Row {
    drift_pct: f64,
    deg_per_100m: f64,
    ate_m: f64,
    d2: Option<f64>,
    scans_per_s: Option<f64>,
}

impl Row {
    fn of(report: &EvaluationReport, scans_per_s: Option<f64>) -> Self {
        let d = report.drift.pooled;
        Self {
            drift_pct: d.map_or(f64::NAN, |d| d.translation_pct),
            deg_per_100m: d.map_or(f64::NAN, |d| d.rotation_deg_per_100m),
            ate_m: report.ate_rmse_m,
            d2: report.mahalanobis.and_then(|m| m.d2).map(|s| s.mean),
            scans_per_s,
        }
    }

    fn cells(&self) -> String {
        let opt = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |v| format!("{v:.p$}"));
        format!(
            "{:.2} % | {:.2} | {:.1} m | {} | {}",
            self.drift_pct,
            self.deg_per_100m,
            self.ate_m,
            opt(self.d2, 2),
            opt(self.scans_per_s, 0)
        )
    }
}

/// The odometry over `scans`; with `TRAFFIC_TRACE=<metres>` every step farther than that
/// from the ground truth is printed. A failing scan is reported and ends the drive.
fn run_dense(
    scans: &[SimScan],
    gt: &[RelativePose],
    config: &DenseOdometryConfig,
) -> (Vec<RelativePose>, f64) {
    let trace: Option<f64> = std::env::var("TRAFFIC_TRACE")
        .ok()
        .and_then(|v| v.parse().ok());
    let mut odo = DenseOdometry::new(config.clone()).expect("odometry config");
    let started = Instant::now();
    let mut est = Vec::new();
    for (k, s) in scans.iter().enumerate() {
        match odo.process(&s.scan) {
            Ok(Some(r)) => {
                if let (Some(t), Some(g)) = (trace, gt.get(k.wrapping_sub(1))) {
                    let e = g.pose.inverse() * r.pose;
                    if e.translation.vector.norm() > t {
                        eprintln!(
                            "    scan {k}: error {:.2} m {:.2} deg (gt {:.2} {:.2} {:.2} deg)",
                            e.translation.vector.norm(),
                            e.rotation.angle().to_degrees(),
                            g.pose.translation.x,
                            g.pose.translation.y,
                            g.pose.rotation.angle().to_degrees()
                        );
                    }
                }
                est.push(r);
            }
            Ok(None) => {}
            Err(e) => {
                eprintln!("    scan {k}: odometry failed ({e}); the drive ends here");
                break;
            }
        }
    }
    (est, scans.len() as f64 / started.elapsed().as_secs_f64())
}

fn eval(gt: &[RelativePose], est: &[RelativePose]) -> EvaluationReport {
    let m = match_to_ground_truth(gt, est);
    evaluate(&m.sequences, &EvalOptions::default()).expect("evaluation")
}

/// The scans with every bin the simulator labelled moving (2) set to zero.
fn moving_zeroed(scans: &[SimScan]) -> Vec<SimScan> {
    scans
        .iter()
        .map(|s| {
            let mut s = s.clone();
            if let Some(labels) = s.labels.take() {
                for (p, &l) in s.scan.power.iter_mut().zip(&labels) {
                    if l == 2 {
                        *p = 0;
                    }
                }
            }
            s
        })
        .collect()
}

/// The `.venv` python when `kiss_icp` imports there.
fn kiss_python(root: &Path) -> Option<PathBuf> {
    if env_or("TRAFFIC_KISS", "1") == "0" {
        eprintln!("KISS-ICP: skipped (TRAFFIC_KISS=0)");
        return None;
    }
    let py = root.join(".venv/bin/python");
    let ok = Command::new(&py)
        .args(["-c", "import kiss_icp, PIL"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(py)
    } else {
        eprintln!(
            "KISS-ICP: skipped ({} cannot import kiss_icp and PIL; `.venv/bin/pip install kiss-icp pillow`)",
            py.display()
        );
        None
    }
}

/// KISS-ICP on `sim` written to `dir`.
fn run_kiss(py: &Path, script: &Path, sim: &Simulator, dir: &Path) -> Option<Vec<RelativePose>> {
    radar_sim::write_dataset(sim, dir, &|_, _| {}).expect("writing the KISS-ICP dataset");
    let out = dir.join("kiss_icp.csv");
    let o = Command::new(py)
        .arg(script)
        .arg(dir)
        .arg(&out)
        .output()
        .expect("running KISS-ICP");
    if !o.status.success() {
        eprintln!("KISS-ICP failed: {}", String::from_utf8_lossy(&o.stderr));
        return None;
    }
    radar_io::gt::read_odometry_csv(&out).ok()
}

#[test]
#[ignore]
fn traffic_robustness_table() {
    let root = radar_io::test_data::workspace_root();
    let seconds: f64 = env_or("TRAFFIC_SECONDS", "150")
        .parse()
        .expect("TRAFFIC_SECONDS");
    let levels: Vec<f64> = env_or("TRAFFIC_LEVELS", "0,4,10,20")
        .split(',')
        .map(|v| v.trim().parse().expect("TRAFFIC_LEVELS"))
        .collect();
    let configs: Vec<(String, DenseOdometryConfig)> = env_or("TRAFFIC_CONFIGS", "default")
        .split(',')
        .map(|item| match item.split_once('=') {
            None => (item.to_string(), DenseOdometryConfig::default()),
            Some((name, path)) => {
                let text = std::fs::read_to_string(path).expect("TRAFFIC_CONFIGS file");
                let c = DenseOdometryConfig::from_toml_str(&text).expect("TRAFFIC_CONFIGS toml");
                (name.to_string(), c)
            }
        })
        .collect();
    let oracle = env_or("TRAFFIC_ORACLE", "0") == "1";
    let kiss = kiss_python(&root);
    let script = root.join("../shared/tools/kissicp_sequence.py");
    let keep = std::env::var_os("TRAFFIC_KEEP").map(PathBuf::from);
    let temp = tempfile::tempdir().expect("temporary folder");

    let models: Vec<WorldModel> = match std::env::var("TRAFFIC_WORLD") {
        Ok(list) => list
            .split(',')
            .map(|m| {
                serde_json::from_value(serde_json::Value::String(m.trim().into()))
                    .expect("TRAFFIC_WORLD: v1, v2 or v3")
            })
            .collect(),
        Err(_) => vec![WorldModel::default()],
    };
    let mut table: Vec<(String, String, Row)> = Vec::new();
    let drives = env_or("TRAFFIC_DRIVES", "loop:101,oxford:202");
    for (model, drive) in models
        .iter()
        .flat_map(|&m| drives.split(',').map(move |d| (m, d)))
    {
        let (route, seed) = drive.split_once(':').expect("TRAFFIC_DRIVES: route:seed");
        let seed: u64 = seed.parse().expect("TRAFFIC_DRIVES seed");
        let source = match route {
            "loop" => RouteSource::Loop,
            "oxford" => match radar_io::test_data::oxford_root() {
                Some(r) => RouteSource::GroundTruth(r.join("full_seq_1/gt/radar_odometry.csv")),
                None => continue,
            },
            path => RouteSource::GroundTruth(PathBuf::from(path)),
        };
        for &traffic in &levels {
            let mut config = SimConfig {
                seed,
                duration_s: Some(seconds),
                traffic: TrafficConfig {
                    vehicles_in_range: traffic,
                    ..TrafficConfig::default()
                },
                write_labels: oracle,
                ..SimConfig::default()
            };
            config.route.source = source.clone();
            config.world.world_model = model;
            let sim = Simulator::new(config).expect("simulator");
            let scans = sim.scans_parallel(0..sim.len());
            let gt = sim.ground_truth();
            let length: f64 = gt.iter().map(|r| r.pose.translation.vector.norm()).sum();
            let drive_name = format!("{route} seed {seed} ({}), {traffic} vehicles", model.name());
            eprintln!("{drive_name}: {} scans, {length:.0} m", scans.len());
            for (name, c) in &configs {
                let (est, rate) = run_dense(&scans, &gt, c);
                let row = Row::of(&eval(&gt, &est), Some(rate));
                eprintln!("  {name}: {}", row.cells());
                table.push((drive_name.clone(), name.clone(), row));
            }
            if oracle {
                let zeroed = moving_zeroed(&scans);
                let (est, rate) = run_dense(&zeroed, &gt, &configs[0].1);
                let row = Row::of(&eval(&gt, &est), Some(rate));
                let name = format!("{} (oracle: moving zeroed)", configs[0].0);
                eprintln!("  {name}: {}", row.cells());
                table.push((drive_name.clone(), name, row));
            }
            drop(scans);
            if let Some(py) = &kiss {
                let dir = keep
                    .as_deref()
                    .unwrap_or(temp.path())
                    .join(format!("{route}_s{seed}_t{traffic}"));
                if let Some(est) = run_kiss(py, &script, &sim, &dir) {
                    let row = Row::of(&eval(&gt, &est), None);
                    eprintln!("  KISS-ICP: {}", row.cells());
                    table.push((drive_name.clone(), "KISS-ICP".into(), row));
                }
                if keep.is_none() {
                    let _ = std::fs::remove_dir_all(&dir);
                }
            }
        }
    }
    println!("\n| drive | odometry | drift | deg/100 m | ATE | mean d^2 | scans/s |");
    println!("|---|---|---|---|---|---|---|");
    for (drive, name, row) in &table {
        println!("| {drive} | {name} | {} |", row.cells());
    }
    assert!(!table.is_empty(), "no drive was run");
    assert!(
        table.iter().all(|(_, _, r)| r.drift_pct.is_finite()),
        "a drive is too short for KITTI drift: raise TRAFFIC_SECONDS"
    );
}
