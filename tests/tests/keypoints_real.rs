//! radar-keypoints on the real Oxford tiny scans: consecutive pairs against gt, any-rotation
//! loop closure on synthetically rotated and shifted copies, and keypoint odometry.

use std::path::Path;

use radar_io::{PolarScan, Pose2};
use radar_keypoints::{
    place_embedding, register_any_rotation, KeypointOdometry, KeypointOdometryConfig,
    RingSectorConfig, RingSectorDescriptor,
};

/// (later png, earlier png, x, y, yaw) rows of `gt/pairs.csv`.
fn pairs(tiny: &Path) -> Vec<(String, String, [f64; 3])> {
    let text = std::fs::read_to_string(tiny.join("gt/pairs.csv")).expect("pairs.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().expect("number");
            (f[0].to_string(), f[1].to_string(), [n(2), n(3), n(4)])
        })
        .collect()
}

fn scan(tiny: &Path, name: &str) -> PolarScan {
    PolarScan::read_png(tiny.join("radar").join(name)).expect("scan")
}

/// Error (metres, degrees) of an estimated pose against (x, y, yaw).
fn error(est: &Pose2, gt: [f64; 3]) -> (f64, f64) {
    let dt = ((est.translation.x - gt[0]).powi(2) + (est.translation.y - gt[1]).powi(2)).sqrt();
    let mut dy = est.rotation.angle() - gt[2];
    dy = (dy + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    (dt, dy.abs().to_degrees())
}

/// A copy of `a` seen from a sensor whose pose in `a`'s frame is `t_a_b`: each polar cell
/// of the new scan samples `a` (bilinear in azimuth and range) at the transformed point.
fn warp(a: &PolarScan, t_a_b: &Pose2) -> PolarScan {
    let rows = a.rows();
    let az = a.azimuths();
    let step = 2.0 * std::f64::consts::PI / rows as f64;
    let res = a.range_resolution;
    let sample = |row: f64, bin: f64| -> f64 {
        if bin < 0.0 || bin >= (a.bins - 1) as f64 {
            return 0.0;
        }
        let r0 = row.floor();
        let fr = row - r0;
        let b0 = bin.floor() as usize;
        let fb = bin - b0 as f64;
        let r0 = (r0 as i64).rem_euclid(rows as i64) as usize;
        let r1 = (r0 + 1) % rows;
        let at = |r: usize, b: usize| a.power[r * a.bins + b] as f64;
        let top = at(r0, b0) * (1.0 - fb) + at(r0, b0 + 1) * fb;
        let bottom = at(r1, b0) * (1.0 - fb) + at(r1, b0 + 1) * fb;
        top * (1.0 - fr) + bottom * fr
    };
    let mut out = a.clone();
    for (i, &phi) in az.iter().enumerate() {
        for k in 0..a.bins {
            let r = a.bin_range(k);
            let [tx, ty, yaw] = radar_io::se2::pose_to_xyyaw(t_a_b);
            let (bx, by) = (r * phi.cos(), r * phi.sin());
            let (px, py) = (
                yaw.cos() * bx - yaw.sin() * by + tx,
                yaw.sin() * bx + yaw.cos() * by + ty,
            );
            let ra = (px * px + py * py).sqrt();
            let phia = py.atan2(px).rem_euclid(2.0 * std::f64::consts::PI);
            let row = (phia - az[0]) / step;
            out.power[i * a.bins + k] = sample(row, ra / res - 0.5).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[test]
fn every_real_pair_is_within_15_cm_and_0_3_deg_of_gt() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let mut odo = KeypointOdometry::new(KeypointOdometryConfig::default()).unwrap();
    let list = pairs(&tiny);
    assert!(odo.process(&scan(&tiny, &list[0].1)).unwrap().is_none());
    let (mut worst_t, mut worst_r) = (0.0f64, 0.0f64);
    for (later, earlier, gt) in &list {
        // Independent pairs: a fresh odometry per pair (no motion prior).
        let mut pair = KeypointOdometry::new(KeypointOdometryConfig::default()).unwrap();
        assert!(pair.process(&scan(&tiny, earlier)).unwrap().is_none());
        let rel = pair.process(&scan(&tiny, later)).unwrap().unwrap();
        let (dt, dr) = error(&rel.pose, *gt);
        eprintln!(
            "{later}: {dt:.3} m, {dr:.3} deg, quality {:?}",
            pair.last_quality()
        );
        worst_t = worst_t.max(dt);
        worst_r = worst_r.max(dr);
        let cov = rel.covariance.unwrap();
        assert!(cov[(0, 0)] > 0.0 && cov[(2, 2)] > 0.0 && cov[(0, 0)] < 0.1);
    }
    eprintln!("worst pair: {worst_t:.3} m, {worst_r:.3} deg");
    assert!(worst_t < 0.15, "worst translation error {worst_t:.3} m");
    assert!(worst_r < 0.3, "worst rotation error {worst_r:.3} deg");
}

#[test]
fn chained_odometry_follows_the_tiny_sequence() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let list = pairs(&tiny);
    let mut odo = KeypointOdometry::new(KeypointOdometryConfig::default()).unwrap();
    assert!(odo.process(&scan(&tiny, &list[0].1)).unwrap().is_none());
    for (later, earlier, gt) in &list {
        let s = scan(&tiny, later);
        let rel = odo.process(&s).unwrap().unwrap();
        assert_eq!(rel.source_radar_timestamp, s.first_timestamp());
        assert_eq!(
            rel.destination_radar_timestamp,
            earlier.trim_end_matches(".png").parse::<i64>().unwrap()
        );
        assert_eq!(rel.source_timestamp, s.mid_timestamp());
        let (dt, dr) = error(&rel.pose, *gt);
        assert!(dt < 0.15 && dr < 0.3, "{later}: {dt:.3} m {dr:.3} deg");
    }
    assert_eq!(odo.stats().failures, 0);
}

#[test]
fn any_rotation_real_scan_rotated_and_shifted_is_recovered() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let a = scan(&tiny, "1547131046353776.png");
    for deg in [30.0f64, 90.0, 180.0] {
        let truth = radar_io::se2::pose_from_xyyaw(3.0, -4.0, deg.to_radians());
        let b = warp(&a, &truth);
        let m = register_any_rotation(&a, &b).unwrap();
        let (dt, dr) = error(&m.pose, [3.0, -4.0, deg.to_radians()]);
        eprintln!(
            "{deg} deg + 5 m: {dt:.3} m, {dr:.3} deg, {} inliers, weight {:.2}, residual {:.2} m",
            m.inliers, m.inlier_weight, m.residual_m
        );
        assert!(dt < 0.2 && dr < 0.5, "{deg} deg: {dt:.3} m, {dr:.3} deg");
    }
}

#[test]
fn unrelated_scan_content_is_refused_as_a_loop_closure() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let a = scan(&tiny, "1547131046353776.png");
    // The same scan with its range bins reversed: plausible radar texture, different place.
    let mut b = a.clone();
    for i in 0..b.rows() {
        b.power[i * b.bins..(i + 1) * b.bins].reverse();
    }
    let r = register_any_rotation(&a, &b);
    eprintln!("{r:?}");
    assert!(r.is_err());
}

