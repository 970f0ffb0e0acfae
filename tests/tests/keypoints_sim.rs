//! radar-keypoints on simulated drives (radar-sim): keypoint odometry drift with the classical
//! front end, and place recognition with the ring-sector embedding (+ metric verification).

use radar_io::se2::compose;
use radar_io::Pose2;
use radar_keypoints::{
    place_embedding, KeypointOdometry, KeypointOdometryConfig, LoopCloser, LoopClosureConfig,
    RingSectorConfig,
};
use radar_sim::{SimConfig, Simulator};

/// Runs keypoint odometry over a simulation; returns (gt poses, estimated poses, failures).
fn odometry(sim: &Simulator) -> (Vec<Pose2>, Vec<Pose2>, usize) {
    let mut odo = KeypointOdometry::new(KeypointOdometryConfig::default()).unwrap();
    let mut rel = Vec::new();
    for s in sim.iter() {
        if let Some(r) = odo.process(&s.scan).unwrap() {
            rel.push(r);
        }
    }
    let gt = compose(&sim.ground_truth());
    let est = compose(&rel);
    (gt, est, odo.stats().failures)
}

fn drift(gt: &[Pose2], est: &[Pose2], lengths: Vec<f64>) -> radar_eval::DriftAverage {
    let opts = radar_eval::DriftOptions {
        lengths_m: lengths,
        ..Default::default()
    };
    radar_eval::kitti_drift(gt, est, &opts)
        .unwrap()
        .pooled
        .expect("segments")
}

#[test]
fn keypoint_odometry_tracks_a_short_simulated_drive_with_traffic() {
    let sim = Simulator::new(SimConfig::quick(20.0, 3, 4.0)).unwrap();
    let t0 = std::time::Instant::now();
    let (gt, est, failures) = odometry(&sim);
    eprintln!("{} scans in {:.2} s", gt.len(), t0.elapsed().as_secs_f64());
    assert_eq!(gt.len(), est.len());
    let ate = radar_eval::ate(&gt, &est).unwrap();
    let d = drift(&gt, &est, vec![25.0, 50.0, 100.0]);
    eprintln!(
        "short drive: ATE {:.3} m, drift {:.2} % / {:.3} deg/100 m over {} segments, {failures} failures",
        ate.translation_m.rmse,
        d.translation_pct,
        d.rotation_deg_per_m * 100.0,
        d.count
    );
    assert_eq!(failures, 0);
    assert!(d.translation_pct < 3.0, "drift {:.2} %", d.translation_pct);
}

