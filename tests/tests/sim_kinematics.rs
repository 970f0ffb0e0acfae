//! Kinematics of the procedural loop (issue 15 item 2): over many seeds and two laps (the
//! lap join used to be a 180 deg pivot in about a second), the driven trajectory of a car
//! keeps its turning radius, yaw rate, lateral and longitudinal acceleration within a
//! car's limits; the opt-in skid-steer profile pivots on the spot at its bounded yaw rate.

use radar_sim::{Kinematics, Route, RouteConfig};

/// Worst values along a trajectory sampled every `dt` seconds.
#[derive(Debug, Default)]
struct Extremes {
    yaw_rate: f64,
    curvature: f64,
    lateral_accel: f64,
    accel: f64,
    /// Largest yaw change over a window in which the platform moved less than 0.3 m.
    pivot_yaw: f64,
}

/// Extremes of `route` sampled every 0.1 s; pivots over windows of `pivot_window` samples.
fn extremes(route: &Route, pivot_window: usize) -> Extremes {
    let dt = 0.1;
    let n = (route.duration_s() / dt) as usize;
    let st: Vec<[f64; 3]> = (0..=n).map(|k| route.state_at(k as f64 * dt)).collect();
    let mut e = Extremes::default();
    // velocity at the midpoints
    let vel: Vec<([f64; 2], f64)> = st
        .windows(2)
        .map(|w| {
            let v = [(w[1][0] - w[0][0]) / dt, (w[1][1] - w[0][1]) / dt];
            (v, (w[1][2] - w[0][2]) / dt)
        })
        .collect();
    for k in 0..vel.len() {
        let (v, yaw_rate) = vel[k];
        let speed = v[0].hypot(v[1]);
        e.yaw_rate = e.yaw_rate.max(yaw_rate.abs());
        e.lateral_accel = e.lateral_accel.max(speed * yaw_rate.abs());
        if speed > 1.0 {
            e.curvature = e.curvature.max(yaw_rate.abs() / speed);
        }
    }
    // longitudinal acceleration: mean speeds over 1 s, 1 s apart
    let mean_speed = |k: usize| -> f64 {
        let (a, b) = (st[k], st[k + 10]);
        (b[0] - a[0]).hypot(b[1] - a[1])
    };
    for k in 0..st.len().saturating_sub(20) {
        e.accel = e.accel.max((mean_speed(k + 10) - mean_speed(k)).abs());
    }
    // turning on the spot: yaw change over `pivot_window` samples while moving < 0.3 m
    for k in 0..st.len().saturating_sub(pivot_window) {
        let (a, b) = (st[k], st[k + pivot_window]);
        if (b[0] - a[0]).hypot(b[1] - a[1]) < 0.3 {
            e.pivot_yaw = e.pivot_yaw.max((b[2] - a[2]).abs());
        }
    }
    e
}

#[test]
fn procedural_loops_respect_car_kinematics() {
    let config = RouteConfig::default();
    let mut worst = Extremes::default();
    for seed in 0..24u64 {
        let route = Route::procedural_loop(&config, seed, 0, 2).unwrap();
        let e = extremes(&route, 10);
        assert!(
            e.yaw_rate <= 1.1 * config.max_yaw_rate_radps,
            "seed {seed}: yaw rate {:.2} rad/s",
            e.yaw_rate
        );
        assert!(
            e.curvature <= 1.1 / config.min_turn_radius_m,
            "seed {seed}: curvature {:.3} 1/m (radius {:.1} m)",
            e.curvature,
            1.0 / e.curvature
        );
        assert!(
            e.lateral_accel <= 1.25 * config.lateral_accel_mps2,
            "seed {seed}: lateral acceleration {:.2} m/s^2",
            e.lateral_accel
        );
        assert!(
            e.accel <= 1.25 * config.accel_mps2,
            "seed {seed}: acceleration {:.2} m/s^2",
            e.accel
        );
        assert!(
            e.pivot_yaw < 0.1,
            "seed {seed}: turned {:.2} rad on the spot",
            e.pivot_yaw
        );
        worst.yaw_rate = worst.yaw_rate.max(e.yaw_rate);
        worst.curvature = worst.curvature.max(e.curvature);
        worst.lateral_accel = worst.lateral_accel.max(e.lateral_accel);
        worst.accel = worst.accel.max(e.accel);
    }
    eprintln!("worst over 24 seeds x 2 laps: {worst:?}");
}

#[test]
fn skid_steer_profile_pivots_on_the_spot_at_its_yaw_rate() {
    let config = RouteConfig {
        kinematics: Kinematics::SkidSteer,
        ..RouteConfig::default()
    };
    for seed in [1u64, 7, 11] {
        let route = Route::procedural_loop(&config, seed, 0, 2).unwrap();
        let e = extremes(&route, 80);
        eprintln!("skid-steer seed {seed}: {e:?}");
        // the lap join reverses on the spot (about 180 deg)
        assert!(
            e.pivot_yaw > 2.6,
            "seed {seed}: pivot {:.2} rad",
            e.pivot_yaw
        );
        assert!(
            e.yaw_rate <= 1.1 * config.pivot_yaw_rate_radps.max(config.max_yaw_rate_radps),
            "seed {seed}: yaw rate {:.2}",
            e.yaw_rate
        );
    }
    // off by default: the same seed as a car has no pivot
    let car = Route::procedural_loop(&RouteConfig::default(), 1, 0, 2).unwrap();
    assert!(extremes(&car, 80).pivot_yaw < 0.1);
}
