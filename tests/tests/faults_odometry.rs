//! Defects of issue 15 at the odometry level: a scan stream altered the way sensors fail,
//! and what the odometry must do about it (never stuck, never confidently wrong).
//!
//! - an abrupt pivot (the world turned 180 degrees between two scans) must not leave a stale
//!   implausible velocity: every later scan is processed and tracked again (defect 1);
//! - a saturated scan (every bin 255) must cost one frame: it is flagged, its step is the
//!   prediction with a covariance that covers the error, and it never becomes a keyframe
//!   (defect 3);
//! - a frozen sensor (identical power under new timestamps) is flagged, not read as a
//!   standstill with a normal covariance (defect 4);
//! - a real scan paired with itself rotated by 30, 90 or 180 degrees: the dense and the
//!   keypoint odometry give the rotation, or a covariance consistent with their error
//!   (defect 5).
//!
//! `cargo test -p radar-tests --test faults_odometry -- --nocapture` prints the per-frame
//! figures.

use nalgebra::Vector3;
use radar_io::{pose_to_xyyaw, PolarScan, Pose2, RelativePose};
use radar_keypoints::{KeypointOdometry, KeypointOdometryConfig};
use radar_odom::{
    mahalanobis_squared, DenseOdometry, DenseOdometryConfig, FrameHealth, HealthReason, Verdict,
};
use radar_sim::{SimConfig, Simulator};

/// chi2(3) at 99 %.
const CHI2_3_99: f64 = 11.345;

/// A short simulated drive: its scans and the gt `T_{k-1,k}`.
fn drive(seconds: f64, seed: u64) -> (Vec<PolarScan>, Vec<RelativePose>) {
    drive_at(SimConfig::quick(seconds, seed, 3.0))
}

fn drive_at(config: SimConfig) -> (Vec<PolarScan>, Vec<RelativePose>) {
    let sim = Simulator::new(config).unwrap();
    let scans = sim
        .scans_parallel(0..sim.len())
        .into_iter()
        .map(|s| s.scan)
        .collect();
    (scans, sim.ground_truth())
}

/// `scan` as seen by a sensor yawed by `rows` azimuth steps (positive = right turn): row i
/// shows what row i + rows showed (timestamps and encoders stay).
fn turned(scan: &PolarScan, rows: usize) -> PolarScan {
    let mut out = scan.clone();
    let (n, b) = (scan.rows(), scan.bins);
    for i in 0..n {
        let src = (i + rows) % n;
        out.power[i * b..(i + 1) * b].copy_from_slice(&scan.power[src * b..(src + 1) * b]);
    }
    out
}

/// One frame's outcome: the estimate (or the error message) and its health.
struct Frame {
    estimate: Result<RelativePose, String>,
    health: Option<FrameHealth>,
}

fn dense(scans: &[PolarScan]) -> Vec<Frame> {
    let mut odo = DenseOdometry::new(DenseOdometryConfig::default()).unwrap();
    scans
        .iter()
        .filter_map(|s| match odo.process(s) {
            Ok(None) => None,
            Ok(Some(r)) => Some(Frame {
                estimate: Ok(r),
                health: odo.last_health(),
            }),
            Err(e) => Some(Frame {
                estimate: Err(e.to_string()),
                health: None,
            }),
        })
        .collect()
}

