//! Dense odometry speed: exact (whole volume) and fast mode side by side on the same real
//! scans, 0.4 m/px, +-50 m, 61 yaw candidates (and fast mode with motion compensation, and its
//! per-scan preparation alone); then a speed/accuracy table over resolution
//! and yaw step on the 10 real pairs (like the thesis' Fig. 5).
//!
//! `cargo bench -p radar-benches --bench odom -- --warm-up-time 1 --measurement-time 3`
//! (`ODOM_TABLE=0` skips the table).

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use radar_io::PolarScan;
use radar_odom::{DenseOdometry, DenseOdometryConfig, MatchMode};

/// A gt pair: `(dst index, src index, x, y, yaw)` (metres, radians, T_dst_src).
type GtPair = (usize, usize, f64, f64, f64);

/// The tiny scans in time order, and the gt pairs.
fn load() -> Option<(Vec<PolarScan>, Vec<GtPair>)> {
    let tiny = radar_io::test_data::oxford_tiny()?;
    let mut names: Vec<_> = std::fs::read_dir(tiny.join("radar"))
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    let scans = names
        .iter()
        .map(|n| PolarScan::read_png(tiny.join("radar").join(n)).expect("tiny scan"))
        .collect();
    let text = std::fs::read_to_string(tiny.join("gt/pairs.csv")).ok()?;
    let pairs = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let src = names.iter().position(|n| n == f[0])?;
            let dst = names.iter().position(|n| n == f[1])?;
            Some((
                dst,
                src,
                f[2].parse().ok()?,
                f[3].parse().ok()?,
                f[4].parse().ok()?,
            ))
        })
        .collect();
    Some((scans, pairs))
}

/// The matcher alone (no motion compensation, which the `fast_motion_compensated` case adds).
fn config(mode: MatchMode, res: f64, step: f64) -> DenseOdometryConfig {
    let mut c = DenseOdometryConfig {
        motion_compensation: None,
        ..Default::default()
    };
    c.matcher.mode = mode;
    c.matcher.resolution_m = res;
    c.matcher.smoothing_m = res.max(0.4);
    c.matcher.theta_step_rad = step;
    c
}

fn bench_odometry(c: &mut Criterion) {
    let Some((scans, _)) = load() else {
        return;
    };
    let mut group = c.benchmark_group("dense_odometry_0.4m_50m_61rot");
    group.sample_size(10);
    for (name, mode, compensate) in [
        ("exact", MatchMode::Exact, false),
        ("fast", MatchMode::Fast, false),
        ("fast_motion_compensated", MatchMode::Fast, true),
    ] {
        let mut cfg = config(mode, 0.4, std::f64::consts::PI / 360.0);
        if compensate {
            cfg.motion_compensation = Some(Default::default());
        }
        let mut odo = DenseOdometry::new(cfg).unwrap();
        let mut i = 0usize;
        // streaming over the real sequence (wrapping around), one scan per iteration
        group.bench_function(name, |b| {
            b.iter(|| {
                i += 1;
                if i % scans.len() == 0 {
                    odo.reset();
                }
                odo.process(&scans[i % scans.len()]).unwrap()
            })
        });
    }
    // the per-scan preparation alone (mask, range smoothing, motion-compensated conversion),
    // with the velocity the real sequence left behind
    let mut odo = DenseOdometry::new(DenseOdometryConfig::default()).unwrap();
    for s in &scans {
        odo.process(s).unwrap();
    }
    let mut i = 0usize;
    group.bench_function("prepare_motion_compensated", |b| {
        b.iter(|| {
            i += 1;
            odo.prepare(&scans[i % scans.len()]).unwrap()
        })
    });
    group.finish();
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    0.5 * (v[(n - 1) / 2] + v[n / 2])
}

/// Speed and accuracy over resolution and yaw step on the 10 real pairs (streaming).
fn table() {
    let Some((scans, pairs)) = load() else {
        return;
    };
    println!(
        "\n{:>6} {:>9} {:>6} | {:>9} {:>8} | {:>8} {:>8} {:>8} {:>8}",
        "res m", "step deg", "mode", "ms/frame", "frames/s", "med m", "max m", "med deg", "max deg"
    );
    let deg = std::f64::consts::PI / 180.0;
    for res in [0.2, 0.4, 0.8] {
        for (step, modes) in [
            (1.0 * deg, &[MatchMode::Fast][..]),
            (0.5 * deg, &[MatchMode::Fast, MatchMode::Exact][..]),
            (0.25 * deg, &[MatchMode::Fast][..]),
        ] {
            for &mode in modes {
                let mut odo = DenseOdometry::new(config(mode, res, step)).unwrap();
                let (mut et, mut er, mut secs) = (Vec::new(), Vec::new(), 0.0);
                for reps in 0..2 {
                    odo.reset();
                    for (k, s) in scans.iter().enumerate() {
                        let t = Instant::now();
                        let r = odo.process(s).unwrap();
                        if reps == 1 && k > 0 {
                            secs += t.elapsed().as_secs_f64();
                        }
                        let (Some(r), 1) = (r, reps) else { continue };
                        if let Some(&(_, _, x, y, yaw)) = pairs.iter().find(|p| p.1 == k) {
                            let t = r.pose.translation;
                            et.push(((t.x - x).powi(2) + (t.y - y).powi(2)).sqrt());
                            er.push((r.pose.rotation.angle() - yaw).abs() / deg);
                        }
                    }
                }
                let ms = secs * 1e3 / (scans.len() - 1) as f64;
                let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
                println!(
                    "{res:>6.1} {:>9.2} {:>6} | {ms:>9.2} {:>8.1} | {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
                    step / deg,
                    format!("{mode:?}").to_lowercase(),
                    1e3 / ms,
                    median(et.clone()),
                    max(&et),
                    median(er.clone()),
                    max(&er)
                );
            }
        }
    }
    println!();
}

fn all(c: &mut Criterion) {
    if std::env::var("ODOM_TABLE").as_deref() != Ok("0") {
        table();
    }
    bench_odometry(c);
}

criterion_group!(benches, all);
criterion_main!(benches);
