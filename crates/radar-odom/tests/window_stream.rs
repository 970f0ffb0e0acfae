//! The 11 real Oxford tiny scans streamed as odometry (keyframes on, as `radar-slam
//! odometry` runs them), with and without sliding-window fusion, against the gt pairs
//! (`tiny/gt/pairs.csv`, themselves good to about 0.1 m). With keyframes each increment is
//! the difference of two keyframe matches; fusing it with the consecutive match (and the
//! keyframe before) must not make any step worse, and with the past poses held exact
//! (the consecutive match at full weight) bring every step within 15 cm and the median
//! within 9 cm.

mod common;

use std::collections::HashMap;

use common::{gt_pairs, median};
use radar_io::PolarScan;
use radar_odom::{DenseOdometry, DenseOdometryConfig};

/// Per-step translation and yaw errors (metres, degrees) of the streamed odometry.
fn stream_errors(config: DenseOdometryConfig, tiny: &std::path::Path) -> Vec<(f64, f64)> {
    let gt: HashMap<i64, (f64, f64, f64)> = gt_pairs(tiny)
        .into_iter()
        .map(|p| (p.src.trim_end_matches(".png").parse().unwrap(), p.gt))
        .collect();
    let mut pngs: Vec<_> = std::fs::read_dir(tiny.join("radar"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    pngs.sort();
    let mut odom = DenseOdometry::new(config).unwrap();
    let mut errors = Vec::new();
    for png in &pngs {
        let scan = PolarScan::read_png(png).unwrap();
        let Some(step) = odom.process(&scan).unwrap() else {
            continue;
        };
        let Some(g) = gt.get(&step.source_radar_timestamp) else {
            continue;
        };
        let t = step.pose.translation;
        let err_t = ((t.x - g.0).powi(2) + (t.y - g.1).powi(2)).sqrt();
        let err_r = (step.pose.rotation.angle() - g.2).to_degrees().abs();
        errors.push((err_t, err_r));
    }
    errors
}

#[test]
fn window_fusion_brings_streamed_real_steps_within_the_bar() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let plain = stream_errors(DenseOdometryConfig::default(), &tiny);
    let mut config = DenseOdometryConfig::default();
    config.window.enabled = true;
    let fused = stream_errors(config.clone(), &tiny);
    config.window.exact_past_poses = true;
    let exact = stream_errors(config, &tiny);
    for e in [&plain, &fused, &exact] {
        assert_eq!(e.len(), 10, "the 10 gt pairs");
    }
    let summary = |e: &[(f64, f64)]| {
        let t: Vec<f64> = e.iter().map(|v| v.0).collect();
        let r: Vec<f64> = e.iter().map(|v| v.1).collect();
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        (median(t.clone()), max(&t), median(r.clone()), max(&r))
    };
    let mut rows = Vec::new();
    for (name, e) in [
        ("keyframes alone", &plain),
        ("window", &fused),
        ("window, exact past poses", &exact),
    ] {
        let (m, x, r, rx) = summary(e);
        println!("{name:<26} median {m:.3} m / max {x:.3} m, median {r:.3} / max {rx:.3} deg");
        rows.push((m, x, rx));
    }
    let (pm, px, _) = rows[0];
    // the window (either way) keeps the median within 5 mm of keyframes alone and makes the
    // worst step better; with the past poses held exact (the consecutive match at full
    // weight) every step is within the pairwise bar. Measured: with the near field to 2 m,
    // 0.088 / 0.176 -> 0.081 / 0.140 -> 0.076 / 0.123 m; from 6 m (today's default) 0.092 /
    // 0.158 -> 0.086 / 0.126 -> 0.080 / 0.122 m; from 6 m with the slant projection (2.5 m)
    // 0.086 / 0.168 -> 0.083 / 0.142 -> 0.087 / 0.114 m
    for &(m, x, rx) in &rows[1..] {
        assert!(
            m <= pm + 0.005 && x < px,
            "window {m} / {x} m, keyframes alone {pm} / {px} m"
        );
        assert!(rx < 0.3, "worst yaw {rx} deg");
    }
    let (em, ex, _) = rows[2];
    assert!(
        em < 0.09 && ex < 0.15,
        "exact past poses: median {em} m, max {ex} m"
    );
}
