//! Geometry of the simulator's ground truth: a static reflector seen in consecutive scans
//! lands where the gt transform predicts (within a range bin), including the per-azimuth
//! motion distortion; the yaw sign follows DESIGN.md section 2 (positive = right turn).

use radar_io::{PolarScan, Pose2};
use radar_sim::{
    ArtefactConfig, PointReflector, ResponseConfig, Route, RouteKind, SensorConfig, SimConfig,
    Simulator, Traffic, TrafficConfig, TrajectorySample, World, WorldConfig, WorldModel,
};
use std::f64::consts::TAU;

const START_US: i64 = 1_600_000_000_000_000;

/// A constant-speed, constant-yaw-rate drive (a circle arc; yaw rate > 0 turns right).
fn arc_route(speed: f64, yaw_rate: f64, seconds: f64) -> Route {
    let samples = (0..=((seconds / 0.05) as usize))
        .map(|k| {
            let t = k as f64 * 0.05;
            let h = yaw_rate * t;
            let (x, y) = if yaw_rate.abs() < 1e-12 {
                (speed * t, 0.0)
            } else {
                (
                    speed / yaw_rate * h.sin(),
                    speed / yaw_rate * (1.0 - h.cos()),
                )
            };
            TrajectorySample {
                t,
                x,
                y,
                yaw: h,
                s: 0.0,
            }
        })
        .collect();
    Route::from_samples(START_US, samples, RouteKind::Samples).unwrap()
}

/// The simulator on the default world model with steady point targets (see
/// [`simulator_on`]).
fn simulator(route: Route, poles: &[[f64; 2]], seconds: f64) -> Simulator {
    simulator_on(route, poles, seconds, WorldModel::default(), false, 1)
}

/// A world of lone poles on world model `model`. Without `point_speckle`, v3 draws point
/// targets steady as v1 / v2 do: with it the speckle across v3's 9-bin range response
/// moves a pole's measured peak by 0.135 m rms, 3 bins (unbiased: mean -0.001 m over 208
/// scan pairs, see `a_speckled_v3_pole_is_unbiased`), which would hide the sub-bin checks
/// here; steady, v3's errors are within 0.034 m (v2: 0.016 m).
fn simulator_on(
    route: Route,
    poles: &[[f64; 2]],
    seconds: f64,
    model: WorldModel,
    point_speckle: bool,
    seed: u64,
) -> Simulator {
    let world = World::from_parts(
        vec![],
        poles
            .iter()
            .map(|&p| PointReflector {
                position: p,
                rcs: 1.0,
                elevated: false,
            })
            .collect(),
        4.0,
    );
    let config = SimConfig {
        duration_s: Some(seconds),
        sensor: SensorConfig {
            bins: 1200,
            ..SensorConfig::default()
        },
        artefacts: ArtefactConfig::clean(),
        traffic: TrafficConfig {
            vehicles_in_range: 0.0,
            ..TrafficConfig::default()
        },
        world: WorldConfig {
            world_model: model,
            response: ResponseConfig {
                point_speckle,
                ..ResponseConfig::default()
            },
            ..WorldConfig::default()
        },
        seed,
        ..SimConfig::default()
    };
    Simulator::from_parts(config, route, world, Traffic::default()).unwrap()
}

/// The brightest return beyond the housing band: (peak row, fractional azimuth, range m).
fn find_pole(scan: &PolarScan) -> (usize, f64, f64) {
    let rows = scan.rows();
    let mut best = (0usize, 0usize, 0u8);
    for i in 0..rows {
        for (k, &v) in scan.row(i).iter().enumerate().skip(150) {
            if v > best.2 {
                best = (i, k, v);
            }
        }
    }
    let (i, k, _) = best;
    // range: least-squares parabola through 5 bins of the peak row (log power is a parabola)
    let row = scan.row(i);
    let ys: Vec<f64> = (-2..=2)
        .map(|d| row[(k as isize + d) as usize] as f64)
        .collect();
    let (a, b) = parabola_vertex(&ys);
    let kk = k as f64 + vertex(a, b);
    let range = (kk + 0.5) * scan.range_resolution;
    // azimuth: parabola across the neighbouring rows at the peak bin
    let at = |di: isize| scan.row((i as isize + di).rem_euclid(rows as isize) as usize)[k] as f64;
    let ys = [at(-1), at(0), at(1)];
    let off = 0.5 * (ys[0] - ys[2]) / (ys[0] - 2.0 * ys[1] + ys[2]);
    let az = scan.azimuths();
    let step = TAU / rows as f64;
    (i, az[i] + off * step, range)
}

