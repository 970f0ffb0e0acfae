//! The traffic defences on a simulated drive with heavy traffic (40 s procedural loop, 20
//! moving vehicles, seed 2121): with the near field kept (returns from 2 m, the old
//! default) the forward motion is underestimated (vehicles moving with us pull the
//! correlation towards zero relative motion); the default near-field cut (6 m) halves that
//! bias, and the co-moving return mask on top of it shrinks it further.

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
    // the near field to 2 m and no slant projection: the defaults before the traffic work
    let near = DenseOdometryConfig {
        min_range_m: 2.0,
        slant_height_m: 0.0,
        ..DenseOdometryConfig::default()
    };
    let (near_bias, near_rms) = forward_error(&scans, &sim, near);
    let (bias, rms) = forward_error(&scans, &sim, DenseOdometryConfig::default());
    let mut config = DenseOdometryConfig::default();
    config.co_moving.enabled = true;
    let (masked_bias, masked_rms) = forward_error(&scans, &sim, config);
    println!(
        "forward error per frame: near field kept bias {near_bias:+.3} m, rms {near_rms:.3} m; \
         default bias {bias:+.3} m, rms {rms:.3} m; co-moving mask bias {masked_bias:+.3} m, \
         rms {masked_rms:.3} m"
    );
    // the traffic's bias is there with the near field kept, the default's near-field cut
    // removes most of it, and the mask on top removes more
    assert!(
        near_bias < -0.1,
        "the drive shows the traffic's bias: {near_bias}"
    );
    assert!(bias.abs() < 0.5 * near_bias.abs(), "{bias} vs {near_bias}");
    assert!(rms < 0.7 * near_rms, "{rms} vs {near_rms}");
    assert!(masked_bias.abs() < bias.abs(), "{masked_bias} vs {bias}");
    assert!(masked_rms < rms, "{masked_rms} vs {rms}");
}
