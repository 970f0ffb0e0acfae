//! The metrics on hand-made trajectories whose answers are known in closed form.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Vector2};
use radar_eval::*;
use radar_io::{Pose2, RelativePose};

/// Relative step of `forward` metres and `yaw` radians.
fn step(forward: f64, yaw: f64) -> Pose2 {
    Pose2::new(Vector2::new(forward, 0.0), yaw)
}

fn chain(relative: &[Pose2]) -> Vec<Pose2> {
    let mut out = vec![Pose2::identity()];
    for r in relative {
        let next = out.last().unwrap() * r;
        out.push(next);
    }
    out
}

/// A winding drive: 0.75 m per frame (exact in binary, so path sums are exact), turning.
fn winding_relative(n: usize) -> Vec<Pose2> {
    (0..n)
        .map(|k| step(0.75, 0.02 * (k as f64 * 0.01).sin()))
        .collect()
}

#[test]
fn identical_trajectories_have_zero_error() {
    let rel = winding_relative(1500);
    let abs = chain(&rel);
    let drift = kitti_drift(&abs, &abs, &DriftOptions::default()).unwrap();
    let pooled = drift.pooled.unwrap();
    assert!(drift.segments > 1000);
    assert!(pooled.translation_pct.abs() < 1e-9);
    assert!(pooled.rotation_deg_per_100m.abs() < 1e-9);
    let a = ate(&abs, &abs).unwrap();
    assert!(a.translation_m.rmse < 1e-9 && a.rotation_deg.max < 1e-9);
    let r = rpe(&rel, &rel).unwrap();
    assert!(r.translation_m.unwrap().max < 1e-12 && r.rotation_deg.unwrap().max < 1e-12);
}

#[test]
fn straight_segments_follow_the_devkit_search() {
    // 0.75 m per frame: the first frame strictly beyond 100 m is 134 frames on (100.5 m).
    let abs = chain(&vec![step(0.75, 0.0); 400]);
    let dist = radar_eval::drift::path_distances(&abs);
    assert_eq!(dist[134], 100.5);
    assert_eq!(
        radar_eval::drift::last_frame_of_segment(&dist, 0, 100.0),
        Some(134)
    );
    assert_eq!(
        radar_eval::drift::last_frame_of_segment(&dist, 10, 100.0),
        Some(144)
    );
    // exactly 100 m is not enough (strictly greater, as the devkit and pyboreas)
    let abs1 = chain(&vec![step(0.5, 0.0); 400]);
    let dist1 = radar_eval::drift::path_distances(&abs1);
    assert_eq!(
        radar_eval::drift::last_frame_of_segment(&dist1, 0, 100.0),
        Some(201)
    );
    assert_eq!(
        radar_eval::drift::last_frame_of_segment(&dist1, 250, 100.0),
        None
    );
}

#[test]
fn constant_one_percent_scale_error() {
    let gt_rel = vec![step(0.75, 0.0); 1300];
    let est_rel: Vec<Pose2> = gt_rel
        .iter()
        .map(|p| step(1.01 * p.translation.x, 0.0))
        .collect();
    let (gt, est) = (chain(&gt_rel), chain(&est_rel));
    let options = DriftOptions::default();
    let drift = kitti_drift(&gt, &est, &options).unwrap();
    // each segment spans ceil-beyond distance d = 0.75 * (floor(len / 0.75) + 1); error 1 % of d
    for per_length in &drift.per_length {
        let len = per_length.length_m;
        let d = 0.75 * ((len / 0.75).floor() + 1.0);
        let expected_pct = 1.0 * d / len;
        assert!(
            (per_length.average.translation_pct - expected_pct).abs() < 1e-9,
            "{len} m: {} vs {expected_pct}",
            per_length.average.translation_pct
        );
        assert!(per_length.average.rotation_deg_per_100m.abs() < 1e-12);
    }
    // 1300 frames = 975 m: starts every 4 frames while the end is reachable
    let expected_segments: usize = options
        .lengths_m
        .iter()
        .map(|len| {
            let frames = (len / 0.75).floor() as usize + 1;
            (0..=1300).step_by(4).filter(|f| f + frames <= 1300).count()
        })
        .sum();
    assert_eq!(drift.segments, expected_segments);
    let pooled = drift.pooled.unwrap();
    assert!(pooled.translation_pct > 1.0 && pooled.translation_pct < 1.008);

    // on a winding path the translation error of each segment is 1 % of its chord
    let gt_rel = winding_relative(1500);
    let est_rel: Vec<Pose2> = gt_rel
        .iter()
        .map(|p| Pose2::from_parts((1.01 * p.translation.vector).into(), p.rotation))
        .collect();
    let (gt, est) = (chain(&gt_rel), chain(&est_rel));
    let segments = radar_eval::drift::sequence_segments(&gt, &est, &options).unwrap();
    assert!(segments.len() > 1000);
    for s in &segments {
        let chord =
            (gt[s.last_frame].translation.vector - gt[s.first_frame].translation.vector).norm();
        assert!((s.translation_error_m - 0.01 * chord).abs() < 1e-9);
        assert!(s.rotation_error_rad.abs() < 1e-9);
    }
    let pooled = kitti_drift(&gt, &est, &options).unwrap().pooled.unwrap();
    let expected =
        segments.iter().map(|s| s.translation_ratio()).sum::<f64>() / segments.len() as f64;
    assert!((pooled.translation_pct - 100.0 * expected).abs() < 1e-12);
    assert!(pooled.translation_pct < 1.008, "{pooled:?}");
}

