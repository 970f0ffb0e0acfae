//! The gt reader and SE(2) composition on the real Oxford ground truth.

use radar_io::gt::{chain_breaks, read_odometry_csv, write_odometry_csv};
use radar_io::se2::{compose, path_length, pose_to_xyyaw};
use radar_io::test_data::oxford_root;

#[test]
fn tiny_gt_has_2249_chained_rows_and_pairs_csv_matches_rows_128_to_137() {
    let Some(root) = oxford_root() else { return };
    let gt = read_odometry_csv(root.join("tiny/gt/radar_odometry.csv")).unwrap();
    assert_eq!(gt.len(), 2249);
    assert!(chain_breaks(&gt).is_empty());
    assert!(gt.iter().all(|r| r.covariance.is_none()));

    let pairs = std::fs::read_to_string(root.join("tiny/gt/pairs.csv")).unwrap();
    let pairs: Vec<Vec<&str>> = pairs
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(pairs.len(), 10);
    for (k, p) in pairs.iter().enumerate() {
        let row = &gt[128 + k];
        let ts = |s: &str| s.trim_end_matches(".png").parse::<i64>().unwrap();
        assert_eq!(row.source_radar_timestamp, ts(p[0]), "pair {k}");
        assert_eq!(row.destination_radar_timestamp, ts(p[1]), "pair {k}");
        let [x, y, yaw] = pose_to_xyyaw(&row.pose);
        let want: Vec<f64> = p[2..5].iter().map(|s| s.parse().unwrap()).collect();
        assert!((x - want[0]).abs() < 1e-15 && (y - want[1]).abs() < 1e-15);
        assert!((yaw - want[2]).abs() < 1e-15, "{yaw} {}", want[2]);
    }
    // the 10 pairs of the 11 PNGs: 19.41 m, ending at (19.39, -0.71, -0.034) in scan 0's frame
    let path = compose(&gt[128..138]);
    assert_eq!(path.len(), 11);
    assert!(
        (path_length(&path) - 19.41).abs() < 0.005,
        "{}",
        path_length(&path)
    );
    let [x, y, yaw] = pose_to_xyyaw(path.last().unwrap());
    assert!(
        (x - 19.39).abs() < 0.005 && (y + 0.71).abs() < 0.005,
        "{x} {y}"
    );
    assert!((yaw + 0.034).abs() < 0.0005, "{yaw}");
}

#[test]
fn full_seq_1_composes_to_9024_6_m_and_closes_the_loop() {
    let Some(root) = oxford_root() else { return };
    let gt = read_odometry_csv(root.join("full_seq_1/gt/radar_odometry.csv")).unwrap();
    assert_eq!(gt.len(), 8865);
    assert!(chain_breaks(&gt).is_empty());
    let path = compose(&gt);
    let len = path_length(&path);
    assert!((len - 9024.6).abs() < 0.05, "{len}");
    // README: end pose 1.55 m from the start, heading difference 3.5 deg
    let [x, y, yaw] = pose_to_xyyaw(path.last().unwrap());
    assert!(((x * x + y * y).sqrt() - 1.55).abs() < 0.01, "{x} {y}");
    assert!((yaw.abs().to_degrees() - 3.5).abs() < 0.05, "{yaw}");
}

#[test]
fn rewriting_the_gt_reads_back_the_same_poses() {
    let Some(root) = oxford_root() else { return };
    let gt = read_odometry_csv(root.join("tiny/gt/radar_odometry.csv")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("odometry.csv");
    write_odometry_csv(&out, &gt, false).unwrap();
    let back = read_odometry_csv(&out).unwrap();
    for (a, b) in gt.iter().zip(&back) {
        assert_eq!(a.source_radar_timestamp, b.source_radar_timestamp);
        assert_eq!(a.destination_timestamp, b.destination_timestamp);
        let (u, v) = (pose_to_xyyaw(&a.pose), pose_to_xyyaw(&b.pose));
        assert!((0..3).all(|k| (u[k] - v[k]).abs() <= 1e-15));
    }
    assert_eq!(back.len(), gt.len());
}