/// Least-squares parabola y = a x^2 + b x + c through y at x = -2..=2: (a, b).
fn parabola_vertex(ys: &[f64]) -> (f64, f64) {
    let xs = [-2.0, -1.0, 0.0, 1.0, 2.0];
    let b = xs.iter().zip(ys).map(|(x, y)| x * y).sum::<f64>() / 10.0;
    let mean = ys.iter().sum::<f64>() / 5.0;
    let a = xs
        .iter()
        .zip(ys)
        .map(|(x, y)| (x * x - 2.0) * y)
        .sum::<f64>()
        / 14.0;
    let _ = mean;
    (a, b)
}

fn vertex(a: f64, b: f64) -> f64 {
    if a.abs() < 1e-12 {
        0.0
    } else {
        (-b / (2.0 * a)).clamp(-1.0, 1.0)
    }
}

/// SE(2) exponential of tau * log(T): the constant-twist interpolation of a relative pose.
fn interpolate(t: &Pose2, tau: f64) -> Pose2 {
    let th = t.rotation.angle();
    let v = t.translation.vector;
    // log: v = V(th) * rho, V = [[s/th, -(1-c)/th], [(1-c)/th, s/th]]
    let (a, b) = if th.abs() < 1e-9 {
        (1.0, 0.0)
    } else {
        (th.sin() / th, (1.0 - th.cos()) / th)
    };
    let det = a * a + b * b;
    let rho = [(a * v.x + b * v.y) / det, (-b * v.x + a * v.y) / det];
    let th2 = tau * th;
    let (a2, b2) = if th2.abs() < 1e-9 {
        (1.0, 0.0)
    } else {
        (th2.sin() / th2, (1.0 - th2.cos()) / th2)
    };
    let r = [tau * rho[0], tau * rho[1]];
    Pose2::new(
        nalgebra::Vector2::new(a2 * r[0] - b2 * r[1], b2 * r[0] + a2 * r[1]),
        th2,
    )
}

fn wrap(a: f64) -> f64 {
    a - TAU * (a / TAU).round()
}

/// Checks one consecutive pair: measure the pole in scan k-1, move it with the gt (and the
/// constant-velocity motion inside each sweep), predict its range and azimuth in scan k.
fn check_pair(sim: &Simulator, k: usize) -> (f64, f64) {
    let (dr, da) = predict(sim, k, true);
    let res = sim.config().sensor.range_resolution_m;
    assert!(
        dr.abs() < res,
        "scan {k}: gt predicts the pole {dr:+.3} m off (more than a bin)"
    );
    // the sub-row azimuth fit mixes neighbouring rows, measured from other poses (up to
    // 8 ms apart across a packet gap), so allow a third of the 0.9 deg row step
    assert!(
        da.abs() < 0.3f64.to_radians(),
        "scan {k}: gt predicts the pole azimuth {:+.3} deg off",
        da.to_degrees()
    );
    (dr, da)
}

/// (predicted - measured) range (m) and azimuth (rad) of the pole in scan `k`; with
/// `compensate`, each row's own time is used (constant velocity inside the sweep).
fn predict(sim: &Simulator, k: usize, compensate: bool) -> (f64, f64) {
    let a = sim.scan(k - 1).scan;
    let b = sim.scan(k).scan;
    let gt = sim.relative_pose(k);
    let (m0, m1) = (gt.destination_timestamp, gt.source_timestamp);
    let span = (m1 - m0) as f64;
    let (i1, az1, r1) = find_pole(&a);
    let t1 = a.timestamps[i1];
    let q1 = nalgebra::Point2::new(r1 * az1.cos(), r1 * az1.sin());
    let c = if compensate { 1.0 } else { 0.0 };
    let p_prev = interpolate(&gt.pose, c * (t1 - m0) as f64 / span) * q1; // in scan k-1's frame
    let p_k = gt.pose.inverse() * p_prev; // in scan k's frame
    let (i2, az2, r2) = find_pole(&b);
    let t2 = b.timestamps[i2];
    let q2 = interpolate(&gt.pose, c * (t2 - m1) as f64 / span).inverse() * p_k;
    let r_pred = q2.coords.norm();
    let az_pred = q2.y.atan2(q2.x);
    (r_pred - r2, wrap(az_pred - az2))
}

