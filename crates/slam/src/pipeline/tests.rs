//! The pipeline with synthetic front ends: a square drive with biased odometry and a place
//! recognition that knows where each scan was.

use std::collections::HashMap;

use super::*;
use crate::components::{PlaceDescription, Registration};
use radar_io::pose_from_xyyaw;

/// Ground truth of a 4-lap drive around a 40 m x 40 m square, 1 m per scan.
fn square_drive(laps: usize) -> Vec<Pose2> {
    let mut poses = vec![Pose2::identity()];
    let mut p = Pose2::identity();
    for _ in 0..laps {
        for _side in 0..4 {
            for step in 0..40 {
                let yaw = if step == 39 {
                    std::f64::consts::FRAC_PI_2
                } else {
                    0.0
                };
                p *= pose_from_xyyaw(1.0, 0.0, yaw);
                poses.push(p);
            }
        }
    }
    poses
}

/// A tiny scan carrying its frame index in its power bytes and timestamps at 4 Hz.
fn scan(i: usize) -> PolarScan {
    let t0 = 1_600_000_000_000_000 + i as i64 * 250_000;
    PolarScan {
        timestamps: (0..4).map(|r| t0 + r * 1000).collect(),
        encoders: vec![0, 1400, 2800, 4200],
        valid_bytes: vec![255; 4],
        power: (i as u32).to_le_bytes().repeat(4).to_vec(),
        bins: 4,
        range_resolution: 0.0432,
    }
}

fn frame_of(scan: &PolarScan) -> usize {
    u32::from_le_bytes(scan.power[0..4].try_into().unwrap()) as usize
}

/// Odometry = gt relative pose with a yaw bias (drift) and a fixed covariance.
struct BiasedOdometry {
    gt: Vec<Pose2>,
    previous: Option<PolarScan>,
}

impl Odometry for BiasedOdometry {
    fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>> {
        let out = self.previous.as_ref().map(|prev| {
            let (a, b) = (frame_of(prev), frame_of(scan));
            let rel = self.gt[a].inverse() * self.gt[b];
            let biased = rel * pose_from_xyyaw(0.01, 0.0, 0.004);
            RelativePose {
                source_timestamp: scan.mid_timestamp(),
                destination_timestamp: prev.mid_timestamp(),
                source_radar_timestamp: scan.first_timestamp(),
                destination_radar_timestamp: prev.first_timestamp(),
                pose: biased,
                covariance: Some(diagonal_covariance(0.02, 0.004)),
            }
        });
        self.previous = Some(scan.clone());
        Ok(out)
    }
}

/// Embedding = soft one-hot of the true position on a 10 m lattice; registration = gt.
struct Oracle {
    gt: Vec<Pose2>,
    calls: std::sync::Arc<std::sync::Mutex<HashMap<usize, usize>>>,
}

impl PlaceRecognition for Oracle {
    type Place = usize;

    fn describe(&mut self, scan: &PolarScan, _twist: [f64; 3]) -> Result<PlaceDescription<usize>> {
        let f = frame_of(scan);
        let t = self.gt[f].translation.vector;
        let mut e = vec![0f32; 36];
        for gx in 0..6 {
            for gy in 0..6 {
                let d2 = (t.x - gx as f64 * 10.0 + 10.0).powi(2)
                    + (t.y - gy as f64 * 10.0 + 10.0).powi(2);
                e[gx * 6 + gy] = (-d2 / 50.0).exp() as f32;
            }
        }
        let n = e.iter().map(|v| v * v).sum::<f32>().sqrt();
        e.iter_mut().for_each(|v| *v /= n);
        Ok(PlaceDescription {
            embedding: e,
            place: f,
        })
    }

    fn register(&mut self, query: &usize, candidate: &usize) -> Result<Option<Registration>> {
        *self.calls.lock().unwrap().entry(*query).or_default() += 1;
        let pose = self.gt[*candidate].inverse() * self.gt[*query];
        if pose.translation.vector.norm() > 15.0 {
            return Ok(None);
        }
        Ok(Some(Registration {
            pose,
            covariance: diagonal_covariance(0.05, 0.002),
            inlier_weight: 100.0,
            residual_m: 0.1,
        }))
    }
}