/// Full procedural loop with revisits (same and opposite direction): odometry drift and
/// place recognition recall@1 within 5 m, candidates at least 30 s older. Heavy: --ignored.
#[test]
#[ignore]
fn full_loop_drift_and_place_recognition() {
    let sim = Simulator::new(SimConfig::quick(300.0, 5, 4.0)).unwrap();
    let t0 = std::time::Instant::now();
    let (gt, est, failures) = odometry(&sim);
    let secs = t0.elapsed().as_secs_f64();
    let d = drift(&gt, &est, (1..=8).map(|i| i as f64 * 100.0).collect());
    eprintln!(
        "loop: {} scans, {:.0} m, odometry {:.2} % / {:.3} deg/100 m ({} segments), {failures} failures, {:.1} scans/s incl. simulation",
        gt.len(),
        radar_eval::drift::path_distances(&gt).last().unwrap(),
        d.translation_pct,
        d.rotation_deg_per_m * 100.0,
        d.count,
        gt.len() as f64 / secs
    );
    // Place recognition, the default embedding beside the earlier one (thresholds on each
    // one's own cosine scale).
    let scans: Vec<_> = sim.iter().collect();
    let stamps: Vec<i64> = scans.iter().map(|s| s.scan.mid_timestamp()).collect();
    let positions: Vec<_> = scans.iter().map(|s| s.pose.translation.vector).collect();
    let mut closer = LoopCloser::new(LoopClosureConfig::default()).unwrap();
    let mut frames = std::collections::HashMap::new();
    let opts = radar_eval::PlaceRecognitionOptions::default();
    for (name, cfg, thresholds) in [
        (
            "ring-normalised",
            RingSectorConfig::default(),
            [-1.0f32, 0.9, 0.91, 0.92, 0.93],
        ),
        (
            "legacy",
            RingSectorConfig::LEGACY,
            [-1.0f32, 0.95, 0.97, 0.98, 0.99],
        ),
    ] {
        let emb: Vec<Vec<f32>> = scans
            .iter()
            .map(|s| place_embedding(&s.scan, &cfg).unwrap())
            .collect();
        let mut top: Vec<(usize, Option<(usize, f32)>)> = Vec::new();
        for q in 0..scans.len() {
            let best = (0..q)
                .filter(|&c| stamps[q] - stamps[c] >= 30_000_000)
                .map(|c| {
                    (
                        c,
                        emb[q].iter().zip(&emb[c]).map(|(a, b)| a * b).sum::<f32>(),
                    )
                })
                .max_by(|a, b| a.1.total_cmp(&b.1));
            top.push((q, best));
        }
        for threshold in thresholds {
            let queries: Vec<_> = top
                .iter()
                .map(|&(q, b)| radar_eval::PlaceQuery {
                    query: q,
                    matched: b.filter(|x| x.1 >= threshold).map(|x| x.0),
                })
                .collect();
            let r = radar_eval::place_recognition(&positions, &stamps, &queries, &opts).unwrap();
            eprintln!("{name} embedding, threshold {threshold}: {r:?}");
        }
        // With metric verification of the top-1 candidate.
        let mut verified = Vec::new();
        for &(q, b) in &top {
            let matched = b.and_then(|(c, _)| {
                let fq = frames
                    .entry(q)
                    .or_insert_with(|| closer.frame(&scans[q].scan).unwrap())
                    .clone();
                let fc = frames
                    .entry(c)
                    .or_insert_with(|| closer.frame(&scans[c].scan).unwrap())
                    .clone();
                closer.register_frames(&fc, &fq, None).ok().map(|_| c)
            });
            verified.push(radar_eval::PlaceQuery { query: q, matched });
        }
        let r = radar_eval::place_recognition(&positions, &stamps, &verified, &opts).unwrap();
        eprintln!("{name} embedding, verified top-1: {r:?}");
    }
}

#[test]
#[ignore]
fn diag_per_frame() {
    let sim = Simulator::new(SimConfig::quick(20.0, 3, 4.0)).unwrap();
    let gt = sim.ground_truth();
    let mut odo = KeypointOdometry::new(KeypointOdometryConfig::default()).unwrap();
    let mut k = 0;
    for s in sim.iter() {
        if let Some(r) = odo.process(&s.scan).unwrap() {
            let g = radar_io::se2::pose_to_xyyaw(&gt[k].pose);
            let e = radar_io::se2::pose_to_xyyaw(&r.pose);
            eprintln!(
                "{k}: gt {:+.3} {:+.3} {:+.3}deg err {:+.3} {:+.3} {:+.3}deg q {:?}",
                g[0],
                g[1],
                g[2].to_degrees(),
                e[0] - g[0],
                e[1] - g[1],
                (e[2] - g[2]).to_degrees(),
                odo.last_quality().map(|q| (q.inliers, q.residual_m))
            );
            k += 1;
        }
    }
}

/// Per-frame forward scale and mean yaw error (deg/frame, positive = estimate turns right
/// more than the truth) of `est` against `gt`, matched by source timestamp.
fn bias(gt: &[radar_io::RelativePose], est: &[radar_io::RelativePose]) -> (f64, f64, f64, f64) {
    let (mut num, mut den, mut yaw, mut n) = (0.0, 0.0, 0.0, 0.0);
    // Least-squares line yaw error = a + b * gt yaw (deg/frame): constant bias a, scale b.
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for e in est {
        let Some(g) = gt.iter().find(|g| g.source_timestamp == e.source_timestamp) else {
            continue;
        };
        let gv = g.pose.translation.vector;
        if gv.norm() > 0.5 {
            num += e.pose.translation.vector.dot(&gv) / gv.norm();
            den += gv.norm();
        }
        let err = (e.pose.rotation * g.pose.rotation.inverse())
            .angle()
            .to_degrees();
        let x = g.pose.rotation.angle().to_degrees();
        yaw += err;
        sx += x;
        sy += err;
        sxx += x * x;
        sxy += x * err;
        n += 1.0;
    }
    let slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    let intercept = (sy - slope * sx) / n;
    (num / den, yaw / n, intercept, slope)
}

