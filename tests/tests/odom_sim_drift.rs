//! Dense odometry (radar-odom) on simulated drives (radar-sim, with traffic and the
//! simulator's artefacts and exact per-row motion distortion), evaluated with radar-eval:
//! drift, per-frame errors and Mahalanobis d^2 for each mask.
//!
//! `cargo test -p radar-tests --test odom_sim_drift -- --nocapture` prints the table; the
//! `--ignored` variant drives 100 s (KITTI segments of 100 m and more) and checks that
//! frame-to-keyframe matching (the default) drifts less than consecutive scans.

use radar_eval::{evaluate, match_to_ground_truth, EvalOptions, EvaluationReport};
use radar_io::RelativePose;
use radar_odom::{DenseOdometry, DenseOdometryConfig, MaskConfig};
use radar_sim::{SimConfig, Simulator};

fn run(scans: &[radar_sim::SimScan], config: DenseOdometryConfig) -> Vec<RelativePose> {
    let mut odo = DenseOdometry::new(config).unwrap();
    scans
        .iter()
        .filter_map(|s| odo.process(&s.scan).unwrap())
        .collect()
}

fn table(seconds: f64, seed: u64) -> Vec<(String, EvaluationReport)> {
    let sim = Simulator::new(SimConfig::quick(seconds, seed, 4.0)).unwrap();
    let scans = sim.scans_parallel(0..sim.len());
    let gt = sim.ground_truth();
    let length: f64 = gt.iter().map(|r| r.pose.translation.vector.norm()).sum();
    eprintln!("{} scans, {length:.0} m", scans.len());
    eprintln!("mask | {}", radar_eval::EvaluationReport::TABLE_HEADER);
    let mut rows = Vec::new();
    for (name, mask, compensate, keyframes) in [
        ("raw", MaskConfig::Raw, false, true),
        ("classical", MaskConfig::default(), false, true),
        ("raw + motion comp.", MaskConfig::Raw, true, true),
        (
            "classical + motion comp. (default)",
            MaskConfig::default(),
            true,
            true,
        ),
        (
            "the same, consecutive scans",
            MaskConfig::default(),
            true,
            false,
        ),
    ] {
        let config = DenseOdometryConfig {
            mask,
            motion_compensation: compensate.then(Default::default),
            keyframe: radar_odom::KeyframeConfig {
                enabled: keyframes,
                ..Default::default()
            },
            ..Default::default()
        };
        let est = run(&scans, config);
        let m = match_to_ground_truth(&gt, &est);
        assert_eq!(m.unmatched_estimates, 0);
        let r = evaluate(&m.sequences, &EvalOptions::default()).unwrap();
        eprintln!("{name} | {}", r.table_row());
        rows.push((name.to_string(), r));
    }
    rows
}

#[test]
fn classical_mask_tracks_a_short_simulated_drive() {
    let rows = table(15.0, 5);
    let classical = &rows[1].1;
    // per-frame sanity bar (a 15 s drive is too short for KITTI segments)
    assert!(classical.rpe.translation_m.unwrap().rmse < 0.2);
    assert!(classical.rpe.rotation_deg.unwrap().rmse < 0.4);
}

#[test]
#[ignore]
fn drift_on_a_100_s_simulated_drive() {
    let rows = table(100.0, 3);
    let drift = |k: usize| rows[k].1.drift.pooled.as_ref().unwrap().translation_pct;
    // matching against keyframes must beat consecutive scans (co-moving traffic)
    assert!(drift(3) < drift(4), "{} vs {}", drift(3), drift(4));
}

#[test]
fn fast_mode_gives_the_exact_pose_on_a_simulated_drive() {
    // the sharpest turn of a drive with traffic, +-12 scans: every pair within 1 cm and
    // 0.02 deg (issue 4)
    let sim = Simulator::new(SimConfig::quick(100.0, 3, 4.0)).unwrap();
    let gt = sim.ground_truth();
    let turn = (0..gt.len())
        .max_by(|&a, &b| {
            let yaw = |k: usize| gt[k].pose.rotation.angle().abs();
            yaw(a).total_cmp(&yaw(b))
        })
        .unwrap();
    let (lo, hi) = (turn.saturating_sub(12), (turn + 13).min(sim.len()));
    let scans = sim.scans_parallel(lo..hi);
    eprintln!(
        "scans {lo}..{hi}, sharpest turn {:.2} deg/scan",
        gt[turn].pose.rotation.angle().to_degrees()
    );
    let mode = |m| {
        let mut c = DenseOdometryConfig::default();
        c.matcher.mode = m;
        c
    };
    let exact = run(&scans, mode(radar_odom::MatchMode::Exact));
    let fast = run(&scans, mode(radar_odom::MatchMode::Fast));
    assert_eq!(exact.len(), fast.len());
    let (mut worst_m, mut worst_deg) = (0.0f64, 0.0f64);
    for (e, f) in exact.iter().zip(&fast) {
        let d = e.pose.inverse() * f.pose;
        worst_m = worst_m.max(d.translation.vector.norm());
        worst_deg = worst_deg.max(d.rotation.angle().to_degrees().abs());
    }
    eprintln!(
        "{} pairs: fast vs exact worst {worst_m:.5} m, {worst_deg:.5} deg",
        exact.len()
    );
    assert!(worst_m < 0.01 && worst_deg < 0.02);
}
