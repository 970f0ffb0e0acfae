//! Any-rotation registration with each scan's own sweep: on simulated revisits of a street
//! driven the other way, motion compensation removes the bias the uncompensated
//! registration shows.
//!
//! The simulator renders every azimuth row from the sensor pose at the row's timestamp, so a
//! pair of scans seen at different headings (and turning) is distorted differently in each;
//! between consecutive scans on one heading the distortion nearly cancels, across a turn it
//! does not.

use radar_io::Pose2;
use radar_keypoints::motion::{velocity_of, Sweep};
use radar_keypoints::{LoopCloser, LoopClosureConfig};
use radar_sim::{SimConfig, Simulator, TraversalConfig};

/// `T_a_b` error of `estimate` against the truth: (metres, degrees).
fn error(estimate: &Pose2, truth: &Pose2) -> (f64, f64) {
    let e = truth.inverse() * estimate;
    (
        e.translation.vector.norm(),
        e.rotation.angle().to_degrees().abs(),
    )
}

#[test]
fn compensating_each_sweep_removes_the_bias_of_a_reversed_revisit() {
    let drive = |reverse: bool, offset_m: f64| {
        let mut config = SimConfig::quick(40.0, if reverse { 12 } else { 11 }, 0.0);
        config.traversal = TraversalConfig {
            world_seed: Some(31),
            reverse,
            start_offset_m: offset_m,
            ..TraversalConfig::default()
        };
        config.sensor.bins = 1600; // 69 m: enough for the 50 m registration image
        Simulator::new(config).unwrap()
    };
    let forward = drive(false, 0.0);
    // the same street the other way: from where the forward drive ends, back over it
    let total = forward.route().samples.last().unwrap().s;
    let covered = forward.route().distance_at(40.0);
    let backward = drive(true, total - covered + 5.0);
    // The gt twist of scan k's sweep, as the pipeline takes it from odometry: the increment
    // from the previous scan over the time between their mid-times.
    let twist = |sim: &Simulator, k: usize| {
        let dt = (sim.scan_times(k).1 - sim.scan_times(k - 1).1) as f64 * 1e-6;
        velocity_of(&(sim.scan_pose(k - 1).inverse() * sim.scan_pose(k)), dt)
    };
    // Pairs: a forward scan every 3 s once moving, and the backward scan nearest to it.
    let mut pairs = Vec::new();
    for a in (20..forward.len()).step_by(12) {
        let p = forward.scan_pose(a).translation.vector;
        let (b, d) = (1..backward.len())
            .map(|b| (b, (backward.scan_pose(b).translation.vector - p).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        let speed = |sim: &Simulator, k: usize| twist(sim, k)[0];
        if d < 3.0 && speed(&forward, a) > 3.0 && speed(&backward, b) > 3.0 {
            pairs.push((a, b));
        }
    }
    assert!(pairs.len() >= 5, "only {} revisit pairs", pairs.len());
    let mut closer = LoopCloser::new(LoopClosureConfig::default()).unwrap();
    let (mut plain, mut swept) = (Vec::new(), Vec::new());
    for &(a, b) in &pairs {
        let (sa, sb) = (forward.scan(a).scan, backward.scan(b).scan);
        let (fa, fb) = (closer.frame(&sa).unwrap(), closer.frame(&sb).unwrap());
        let truth = forward.scan_pose(a).inverse() * backward.scan_pose(b);
        let sweeps = (
            Sweep::of(&sa, twist(&forward, a)).unwrap(),
            Sweep::of(&sb, twist(&backward, b)).unwrap(),
        );
        let (Ok(p), Ok(s)) = (
            closer.register_frames(&fa, &fb, None),
            closer.register_frames(&fa, &fb, Some((&sweeps.0, &sweeps.1))),
        ) else {
            continue;
        };
        let (ep, es) = (error(&p.pose, &truth), error(&s.pose, &truth));
        eprintln!(
            "pair {a}-{b}: relative yaw {:+.1} deg, error {:.3} m {:.3} deg -> {:.3} m {:.3} deg",
            truth.rotation.angle().to_degrees(),
            ep.0,
            ep.1,
            es.0,
            es.1
        );
        plain.push(ep);
        swept.push(es);
    }
    assert!(plain.len() >= 4, "only {} pairs registered", plain.len());
    let stat = |v: &[(f64, f64)], i: usize| {
        let mut x: Vec<f64> = v.iter().map(|e| if i == 0 { e.0 } else { e.1 }).collect();
        x.sort_by(f64::total_cmp);
        (x[x.len() / 2], x[x.len() - 1])
    };
    let ((pm, pmax), (sm, smax)) = (stat(&plain, 0), stat(&swept, 0));
    let (pyaw, syaw) = (stat(&plain, 1).0, stat(&swept, 1).0);
    eprintln!(
        "over {} pairs, position median / max {pm:.3} / {pmax:.3} m -> {sm:.3} / {smax:.3} m, \
         yaw median {pyaw:.3} -> {syaw:.3} deg",
        plain.len()
    );
    // The uncompensated bias is real here (so the test can fail), compensation removes most.
    assert!(pmax > 0.2, "no bias to remove: largest error {pmax:.3} m");
    assert!(sm < 0.5 * pm, "median {pm:.3} -> {sm:.3} m");
    assert!(
        smax < 0.1 && smax < 0.5 * pmax,
        "max {pmax:.3} -> {smax:.3} m"
    );
    assert!(syaw <= pyaw + 0.02, "yaw median {pyaw:.3} -> {syaw:.3} deg");
}