#[test]
fn constant_yaw_bias_per_frame() {
    let bias = 0.001; // rad per frame
    let gt_rel = vec![step(0.75, 0.0); 1200];
    let est_rel: Vec<Pose2> = gt_rel.iter().map(|p| step(p.translation.x, bias)).collect();
    let drift = kitti_drift(&chain(&gt_rel), &chain(&est_rel), &DriftOptions::default()).unwrap();
    for per_length in &drift.per_length {
        let len = per_length.length_m;
        let frames = (len / 0.75).floor() + 1.0;
        let expected_deg_per_m = (frames * bias).to_degrees() / len;
        let got = per_length.average;
        assert!((got.rotation_deg_per_m - expected_deg_per_m).abs() < 1e-9);
        assert!((got.rotation_deg_per_100m - 100.0 * expected_deg_per_m).abs() < 1e-7);
    }
    // per-frame: every frame off by exactly the bias
    let r = rpe(&gt_rel, &est_rel).unwrap();
    let rot = r.rotation_deg.unwrap();
    assert!((rot.mean - bias.to_degrees()).abs() < 1e-12);
    assert!((rot.max - bias.to_degrees()).abs() < 1e-12);
}

#[test]
fn rotated_and_shifted_copy_aligns_to_zero() {
    let gt = chain(&winding_relative(400));
    let offset = Pose2::new(Vector2::new(-120.0, 37.5), 2.4);
    let est: Vec<Pose2> = gt.iter().map(|p| offset * p).collect();
    let a = ate(&gt, &est).unwrap();
    assert!(a.translation_m.rmse < 1e-9, "{a:?}");
    assert!(a.rotation_deg.max < 1e-9);
    let inverse = offset.inverse();
    let got = a.alignment_xyyaw;
    assert!((got[0] - inverse.translation.x).abs() < 1e-9);
    assert!((got[1] - inverse.translation.y).abs() < 1e-9);
    assert!((got[2] - inverse.rotation.angle()).abs() < 1e-9);
    // drift only depends on relative motion
    let drift = kitti_drift(
        &gt,
        &est,
        &DriftOptions {
            step_frames: 1,
            lengths_m: vec![100.0],
        },
    );
    assert!(drift.unwrap().pooled.unwrap().translation_pct < 1e-9);
}

#[test]
fn ate_of_a_symmetric_radial_error_is_that_error() {
    // corners of a square; the estimate pushes each corner 0.3 m outwards: alignment is the
    // identity by symmetry and every error is 0.3 m
    let corners = [(10.0, 10.0), (-10.0, 10.0), (-10.0, -10.0), (10.0, -10.0)];
    let gt: Vec<Pose2> = corners
        .iter()
        .map(|&(x, y)| Pose2::new(Vector2::new(x, y), 0.0))
        .collect();
    let est: Vec<Pose2> = gt
        .iter()
        .map(|p| {
            let v = p.translation.vector;
            Pose2::new(v + 0.3 * v.normalize(), 0.0)
        })
        .collect();
    let a = ate(&gt, &est).unwrap();
    assert!((a.translation_m.rmse - 0.3).abs() < 1e-12);
    assert!((a.translation_m.max - 0.3).abs() < 1e-12);
    assert!(a.alignment_xyyaw.iter().all(|v| v.abs() < 1e-12));
}