#[test]
fn static_reflector_lands_where_gt_predicts_on_a_turning_drive() {
    // 9 m/s with a right turn of 0.35 rad/s: strong motion distortion within each sweep.
    let route = arc_route(9.0, 0.35, 4.0);
    // a pole outside the turning circle, 20-30 m away over the whole drive
    let sim = simulator(route, &[[30.0, 0.0]], 4.0);
    let mut worst: f64 = 0.0;
    for k in [4usize, 7, 10] {
        let (dr, da) = check_pair(&sim, k);
        eprintln!(
            "scan {k}: range error {dr:+.4} m, azimuth error {:+.4} deg",
            da.to_degrees()
        );
        worst = worst.max(dr.abs());
    }
    eprintln!("worst range prediction error {:.4} m", worst);
    // the motion distortion is real: ignoring it (the mid-time pose for every row) puts
    // the pole more than a bin off (the error mostly cancels, as a static pole is seen at
    // the same phase of both sweeps), so the check above is not vacuous
    let worst_uncompensated = [4usize, 7, 10]
        .iter()
        .map(|&k| predict(&sim, k, false).0.abs())
        .fold(0.0, f64::max);
    eprintln!("without motion compensation: {worst_uncompensated:.3} m");
    assert!(worst_uncompensated > sim.config().sensor.range_resolution_m);
    assert!(worst_uncompensated > 3.0 * worst);
}

#[test]
fn yaw_is_positive_for_a_right_turn_and_the_scene_rotates_left() {
    // turning on the spot to the right (heading increasing: x turns towards y)
    let route = arc_route(0.0, 0.5, 3.0);
    let sim = simulator(route, &[[15.0, 3.0]], 3.0);
    let gt = sim.relative_pose(5);
    let yaw = gt.pose.rotation.angle();
    assert!((yaw - 0.5 * 0.25).abs() < 0.01, "yaw {yaw}");
    assert!(gt.pose.translation.vector.norm() < 1e-6);
    // a static pole's azimuth decreases by about the yaw
    let (_, az_a, _) = find_pole(&sim.scan(4).scan);
    let (_, az_b, _) = find_pole(&sim.scan(5).scan);
    let d = wrap(az_b - az_a);
    assert!(
        d < -0.08 && d > -0.17,
        "azimuth change {d} rad for yaw {yaw}"
    );
    check_pair(&sim, 5);
    // and a right turn while driving moves the later scan to the right (+y)
    let sim = simulator(arc_route(8.0, 0.4, 2.0), &[[20.0, 5.0]], 2.0);
    let gt = sim.relative_pose(3);
    assert!(gt.pose.rotation.angle() > 0.09 && gt.pose.translation.vector.y > 0.0);
}

#[test]
fn a_static_reflector_lands_where_gt_predicts_on_every_world_model() {
    // the rendering differs between world models (beam, range response, heights), the
    // ground truth must not
    for model in [WorldModel::V1, WorldModel::V2, WorldModel::V3] {
        let sim = simulator_on(
            arc_route(9.0, 0.35, 4.0),
            &[[30.0, 0.0]],
            4.0,
            model,
            false,
            1,
        );
        for k in 2..sim.len() {
            let (dr, da) = check_pair(&sim, k);
            eprintln!(
                "{model:?} scan {k}: range error {dr:+.4} m, azimuth error {:+.4} deg",
                da.to_degrees()
            );
        }
    }
}

#[test]
fn a_speckled_v3_pole_is_unbiased() {
    // v3's point targets fluctuate (several scatterers per cell): one scan's peak moves
    // by a good part of the 9-bin range response, but not on average
    let res = SensorConfig::default().range_resolution_m;
    let mut errors = vec![];
    for seed in 1..=16u64 {
        let sim = simulator_on(
            arc_route(9.0, 0.35, 4.0),
            &[[30.0, 0.0]],
            4.0,
            WorldModel::V3,
            true,
            seed,
        );
        for k in 2..sim.len() {
            errors.push(predict(&sim, k, true));
        }
    }
    let n = errors.len() as f64;
    let mean = errors.iter().map(|e| e.0).sum::<f64>() / n;
    let sd = (errors.iter().map(|e| (e.0 - mean).powi(2)).sum::<f64>() / n).sqrt();
    let mean_az = errors.iter().map(|e| e.1).sum::<f64>() / n;
    let sd_az = (errors.iter().map(|e| (e.1 - mean_az).powi(2)).sum::<f64>() / n).sqrt();
    eprintln!(
        "{n} pairs: range error {mean:+.4} m mean, {sd:.4} m rms; azimuth {:+.4} deg mean, {:.4} deg rms",
        mean_az.to_degrees(),
        sd_az.to_degrees()
    );
    // the speckle is real (so the steady checks above are needed) ...
    assert!(sd > res, "range error rms {sd:.4} m");
    // ... and unbiased: the mean of n pairs is within 3 standard errors and half a bin
    assert!(
        mean.abs() < 3.0 * sd / n.sqrt(),
        "mean range error {mean:+.4} m"
    );
    assert!(mean.abs() < 0.5 * res, "mean range error {mean:+.4} m");
    assert!(
        mean_az.abs() < 3.0 * sd_az / n.sqrt() && mean_az.abs() < 0.1f64.to_radians(),
        "mean azimuth error {:+.4} deg",
        mean_az.to_degrees()
    );
}
