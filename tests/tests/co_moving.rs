//! The traffic defences on a simulated drive with heavy traffic (40 s procedural loop, 20
//! moving vehicles, seed 2121): with the near field kept (returns from 2 m, the old
//! default) the forward motion is underestimated (vehicles moving with us pull the
//! correlation towards zero relative motion); the default near-field cut (6 m) halves that
//! bias, and the co-moving return mask on top of it shrinks it further. On world model v2,
//! where the bias is large, and with looser bars on v3 (the default: a sixth of the bias).

use std::collections::HashMap;

use radar_odom::{DenseOdometry, DenseOdometryConfig};
use radar_sim::{SimConfig, Simulator, TrafficConfig, WorldConfig, WorldModel};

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

/// (bias, rms) with the near field kept (2 m, no slant projection: the defaults before the
/// traffic work), with the default odometry and with the co-moving mask on top.
fn defences(model: WorldModel) -> [(f64, f64); 3] {
    let sim = Simulator::new(SimConfig {
        seed: 2121,
        duration_s: Some(40.0),
        traffic: TrafficConfig {
            vehicles_in_range: 20.0,
            ..TrafficConfig::default()
        },
        world: WorldConfig {
            world_model: model,
            ..WorldConfig::default()
        },
        ..SimConfig::default()
    })
    .expect("simulator");
    let scans = sim.scans_parallel(0..sim.len());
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
        "{model:?}: forward error per frame: near field kept bias {near_bias:+.3} m, rms \
         {near_rms:.3} m; default bias {bias:+.3} m, rms {rms:.3} m; co-moving mask bias \
         {masked_bias:+.3} m, rms {masked_rms:.3} m"
    );
    [
        (near_bias, near_rms),
        (bias, rms),
        (masked_bias, masked_rms),
    ]
}

#[test]
fn co_moving_mask_removes_most_of_the_forward_bias_in_heavy_traffic() {
    // pinned to world model v2, where the traffic's bias is large: on v3's worlds the same
    // drive shows a sixth of it (near field kept: -0.036 m bias, 0.128 m rms per frame on v3
    // against -0.234 m, 0.640 m on v2; the v3 test below)
    let [(near_bias, near_rms), (bias, rms), (masked_bias, masked_rms)] = defences(WorldModel::V2);
    // the traffic's bias is there with the near field kept, the default's near-field cut
    // removes most of it, and the mask on top removes more of the bias. Its rms gain on top
    // is gone since the default fuses uncertain matches with the motion prediction
    // (session 13: 0.104 m default, 0.111 m with the mask)
    assert!(
        near_bias < -0.1,
        "the drive shows the traffic's bias: {near_bias}"
    );
    assert!(bias.abs() < 0.5 * near_bias.abs(), "{bias} vs {near_bias}");
    assert!(rms < 0.7 * near_rms, "{rms} vs {near_rms}");
    assert!(masked_bias.abs() < bias.abs(), "{masked_bias} vs {bias}");
    assert!(masked_rms < 1.15 * rms, "{masked_rms} vs {rms}");
}

#[test]
fn on_v3_the_smaller_traffic_bias_still_shrinks_with_each_defence() {
    // measured at seed 2121: near field kept -0.036 m bias, 0.128 m rms; default -0.019 m,
    // 0.097 m; co-moving mask -0.008 m, 0.080 m
    let [(near_bias, near_rms), (bias, rms), (masked_bias, masked_rms)] = defences(WorldModel::V3);
    assert!(
        near_bias < -0.02,
        "the drive shows the traffic's bias: {near_bias}"
    );
    assert!(bias.abs() < 0.7 * near_bias.abs(), "{bias} vs {near_bias}");
    assert!(rms < 0.85 * near_rms, "{rms} vs {near_rms}");
    assert!(masked_bias.abs() < bias.abs(), "{masked_bias} vs {bias}");
    assert!(masked_rms < rms, "{masked_rms} vs {rms}");
}

/// The vehicle's reach (`[reach]`, the default) on a heavy-traffic drive (the 100 s loop of
/// `radar-slam simulate --seed 9191 --traffic 20`, world model v3), where vehicles moving
/// with us lock the match for a few frames twice (0-0.4 m read for 2.25 m steps): with it,
/// fewer steps are more than 1 m off the ground truth (14 -> 5 frames off by > 0.2 m when
/// measured with the release binary) and the forward error per frame is smaller.
#[test]
fn holding_matches_to_the_vehicle_reach_removes_the_co_moving_lock() {
    let mut gross = [0usize; 2];
    for seed in [9191] {
        let sim = Simulator::new(SimConfig {
            seed,
            duration_s: Some(100.0),
            traffic: TrafficConfig {
                vehicles_in_range: 20.0,
                ..TrafficConfig::default()
            },
            ..SimConfig::default()
        })
        .expect("simulator");
        let scans = sim.scans_parallel(0..sim.len());
        let gt: HashMap<i64, f64> = sim
            .ground_truth()
            .iter()
            .map(|r| (r.source_radar_timestamp, r.pose.translation.x))
            .collect();
        let mut rms = [0.0; 2];
        for (i, enabled) in [false, true].into_iter().enumerate() {
            let mut config = DenseOdometryConfig::default();
            config.reach.enabled = enabled;
            let mut odometry = DenseOdometry::new(config).expect("odometry config");
            let mut errors = Vec::new();
            for s in &scans {
                if let Some(r) = odometry.process(&s.scan).expect("odometry") {
                    if let Some(x) = gt.get(&r.source_radar_timestamp) {
                        errors.push(r.pose.translation.x - x);
                    }
                }
            }
            let n = errors.len() as f64;
            rms[i] = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
            let g = errors.iter().filter(|e| e.abs() > 1.0).count();
            gross[i] += g;
            println!(
                "seed {seed}, reach {enabled}: forward rms {:.3} m, {g} steps off by > 1 m",
                rms[i]
            );
        }
        assert!(rms[1] < 0.7 * rms[0], "seed {seed}: rms {rms:?}");
    }
    assert!(gross[0] > 0, "the drives show the lock: {gross:?}");
    assert!(
        gross[1] < gross[0],
        "steps off by > 1 m, off / on: {gross:?}"
    );
}
