//! The embeddable pipeline on a simulated drive with revisits: loop closures must be found,
//! be correct against the ground truth, and reduce the ATE. (Determinism is tested on the
//! CLI's outputs and with synthetic front ends in the crate.)

use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::Pose2;
use radar_slam::{Slam, SlamConfig, SlamResult};

/// Two laps of a small procedural block (about 700 m, 680 scans), shortened range bins.
fn two_laps(dir: &std::path::Path) -> Dataset {
    let mut config = radar_sim::SimConfig::quick(170.0, 1, 4.0);
    config.route.block_size_m = [40.0, 50.0];
    config.sensor.bins = 1600;
    radar_sim::simulate(&config, dir).unwrap();
    Dataset::open(dir).unwrap()
}

fn run(dataset: &Dataset) -> SlamResult {
    let mut slam = Slam::new(SlamConfig::default()).unwrap();
    for (_, scan) in dataset.stream(StreamOptions::default()) {
        slam.process(scan.unwrap()).unwrap();
    }
    slam.finish().unwrap()
}

fn ate(gt: &[Pose2], est: &[Pose2]) -> f64 {
    radar_eval::ate(gt, est).unwrap().translation_m.rmse
}

#[test]
fn loop_closures_on_revisits_are_correct_and_reduce_the_ate() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = two_laps(tmp.path());
    let result = run(&dataset);
    let gt = dataset.gt_trajectory();
    assert_eq!(gt.len(), result.trajectory.len());
    let gt_poses: Vec<Pose2> = gt.iter().map(|p| p.pose).collect();
    let by_ts: std::collections::HashMap<i64, Pose2> =
        gt.iter().map(|p| (p.radar_timestamp, p.pose)).collect();

    assert!(
        result.loop_closures.len() >= 10,
        "{} loop closures: {:?}",
        result.loop_closures.len(),
        result.stats
    );
    for c in &result.loop_closures {
        let truth = by_ts[&c.match_radar_timestamp].inverse() * by_ts[&c.query_radar_timestamp];
        let err = truth.inverse() * c.pose;
        // A false closure is off by metres or tens of degrees; a weak true one (inlier weight
        // ~0.74) on this block was measured 0.39 m / 2.05 deg off, so the bar is 1 m / 3 deg.
        assert!(
            err.translation.vector.norm() < 1.0 && err.rotation.angle().abs() < 3f64.to_radians(),
            "false loop closure accepted: {c:?} (truth {truth:?})"
        );
    }
    let odometry: Vec<Pose2> = result.odometry_trajectory.iter().map(|p| p.pose).collect();
    let optimised: Vec<Pose2> = result.trajectory.iter().map(|p| p.pose).collect();
    let (before, after) = (ate(&gt_poses, &odometry), ate(&gt_poses, &optimised));
    eprintln!(
        "{} closures, ATE odometry {before:.3} m -> optimised {after:.3} m",
        result.loop_closures.len()
    );
    // frame-to-keyframe odometry already keeps this drive within ~0.4 m (it was ~2 m matching
    // consecutive scans, when the bar was a halving); the closures must still cut it
    assert!(after < before * 0.9, "ATE {before} -> {after}");
    assert!(after < 0.6, "ATE after loop closure {after} m");
}
