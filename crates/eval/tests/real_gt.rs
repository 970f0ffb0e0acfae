//! The metrics on the real Oxford ground truth (full_seq_1: 8865 relative poses, 9 km),
//! against an independent numpy implementation of the KITTI devkit (scripts/kitti_reference.py).

use radar_eval::*;
use radar_io::se2::{pose_from_xyyaw, pose_to_xyyaw};
use radar_io::RelativePose;

fn full_seq_gt() -> Option<Vec<RelativePose>> {
    let root = radar_io::test_data::oxford_root()?;
    Some(radar_io::gt::read_odometry_csv(root.join("full_seq_1/gt/radar_odometry.csv")).unwrap())
}

/// The deterministic perturbation of scripts/kitti_reference.py.
fn perturbed(gt: &[RelativePose]) -> Vec<RelativePose> {
    gt.iter()
        .enumerate()
        .map(|(k, r)| {
            let [x, y, yaw] = pose_to_xyyaw(&r.pose);
            let k = k as f64;
            RelativePose {
                pose: pose_from_xyyaw(
                    1.01 * x,
                    y + 0.002 * (0.1 * k).cos(),
                    yaw + 0.0003 * (0.05 * k).sin(),
                ),
                ..*r
            }
        })
        .collect()
}

#[test]
fn full_sequence_matches_the_numpy_devkit() {
    let Some(gt) = full_seq_gt() else { return };
    let est = perturbed(&gt);
    let m = match_to_ground_truth(&gt, &est);
    assert_eq!(m.unmatched_estimates, 0);
    assert_eq!(m.sequences.len(), 1);
    assert_eq!(m.sequences[0].frames(), gt.len() + 1);
    let report = evaluate(&m.sequences, &EvalOptions::default()).unwrap();
    let pooled = report.drift.pooled.unwrap();
    // python crates/eval/scripts/kitti_reference.py .../full_seq_1/gt/radar_odometry.csv
    assert_eq!(report.drift.segments, 16998);
    assert!(
        (pooled.translation_pct - 0.785103934451).abs() < 1e-9,
        "{pooled:?}"
    );
    assert!(
        (pooled.rotation_deg_per_100m - 0.101095808831).abs() < 1e-9,
        "{pooled:?}"
    );
    assert!(
        (report.ate_rmse_m - 4.807275009543).abs() < 1e-8,
        "{}",
        report.ate_rmse_m
    );
    // one sequence: pooled == mean of sequences
    let mean = report.drift.mean_of_sequences.unwrap();
    assert!((mean.translation_pct - pooled.translation_pct).abs() < 1e-12);
    // 9.02 km (the dataset's INFO)
    assert!(
        (report.path_length_m - 9020.0).abs() < 30.0,
        "{}",
        report.path_length_m
    );

    // the ground truth against itself
    let m = match_to_ground_truth(&gt, &gt);
    let report = evaluate(&m.sequences, &EvalOptions::default()).unwrap();
    assert!(report.drift.pooled.unwrap().translation_pct < 1e-9);
    assert!(report.ate_rmse_m < 1e-6);
}

#[test]
fn tiny_estimate_over_ten_pairs_is_matched_inside_the_long_gt() {
    let Some(root) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let gt = radar_io::gt::read_odometry_csv(root.join("gt/radar_odometry.csv")).unwrap();
    // the 10 pairs of the 11 PNGs are gt rows 128..138
    let est: Vec<RelativePose> = gt[128..138].to_vec();
    let m = match_to_ground_truth(&gt, &est);
    assert_eq!(m.sequences.len(), 1);
    assert_eq!(m.sequences[0].frames(), 11);
    let report = evaluate(&m.sequences, &EvalOptions::default()).unwrap();
    assert!(report.drift.pooled.is_none()); // 24 m: no 100 m segment
    assert_eq!(report.rpe.frames, 10);
    assert!(report.rpe.translation_m.unwrap().max < 1e-12);
}