#[test]
fn pooled_and_mean_of_sequences_differ_as_defined() {
    let options = DriftOptions {
        step_frames: 4,
        lengths_m: vec![100.0],
    };
    let scaled = |n: usize, s: f64| {
        let gt_rel = vec![step(0.75, 0.0); n];
        let est_rel: Vec<Pose2> = gt_rel
            .iter()
            .map(|p| step(s * p.translation.x, 0.0))
            .collect();
        (chain(&gt_rel), chain(&est_rel))
    };
    let (g1, e1) = scaled(1000, 1.01); // many segments at 1 %
    let (g2, e2) = scaled(300, 1.03); // few segments at 3 %
    let d = kitti_drift_sequences(&[(&g1, &e1), (&g2, &e2)], &options).unwrap();
    let a1 = d.per_sequence[0].unwrap();
    let a2 = d.per_sequence[1].unwrap();
    let k = 100.5 / 100.0;
    assert!((a1.translation_pct - 1.0 * k).abs() < 1e-9);
    assert!((a2.translation_pct - 3.0 * k).abs() < 1e-9);
    let mean = d.mean_of_sequences.unwrap();
    assert!((mean.translation_pct - 2.0 * k).abs() < 1e-9);
    let (n1, n2) = (a1.count as f64, a2.count as f64);
    let pooled = d.pooled.unwrap();
    assert!((pooled.translation_pct - (n1 * 1.0 + n2 * 3.0) * k / (n1 + n2)).abs() < 1e-9);
    assert_eq!(d.segments, a1.count + a2.count);
    // a sequence shorter than the shortest segment has no average and does not count
    let (g3, e3) = scaled(50, 1.5);
    let d = kitti_drift_sequences(&[(&g1, &e1), (&g3, &e3)], &options).unwrap();
    assert!(d.per_sequence[1].is_none());
    assert_eq!(d.mean_of_sequences.unwrap().count, 1);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let a = chain(&winding_relative(10));
    let b = chain(&winding_relative(9));
    assert!(matches!(
        kitti_drift(&a, &b, &DriftOptions::default()),
        Err(EvalError::LengthMismatch {
            gt: 11,
            est: 10,
            ..
        })
    ));
    let mut nan = a.clone();
    nan[3].translation.x = f64::NAN;
    assert!(matches!(
        ate(&a, &nan),
        Err(EvalError::NonFinite { index: 3, .. })
    ));
    assert!(matches!(ate(&[], &[]), Err(EvalError::TooFew { .. })));
    let bad = DriftOptions {
        step_frames: 0,
        ..Default::default()
    };
    assert!(matches!(
        kitti_drift(&a, &a, &bad),
        Err(EvalError::InvalidOption(_))
    ));
    // too short for any segment: no average, not an error
    let d = kitti_drift(&a, &a, &DriftOptions::default()).unwrap();
    assert!(d.pooled.is_none() && d.segments == 0);
}

#[test]
fn mahalanobis_known_values_and_calibration() {
    let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.01, 1e-4));
    let err = |dx: f64, dy: f64, dyaw: f64| FrameError {
        delta_xyyaw: [dx, dy, dyaw],
        translation_m: 0.0,
        rotation_rad: 0.0,
    };
    let errors = [err(0.2, 0.0, 0.0), err(0.2, 0.1, 0.01), err(1.0, 0.0, 0.0)];
    let covs = [Some(cov), Some(cov), None];
    let r = mean_mahalanobis(&errors, &covs).unwrap();
    assert_eq!((r.frames, r.skipped), (2, 1));
    assert!((r.d2.unwrap().mean - 2.0).abs() < 1e-9); // (1 + 3) / 2
                                                      // a singular covariance is skipped, not inverted
    let singular = [Some(Matrix3::zeros())];
    let r = mean_mahalanobis(&errors[..1], &singular).unwrap();
    assert_eq!((r.frames, r.skipped), (0, 1));
    assert!(mean_mahalanobis_d2(&errors[..1], &singular).is_err());

    // Gaussian errors drawn from a correlated covariance: mean d^2 ~ 3, 5 % above chi2 95 %
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let sigma = Matrix3::new(0.04, 0.01, 0.001, 0.01, 0.02, 0.0005, 0.001, 0.0005, 1e-4);
    let l = sigma.cholesky().unwrap().l();
    let n = 20000;
    let errors: Vec<FrameError> = (0..n)
        .map(|_| {
            let z = nalgebra::Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
            let e = l * z;
            err(e[0], e[1], e[2])
        })
        .collect();
    let r = mean_mahalanobis(&errors, &vec![Some(sigma); n]).unwrap();
    let mean = r.d2.unwrap().mean;
    assert!((mean - 3.0).abs() < 0.1, "mean d2 {mean}");
    assert!((r.fraction_above_chi2_95.unwrap() - 0.05).abs() < 0.01);
    // an overconfident covariance (4x too small) gives d^2 ~ 12
    let r = mean_mahalanobis(&errors, &vec![Some(sigma / 4.0); n]).unwrap();
    assert!((r.d2.unwrap().mean - 12.0).abs() < 0.4);
}