fn position_error(gt: &[Pose2], est: &[StampedPose]) -> f64 {
    let sq: f64 = gt
        .iter()
        .zip(est)
        .map(|(g, e)| (g.translation.vector - e.pose.translation.vector).norm_squared())
        .sum();
    (sq / gt.len() as f64).sqrt()
}

fn run(config: SlamConfig, laps: usize) -> (SlamResult, Vec<Pose2>, Vec<Update>) {
    let gt = square_drive(laps);
    let odometry = BiasedOdometry {
        gt: gt.clone(),
        previous: None,
    };
    let oracle = Oracle {
        gt: gt.clone(),
        calls: Default::default(),
    };
    let mut slam = Slam::with_components(config, Box::new(odometry), oracle).unwrap();
    let updates: Vec<Update> = (0..gt.len())
        .map(|i| slam.process(scan(i)).unwrap())
        .collect();
    (slam.finish().unwrap(), gt, updates)
}

#[test]
fn loop_closures_remove_the_drift_of_a_square_drive() {
    let (result, gt, updates) = run(SlamConfig::default(), 3);
    assert_eq!(result.trajectory.len(), gt.len());
    assert_eq!(result.odometry.len(), gt.len() - 1);
    let before = position_error(&gt, &result.odometry_trajectory);
    let after = position_error(&gt, &result.trajectory);
    assert!(result.loop_closures.len() > 10, "{:?}", result.stats);
    assert!(before > 5.0, "odometry error {before}");
    assert!(after < before / 5.0, "error {before} -> {after}");
    // Every closure is between keyframes more than 30 s apart.
    for c in &result.loop_closures {
        assert!(c.query_radar_timestamp - c.match_radar_timestamp >= 30_000_000);
    }
    // The updates saw the closures as they were applied (the last few keyframes' results are
    // applied by `finish`, after the last update).
    let seen: usize = updates.iter().map(|u| u.loop_closures.len()).sum();
    assert!(seen > 0 && seen <= result.loop_closures.len());
    assert!(updates.iter().any(|u| u.trajectory_updated));
    assert_eq!(result.stats.scans, gt.len());
}

#[test]
fn results_do_not_depend_on_thread_timing() {
    let (a, _, ua) = run(SlamConfig::default(), 2);
    let (b, _, ub) = run(SlamConfig::default(), 2);
    assert_eq!(a.trajectory, b.trajectory);
    assert_eq!(a.loop_closures, b.loop_closures);
    let pa: Vec<_> = ua.iter().map(|u| u.pose).collect();
    let pb: Vec<_> = ub.iter().map(|u| u.pose).collect();
    assert_eq!(pa, pb);
}

#[test]
fn real_time_mode_finds_the_same_closures() {
    let mut config = SlamConfig::default();
    config.threading.deterministic = false;
    config.threading.loop_queue_capacity = 10_000;
    let (rt, gt, _) = run(config, 2);
    let (det, _, _) = run(SlamConfig::default(), 2);
    assert_eq!(rt.loop_closures.len(), det.loop_closures.len());
    assert!(position_error(&gt, &rt.trajectory) < 1.0);
}

#[test]
fn disabled_loop_closure_is_odometry() {
    let mut config = SlamConfig::default();
    config.loop_closure.enabled = false;
    let (r, _, _) = run(config, 2);
    assert!(r.loop_closures.is_empty());
    for (a, b) in r.trajectory.iter().zip(&r.odometry_trajectory) {
        assert_eq!(a.pose, b.pose);
    }
}

#[test]
fn backwards_scans_are_rejected_and_the_pipeline_goes_on() {
    let gt = square_drive(1);
    let odometry = BiasedOdometry {
        gt: gt.clone(),
        previous: None,
    };
    let mut slam = Slam::with_components(
        SlamConfig::default(),
        Box::new(odometry),
        NoPlaceRecognition,
    )
    .unwrap();
    slam.process(scan(0)).unwrap();
    slam.process(scan(2)).unwrap();
    let err = slam.process(scan(1)).unwrap_err();
    assert!(matches!(err, SlamError::BadScan(_)), "{err}");
    let u = slam.process(scan(3)).unwrap();
    assert_eq!(u.frame, 2);
    let r = slam.finish().unwrap();
    assert_eq!(r.trajectory.len(), 3);
}

