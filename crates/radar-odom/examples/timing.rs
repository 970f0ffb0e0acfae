//! Rough per-stage timing of the dense odometry on two real scans (release build).
use radar_io::PolarScan;
use radar_odom::{DenseOdometry, DenseOdometryConfig, MaskConfig, MatchMode};
use std::time::Instant;

fn main() {
    if std::env::var("PREPARE_LOOP").is_ok() {
        // many prepares of one scan, for a profiler
        let tiny = radar_io::test_data::oxford_tiny().unwrap();
        let a = PolarScan::read_png(tiny.join("radar/1547131046353776.png")).unwrap();
        let b = PolarScan::read_png(tiny.join("radar/1547131046606586.png")).unwrap();
        let mut cfg = DenseOdometryConfig::default();
        if std::env::var("PREPARE_LOOP").as_deref() == Ok("mc") {
            cfg.motion_compensation = Some(Default::default());
        }
        let mut odo = DenseOdometry::new(cfg).unwrap();
        odo.process(&a).unwrap();
        odo.process(&b).unwrap();
        for _ in 0..300 {
            odo.prepare(&b).unwrap();
        }
        if std::env::var("PREPARE_LOOP").as_deref() == Ok("convert") {
            use radar_odom::motion::{MotionCompensatedGrid, Velocity};
            let grid = MotionCompensatedGrid::new(
                radar_io::cartesian::CartesianConfig {
                    resolution_m: 0.4,
                    width_px: 251,
                    interpolate_crossover: true,
                    slant_height_m: 0.0,
                },
                Default::default(),
            )
            .unwrap();
            let polar: Vec<f32> = b.power[..400 * 1160].iter().map(|&p| p as f32).collect();
            let polar = &polar[..];
            let v = Velocity {
                vx: 8.0,
                vy: 0.0,
                yaw_rate: 0.1,
            };
            let mut out = ndarray::Array2::zeros((251, 251));
            let t = Instant::now();
            for _ in 0..300 {
                grid.convert_into(&b, &polar[..400 * 1160], &v, b.mid_timestamp(), &mut out)
                    .unwrap();
            }
            println!("convert {:.2} ms", t.elapsed().as_secs_f64() * 1e3 / 300.0);
        }
        return;
    }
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