#[test]
fn place_embedding_is_rotation_invariant_and_yaw_is_recovered() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let cfg = RingSectorConfig::default();
    let a = scan(&tiny, "1547131046353776.png");
    // 90 degrees exactly: row i of the copy holds row i + 100 of `a` (same encoders), so a
    // point at azimuth phi in the copy is at phi + 90 deg in `a`: T_a_b yaw = +90 deg.
    let mut shifted = a.clone();
    let quarter = a.rows() / 4;
    shifted.power.rotate_left(quarter * a.bins);
    let ea = place_embedding(&a, &cfg).unwrap();
    let eb = place_embedding(&shifted, &cfg).unwrap();
    let cos: f32 = ea.iter().zip(&eb).map(|(x, y)| x * y).sum();
    assert!(cos > 0.99, "same place rotated by 90 deg: cosine {cos}");
    let later = scan(&tiny, "1547131048845472.png"); // ~19 m further on
    let ec = place_embedding(&later, &cfg).unwrap();
    let cos_far: f32 = ea.iter().zip(&ec).map(|(x, y)| x * y).sum();
    assert!(cos_far < cos, "{cos_far} vs {cos}");
    let da = RingSectorDescriptor::from_scan(&a, &cfg).unwrap();
    let db = RingSectorDescriptor::from_scan(&shifted, &cfg).unwrap();
    let (yaw, score) = da.yaw_to(&db).unwrap();
    assert!(
        (yaw.to_degrees() - 90.0).abs() < 3.0,
        "yaw {}",
        yaw.to_degrees()
    );
    assert!(score > 0.9);
}