/// Error `(translation m, yaw deg, d^2)` of an estimate against the truth.
fn error(est: &RelativePose, truth: &Pose2) -> (f64, f64, f64) {
    let (e, t) = (pose_to_xyyaw(&est.pose), pose_to_xyyaw(truth));
    let dyaw = (e[2] - t[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    let v = Vector3::new(e[0] - t[0], e[1] - t[1], dyaw);
    let d2 = est
        .covariance
        .and_then(|c| mahalanobis_squared(&v, &c))
        .unwrap_or(f64::NAN);
    (v.xy().norm(), dyaw.to_degrees(), d2)
}

#[test]
fn an_abrupt_pivot_never_leaves_the_odometry_stuck() {
    // a slow platform (2 m/s) pivoting on the spot, as the skid-steer robot of the issue: at
    // speed, turning the recorded rows would also turn the sweep's timing
    let mut config = SimConfig::quick(25.0, 7, 3.0);
    config.route.cruise_speed_mps = 2.0;
    let (mut scans, mut gt) = drive_at(config);
    let n = scans[0].rows();
    let (k, rows) = (40, n / 2); // 180 degrees between scans 39 and 40
    let psi = rows as f64 * std::f64::consts::TAU / n as f64;
    for s in &mut scans[k..] {
        *s = turned(s, rows);
    }
    // frames from k on are the old ones turned by psi: T' = R(-psi) T R(psi), and the
    // pivot step itself is T_{k-1,k} R(psi)
    let r = Pose2::new(nalgebra::Vector2::zeros(), psi);
    gt[k - 1].pose *= r;
    for g in &mut gt[k..] {
        g.pose = r.inverse() * g.pose * r;
    }
    let frames = dense(&scans);
    assert_eq!(frames.len(), gt.len());
    let failed: Vec<_> = frames
        .iter()
        .enumerate()
        .filter_map(|(i, f)| f.estimate.as_ref().err().map(|e| (i, e.clone())))
        .collect();
    assert!(failed.is_empty(), "frames refused: {failed:?}");
    let mut after = Vec::new();
    for (i, (f, g)) in frames.iter().zip(&gt).enumerate() {
        let (t, yaw, d2) = error(f.estimate.as_ref().unwrap(), &g.pose);
        if (k - 2..k + 4).contains(&i) {
            println!("frame {i}: {t:.3} m {yaw:.2} deg d2 {d2:.1} {:?}", f.health);
        }
        if i > k {
            after.push(t);
        }
    }
    // the pivot step itself is recovered or honestly uncertain
    let (t, yaw, d2) = error(frames[k - 1].estimate.as_ref().unwrap(), &gt[k - 1].pose);
    assert!(
        (t < 0.5 && yaw.abs() < 2.0) || d2 < CHI2_3_99,
        "pivot frame: {t} m {yaw} deg d2 {d2}"
    );
    assert_ne!(frames[k - 1].health, Some(FrameHealth::OK));
    // and tracking resumes: the frames after it are as good as a normal drive's
    after.sort_by(f64::total_cmp);
    let median = after[after.len() / 2];
    println!(
        "after the pivot: median {median:.3} m, worst {:.3} m",
        after[after.len() - 1]
    );
    assert!(median < 0.15, "median error after the pivot {median} m");
}

#[test]
fn a_saturated_scan_costs_one_frame_and_never_becomes_a_keyframe() {
    let (mut scans, gt) = drive(25.0, 11);
    let k = 40;
    scans[k].power.fill(255);
    let frames = dense(&scans);
    assert_eq!(frames.len(), gt.len());
    let mut worst_other = 0.0f64;
    let mut end = Pose2::identity();
    let mut end_gt = Pose2::identity();
    for (i, (f, g)) in frames.iter().zip(&gt).enumerate() {
        let est = f.estimate.as_ref().expect("every scan is processed");
        end *= est.pose;
        end_gt *= g.pose;
        let (t, yaw, d2) = error(est, &g.pose);
        if i + 1 == k {
            // frame k-1 -> k: the saturated scan, predicted
            println!(
                "saturated frame: {t:.3} m {yaw:.2} deg d2 {d2:.2} {:?}",
                f.health
            );
            assert_eq!(f.health, Some(FrameHealth::failed(HealthReason::Saturated)));
            assert!(
                d2 < CHI2_3_99,
                "the prediction's covariance covers its error"
            );
        } else {
            assert_ne!(
                f.health.map(|h| h.verdict),
                Some(Verdict::Failed),
                "frame {i}"
            );
            worst_other = worst_other.max(t);
        }
    }
    let drift = (end_gt.inverse() * end).translation.vector.norm();
    let length: f64 = gt.iter().map(|g| g.pose.translation.vector.norm()).sum();
    println!(
        "worst other frame {worst_other:.3} m, end-point error {drift:.2} m over {length:.0} m"
    );
    assert!(
        worst_other < 0.5,
        "frames after the saturated scan: {worst_other} m"
    );
    assert!(
        drift < 0.03 * length,
        "end-point error {drift} m over {length} m"
    );
}

#[test]
fn a_frozen_sensor_is_flagged_with_an_honest_covariance() {
    let (mut scans, gt) = drive(25.0, 13);
    let k = 40;
    for j in k + 1..k + 6 {
        scans[j].power = scans[k].power.clone();
    }
    let frames = dense(&scans);
    let mut after = Vec::new();
    for (i, (f, g)) in frames.iter().zip(&gt).enumerate() {
        let est = f.estimate.as_ref().expect("every scan is processed");
        let (t, yaw, d2) = error(est, &g.pose);
        if (k..k + 5).contains(&i) {
            println!("frame {i}: {t:.3} m {yaw:.2} deg d2 {d2:.2} {:?}", f.health);
            assert_eq!(
                f.health,
                Some(FrameHealth::failed(HealthReason::Frozen)),
                "frame {i}"
            );
            assert!(d2 < CHI2_3_99, "frame {i}: d2 {d2}");
        } else if i > k + 5 {
            after.push(t);
        }
    }
    after.sort_by(f64::total_cmp);
    let median = after[after.len() / 2];
    println!(
        "after the freeze: median {median:.3} m, worst {:.3} m",
        after[after.len() - 1]
    );
    assert!(median < 0.15, "median error after the freeze {median} m");
    // the first live scan after the freeze (bridged over the frozen ones, ~10 m back) is
    // right or honestly uncertain
    let (t, _, d2) = error(frames[k + 5].estimate.as_ref().unwrap(), &gt[k + 5].pose);
    assert!(
        t < 0.5 || d2 < CHI2_3_99,
        "first frame after the freeze: {t} m d2 {d2}"
    );
}

/// The first two scans of the real tiny set, if present.
fn real_scan() -> Option<PolarScan> {
    let tiny = radar_io::test_data::oxford_tiny()?;
    let ds = radar_io::dataset::Dataset::open(&tiny).ok()?;
    ds.read_scan(0).ok()
}

/// `scan` turned by `deg` (a multiple of the azimuth step) with timestamps 250 ms later.
fn rotated_pair(scan: &PolarScan, deg: f64) -> (PolarScan, Pose2) {
    let n = scan.rows();
    let rows = (deg / 360.0 * n as f64).round() as usize % n;
    let mut b = turned(scan, rows);
    for t in &mut b.timestamps {
        *t += 250_000;
    }
    let psi = rows as f64 * std::f64::consts::TAU / n as f64;
    (b, Pose2::new(nalgebra::Vector2::zeros(), psi))
}

#[test]
fn a_real_scan_rotated_about_the_sensor_is_never_confidently_wrong() {
    let Some(a) = real_scan() else {
        return;
    };
    for deg in [5.0, 30.0, 90.0, 180.0, 270.0] {
        let (b, truth) = rotated_pair(&a, deg);
        let mut d = DenseOdometry::new(DenseOdometryConfig::default()).unwrap();
        d.process(&a).unwrap();
        let est = d.process(&b).unwrap().unwrap();
        let (t, yaw, d2) = error(&est, &truth);
        println!(
            "dense {deg:>5} deg: {t:.3} m {yaw:.2} deg d2 {d2:.2} {:?}",
            d.last_health()
        );
        assert!(
            (t < 0.3 && yaw.abs() < 1.0) || d2 < CHI2_3_99,
            "dense at {deg} deg: {t} m {yaw} deg d2 {d2}"
        );
        let mut kp = KeypointOdometry::new(KeypointOdometryConfig::default()).unwrap();
        kp.process(&a).unwrap();
        let est = kp.process(&b).unwrap().unwrap();
        let (t, yaw, d2) = error(&est, &truth);
        println!(
            "keypoints {deg:>5} deg: {t:.3} m {yaw:.2} deg d2 {d2:.2} {:?}",
            kp.stats()
        );
        assert!(
            (t < 0.3 && yaw.abs() < 1.0) || d2 < CHI2_3_99,
            "keypoints at {deg} deg: {t} m {yaw} deg d2 {d2}"
        );
    }
}
