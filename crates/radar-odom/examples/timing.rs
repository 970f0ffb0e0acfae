//! Rough per-stage timing of the dense odometry on two real scans (release build).
use radar_io::PolarScan;
use radar_odom::{DenseOdometry, DenseOdometryConfig, MaskConfig, MatchMode};
use std::time::Instant;

fn main() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let a = PolarScan::read_png(tiny.join("radar/1547131046353776.png")).unwrap();
    let b = PolarScan::read_png(tiny.join("radar/1547131046606586.png")).unwrap();
    for mode in [MatchMode::Exact, MatchMode::Fast] {
        for mask in [MaskConfig::Raw, MaskConfig::default()] {
            let mut cfg = DenseOdometryConfig::default();
            cfg.matcher.mode = mode;
            cfg.mask = mask.clone();
            if std::env::var("MC").is_ok() {
                cfg.motion_compensation = Some(Default::default());
            }
            cfg.matcher.fast.theta_half_window = std::env::var("HW")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(2);
            let mut odo = DenseOdometry::new(cfg).unwrap();
            let reps = 20;
            let t = Instant::now();
            for _ in 0..reps {
                odo.prepare(&a).unwrap();
            }
            let prep = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
            odo.process(&a).unwrap();
            let t = Instant::now();
            for i in 0..reps {
                odo.process(if i % 2 == 0 { &b } else { &a }).unwrap();
            }
            let total = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
            println!(
                "{mode:?} {mask:?}: prepare {prep:.2} ms, process {total:.2} ms/frame, planes {}",
                odo.last_match().unwrap().planes_evaluated
            );
        }
    }
}