#[test]
fn place_recognition_recall_and_precision() {
    // a 400 m loop driven twice at 10 m/s, one frame per second: frame k and k + 40 coincide
    let n = 80;
    let positions: Vec<Vector2<f64>> = (0..n)
        .map(|k| {
            let a = 2.0 * PI * (k % 40) as f64 / 40.0;
            Vector2::new(63.66 * a.cos(), 63.66 * a.sin())
        })
        .collect();
    let timestamps: Vec<i64> = (0..n as i64).map(|k| 1_000_000 * k).collect();
    let q = |query: usize, matched: Option<usize>| PlaceQuery { query, matched };
    let queries = [
        // first lap: no revisit possible; one spurious match to a recent frame (inadmissible)
        q(10, None),
        q(20, Some(19)),
        // second lap: 3 correct, 1 wrong place, 1 missing
        q(45, Some(5)),
        q(50, Some(10)),
        q(60, Some(20)),
        q(70, Some(5)),
        q(75, None),
    ];
    let r = place_recognition(
        &positions,
        &timestamps,
        &queries,
        &PlaceRecognitionOptions::default(),
    )
    .unwrap();
    assert_eq!(r.queries, 7);
    assert_eq!(r.revisits, 5);
    assert_eq!(r.correct_at_1, 3);
    assert_eq!(r.recall_at_1, Some(0.6));
    assert_eq!(r.matches, 5);
    assert_eq!(r.true_positives, 3);
    assert_eq!(r.precision, Some(0.6));
    // a neighbour 1 s away is close in space but inside the 30 s window
    let r = place_recognition(
        &positions,
        &timestamps,
        &[PlaceQuery {
            query: 5,
            matched: Some(4),
        }],
        &PlaceRecognitionOptions {
            radius_m: 20.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((r.revisits, r.true_positives), (0, 0));
    assert!(place_recognition(
        &positions,
        &timestamps,
        &[PlaceQuery {
            query: 99,
            matched: None
        }],
        &Default::default()
    )
    .is_err());
}

fn rel(dst: i64, src: i64, pose: Pose2, cov: Option<Matrix3<f64>>) -> RelativePose {
    RelativePose {
        source_timestamp: src + 125_000,
        destination_timestamp: dst + 125_000,
        source_radar_timestamp: src,
        destination_radar_timestamp: dst,
        pose,
        covariance: cov,
    }
}

#[test]
fn matching_by_radar_timestamps() {
    let ts: Vec<i64> = (0..12)
        .map(|k| 1_547_131_046_000_000 + 250_000 * k)
        .collect();
    let gt: Vec<RelativePose> = (1..12)
        .map(|k| rel(ts[k - 1], ts[k], step(2.0 + 0.1 * k as f64, 0.01), None))
        .collect();
    // estimate: rows 0->1, 1->2, then one row skipping a scan 2->4, a row gt does not know,
    // then a new run 6->7->8
    let est = vec![
        rel(ts[0], ts[1], step(2.1, 0.01), Some(Matrix3::identity())),
        rel(ts[1], ts[2], step(2.2, 0.01), None),
        rel(ts[2], ts[4], step(4.7, 0.02), None),
        rel(ts[4], ts[4] + 3, step(1.0, 0.0), None),
        rel(ts[6], ts[7], step(2.7, 0.01), None),
        rel(ts[7], ts[8], step(2.8, 0.01), None),
    ];
    let m = match_to_ground_truth(&gt, &est);
    assert_eq!(m.unmatched_estimates, 1);
    assert_eq!(m.sequences.len(), 2);
    let s = &m.sequences[0];
    assert_eq!(s.radar_timestamps, vec![ts[0], ts[1], ts[2], ts[4]]);
    let composed = gt[2].pose * gt[3].pose;
    assert!((s.gt_relative[2].translation.vector - composed.translation.vector).norm() < 1e-12);
    assert!(s.has_covariance());
    assert_eq!(m.sequences[1].radar_timestamps, vec![ts[6], ts[7], ts[8]]);
    assert!(!m.sequences[1].has_covariance());

    let report = evaluate(&m.sequences, &EvalOptions::default()).unwrap();
    assert_eq!(report.sequences.len(), 2);
    assert!(report.drift.pooled.is_none()); // far shorter than 100 m
    assert_eq!(report.rpe.frames, 5);
    assert!(report.mahalanobis.is_some());
    assert!(report.sequences[1].mahalanobis.is_none());
    // JSON has no NaN
    let json = serde_json::to_string(&report).unwrap();
    assert!(!json.contains("NaN"));
}