use crate::frontends::NoPlaceRecognition;

/// The oracle, except that along one street (`frames`) the true overlap is gone and a
/// look-alike street takes its place: registrations there return weak, mutually consistent
/// and wrong poses, as the aliased street on the simulated 9 km traversal did. Here the alias
/// is 2.5 m and 2.5 degrees off, at the first revisit, so that the optimiser's chi-square
/// check cannot tell (on the 9 km traversal the drift's covariance hid 225 m / 80 degrees).
struct AliasedStreet {
    oracle: Oracle,
    frames: std::ops::Range<usize>,
    alias: Pose2,
}

impl PlaceRecognition for AliasedStreet {
    type Place = usize;

    fn describe(&mut self, scan: &PolarScan, twist: [f64; 3]) -> Result<PlaceDescription<usize>> {
        self.oracle.describe(scan, twist)
    }

    fn register(&mut self, query: &usize, candidate: &usize) -> Result<Option<Registration>> {
        if !self.frames.contains(query) {
            return self.oracle.register(query, candidate);
        }
        let gt = &self.oracle.gt;
        let pose = gt[*candidate].inverse() * self.alias * gt[*query];
        if pose.translation.vector.norm() > 15.0 {
            return Ok(None);
        }
        Ok(Some(Registration {
            pose,
            covariance: diagonal_covariance(0.05, 0.002),
            inlier_weight: 0.7,
            residual_m: 0.32,
        }))
    }
}

fn run_aliased(config: SlamConfig) -> (SlamResult, Vec<Pose2>, std::ops::Range<usize>) {
    let gt = square_drive(3);
    let frames = 165..200;
    let middle = gt[182];
    let alias = middle * pose_from_xyyaw(0.0, 2.5, 2.5f64.to_radians()) * middle.inverse();
    let recogniser = AliasedStreet {
        oracle: Oracle {
            gt: gt.clone(),
            calls: Default::default(),
        },
        frames: frames.clone(),
        alias,
    };
    let odometry = BiasedOdometry {
        gt: gt.clone(),
        previous: None,
    };
    let mut slam = Slam::with_components(config, Box::new(odometry), recogniser).unwrap();
    for i in 0..gt.len() {
        slam.process(scan(i)).unwrap();
    }
    (slam.finish().unwrap(), gt, frames)
}

#[test]
fn an_aliased_street_of_weak_closures_is_not_accepted() {
    let (result, gt, frames) = run_aliased(SlamConfig::default());
    let in_street = |c: &LoopClosure| frames.contains(&c.query_frame);
    assert!(
        !result.loop_closures.iter().any(in_street),
        "aliased closures accepted"
    );
    let rejected = result
        .rejected_closures
        .iter()
        .filter(|(c, _)| in_street(c))
        .count();
    assert!(rejected > 3, "only {rejected} aliased candidates were seen");
    // The true closures elsewhere still remove the drift.
    assert!(result.loop_closures.len() > 10, "{:?}", result.stats);
    let before = position_error(&gt, &result.odometry_trajectory);
    let after = position_error(&gt, &result.trajectory);
    assert!(after < before / 3.0, "error {before} -> {after}");
    // Counting agreeing weak closures alone (the rule that let the aliased street through on
    // the 9 km simulation) accepts them: the test can tell the two rules apart.
    let mut unanchored = SlamConfig::default();
    unanchored.loop_closure.weak_needs_strong_anchor = false;
    unanchored.loop_closure.weak_min_support = 2;
    let (result, _, frames) = run_aliased(unanchored);
    let accepted = result
        .loop_closures
        .iter()
        .filter(|c| frames.contains(&c.query_frame))
        .count();
    let why: Vec<_> = result
        .rejected_closures
        .iter()
        .filter(|(c, _)| frames.contains(&c.query_frame))
        .map(|(c, r)| (c.query_frame, c.match_frame, *r))
        .collect();
    assert!(accepted > 0, "{:?} {why:?}", result.stats);
}
