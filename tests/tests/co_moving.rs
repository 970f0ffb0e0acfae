//! The co-moving return mask on a simulated drive with heavy traffic (40 s procedural loop,
//! 20 moving vehicles, seed 2121): without it the forward motion is underestimated (vehicles
//! moving with us pull the correlation towards zero relative motion); with it that bias
//! shrinks to less than half and the per-frame forward error with it.

use std::collections::HashMap;

use radar_odom::{DenseOdometry, DenseOdometryConfig};
use radar_sim::{SimConfig, Simulator, TrafficConfig};

/// (mean, rms) of the forward (x) error per frame against the simulator's gt, metres.
fn forward_error(
    scans: &[radar_sim::SimScan],
    sim: &Simulator,
    config: DenseOdometryConfig,
) -> (f64, f64) {
    let gt: HashMap<i64, f64> = sim
        .ground_truth()
        .iter()
        .map(|r| (r.source_radar_timestamp, r.pose.translation.x))
        .collect();
    let mut odometry = DenseOdometry::new(config).expect("odometry config");
    let mut errors = Vec::new();
    for s in scans {
        if let Some(r) = odometry.process(&s.scan).expect("odometry") {
            if let Some(x) = gt.get(&r.source_radar_timestamp) {
                errors.push(r.pose.translation.x - x);
            }
        }
    }
    assert!(errors.len() + 1 >= scans.len(), "every step has its gt");
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    (mean, rms)
}

#[test]
fn co_moving_mask_removes_most_of_the_forward_bias_in_heavy_traffic() {
    let sim = Simulator::new(SimConfig {
        seed: 2121,
        duration_s: Some(40.0),
        traffic: TrafficConfig {
            vehicles_in_range: 20.0,
            ..TrafficConfig::default()
        },
        ..SimConfig::default()
    })
    .expect("simulator");
    let scans = sim.scans_parallel(0..sim.len());
    let (bias, rms) = forward_error(&scans, &sim, DenseOdometryConfig::default());
    let mut config = DenseOdometryConfig::default();
    config.co_moving.enabled = true;
    let (masked_bias, masked_rms) = forward_error(&scans, &sim, config);
    println!(
        "forward error per frame: default bias {bias:+.3} m, rms {rms:.3} m; \
         co-moving mask bias {masked_bias:+.3} m, rms {masked_rms:.3} m"
    );
    assert!(bias < -0.1, "the drive shows the traffic's bias: {bias}");
    assert!(
        masked_bias.abs() < 0.5 * bias.abs(),
        "{masked_bias} vs {bias}"
    );
    assert!(masked_rms < 0.7 * rms, "{masked_rms} vs {rms}");
}