/// Drift of keypoint odometry with and without motion compensation beside the dense matcher
/// (classical mask + motion compensation) on the same 100 s simulated drive with traffic.
/// Heavy: --ignored (`cargo test --release -p radar-tests --test keypoints_sim -- --ignored
/// drift_beside_dense --nocapture`). Environment: `KP_DRIFT_SECS` (default 100),
/// `KP_DRIFT_SEED` (default 3), `KP_DRIFT_TRAFFIC` (vehicles in range, default 4),
/// `KP_DRIFT_CLEAN` (no sensor artefacts),
/// `KP_DRIFT_ONLY` (run only the keypoint variants whose name contains it), `KP_DRIFT_DENSE`
/// (also run the dense matcher).
#[test]
#[ignore]
fn drift_beside_dense_on_a_100_s_drive() {
    use radar_eval::{evaluate, match_to_ground_truth, EvalOptions};
    let seconds: f64 = std::env::var("KP_DRIFT_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100.0);
    let traffic: f64 = std::env::var("KP_DRIFT_TRAFFIC")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4.0);
    let seed: u64 = std::env::var("KP_DRIFT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let mut config = SimConfig::quick(seconds, seed, traffic);
    if std::env::var("KP_DRIFT_CLEAN").is_ok() {
        config.artefacts = radar_sim::config::ArtefactConfig::clean();
    }
    let sim = Simulator::new(config).unwrap();
    let scans = sim.scans_parallel(0..sim.len());
    let gt = sim.ground_truth();
    let mean_abs_yaw = gt
        .iter()
        .map(|r| r.pose.rotation.angle().abs().to_degrees())
        .sum::<f64>()
        / gt.len() as f64;
    let mean_yaw = gt
        .iter()
        .map(|r| r.pose.rotation.angle().to_degrees())
        .sum::<f64>()
        / gt.len() as f64;
    eprintln!(
        "{} scans, mean |yaw| {mean_abs_yaw:.3} deg/frame, mean yaw {mean_yaw:+.3}",
        scans.len()
    );
    eprintln!(
        "method | drift % | deg/100 m | ATE m | forward scale | yaw bias deg/frame | ms/frame"
    );
    let report = |name: &str, est: &[radar_io::RelativePose], secs: f64| {
        let m = match_to_ground_truth(&gt, est);
        let r = evaluate(&m.sequences, &EvalOptions::default()).unwrap();
        let (scale, yaw, a, b) = bias(&gt, est);
        let d = r.drift.pooled;
        eprintln!(
            "{name} | {} | {} | {:.3} | {scale:.5} | {yaw:+.4} ({a:+.4} {b:+.4} x gt yaw) | {:.1}",
            d.map_or("n/a".into(), |d| format!("{:.3}", d.translation_pct)),
            d.map_or("n/a".into(), |d| format!("{:.3}", d.rotation_deg_per_100m)),
            r.ate_rmse_m,
            1e3 * secs / est.len().max(1) as f64
        );
    };
    let only: Option<String> = std::env::var("KP_DRIFT_ONLY").ok();
    for (name, compensate) in [("keypoints + motion comp.", true), ("keypoints", false)] {
        if only.as_deref().is_some_and(|o| !name.contains(o)) {
            continue;
        }
        let mut odo = KeypointOdometry::new(KeypointOdometryConfig {
            motion_compensation: compensate,
            ..Default::default()
        })
        .unwrap();
        let (est, secs) = timed(&scans, |s| odo.process(s).unwrap());
        report(name, &est, secs);
    }
    if std::env::var("KP_DRIFT_DENSE").is_ok() {
        let mut odo = radar_odom::DenseOdometry::new(radar_odom::DenseOdometryConfig {
            motion_compensation: Some(Default::default()),
            ..Default::default()
        })
        .unwrap();
        let (est, secs) = timed(&scans, |s| odo.process(s).unwrap());
        report("dense classical + motion comp.", &est, secs);
    }
}

/// Runs `odometry` over the scans: its estimates and the seconds it took.
fn timed(
    scans: &[radar_sim::SimScan],
    mut odometry: impl FnMut(&radar_io::PolarScan) -> Option<radar_io::RelativePose>,
) -> (Vec<radar_io::RelativePose>, f64) {
    let t0 = std::time::Instant::now();
    let est = scans.iter().filter_map(|s| odometry(&s.scan)).collect();
    (est, t0.elapsed().as_secs_f64())
}
