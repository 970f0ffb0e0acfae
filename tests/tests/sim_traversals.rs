//! The same simulated world on another day (issue 16): two traversals with one world seed and
//! different seeds see the same static world (the same walls: a scan of each at the same
//! place registers to the pose their `gt/world_poses.csv` predicts) but different traffic and
//! parked cars; `reverse` and `start_offset_m` drive the same streets the other way or from
//! part-way along.

use radar_io::Pose2;
use radar_keypoints::{LoopCloser, LoopClosureConfig};
use radar_sim::{Material, SimConfig, Simulator, TraversalConfig};

fn traversal(world_seed: u64, seed: u64, seconds: f64, reverse: bool, offset_m: f64) -> SimConfig {
    SimConfig {
        traversal: TraversalConfig {
            world_seed: Some(world_seed),
            reverse,
            start_offset_m: offset_m,
            ..TraversalConfig::default()
        },
        ..SimConfig::quick(seconds, seed, 6.0)
    }
}

/// Surfaces other than parked cars, as comparable text.
fn walls(sim: &Simulator) -> Vec<String> {
    sim.world()
        .surfaces()
        .iter()
        .filter(|s| s.material != Material::Car)
        .map(|s| format!("{:?}", s))
        .collect()
}

/// The scan of `b` nearest (in world position) to scan `k` of `a`, and its distance.
fn nearest(a: &Simulator, k: usize, b: &Simulator) -> (usize, f64) {
    let p = a.scan_pose(k).translation.vector;
    (0..b.len())
        .map(|j| (j, (b.scan_pose(j).translation.vector - p).norm()))
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .unwrap()
}

/// Registers scan `j` of `b` into scan `k` of `a` at any rotation and returns the error of
/// the registered `T_a_b` against the world ground truth (metres, degrees).
fn registration_error(a: &Simulator, k: usize, b: &Simulator, j: usize) -> (f64, f64) {
    let mut closer = LoopCloser::new(LoopClosureConfig::default()).unwrap();
    let m = closer
        .register(&a.scan(k).scan, &b.scan(j).scan)
        .expect("the same place on another day registers");
    let gt: Pose2 = a.scan_pose(k).inverse() * b.scan_pose(j);
    let e = gt.inverse() * m.pose;
    (
        e.translation.vector.norm(),
        e.rotation.angle().abs().to_degrees(),
    )
}

#[test]
fn same_world_seed_gives_the_same_walls_and_different_traffic() {
    let a = Simulator::new(traversal(42, 1, 12.0, false, 0.0)).unwrap();
    let b = Simulator::new(traversal(42, 2, 12.0, false, 20.0)).unwrap();
    // the static world is the same, parked cars and traffic are not
    assert_eq!(walls(&a), walls(&b));
    let cars = |s: &Simulator| {
        s.world()
            .surfaces()
            .iter()
            .filter(|x| x.material == Material::Car)
            .count()
    };
    assert_ne!(cars(&a), cars(&b), "parked cars moved between the days");
    assert!(cars(&b) > 0);
    let va: Vec<String> = a
        .traffic()
        .vehicles
        .iter()
        .map(|v| format!("{v:?}"))
        .collect();
    let vb: Vec<String> = b
        .traffic()
        .vehicles
        .iter()
        .map(|v| format!("{v:?}"))
        .collect();
    assert!(!va.is_empty() && !vb.is_empty());
    assert!(va.iter().all(|v| !vb.contains(v)), "traffic differs");
    // a different world seed is a different world
    let c = Simulator::new(traversal(43, 1, 12.0, false, 0.0)).unwrap();
    assert_ne!(walls(&a), walls(&c));
    // the default world seed is the seed: unchanged behaviour
    let d = Simulator::new(SimConfig::quick(12.0, 42, 6.0)).unwrap();
    assert_eq!(walls(&a), walls(&d));
    assert_eq!(a.route().samples, d.route().samples);

    // start offset: b starts 20 m along a's route; at the same place their scans register
    // to the pose the world poses predict
    let (j0, _) = nearest(&a, 0, &b);
    assert_eq!(j0, 0, "b starts ahead of a");
    let start_gap = (b.scan_pose(0).translation.vector - a.scan_pose(0).translation.vector).norm();
    assert!(
        (15.0..25.0).contains(&start_gap),
        "start offset {start_gap:.1} m"
    );
    let k = a.len() * 2 / 3;
    let (j, dist) = nearest(&a, k, &b);
    assert!(dist < 2.0, "b passes a's scan {k} within {dist:.2} m");
    let (et, er) = registration_error(&a, k, &b, j);
    eprintln!("same direction, other day: {et:.3} m, {er:.3} deg ({dist:.2} m apart)");
    assert!(et < 0.3 && er < 1.0, "{et:.3} m, {er:.3} deg");
}

#[test]
fn a_reversed_traversal_sees_the_same_street_the_other_way() {
    let a = Simulator::new(traversal(42, 1, 12.0, false, 0.0)).unwrap();
    // the whole loop reversed, started so that it ends where a starts: it drives a's first
    // stretch in the opposite direction
    let one_lap = SimConfig {
        duration_s: None,
        ..traversal(42, 3, 1.0, true, 0.0)
    };
    let full = Simulator::new(one_lap).unwrap();
    let total = full.route().samples.last().unwrap().s;
    let driven = a.route().distance_at(a.route().duration_s().min(12.0));
    let b = Simulator::new(traversal(42, 3, 20.0, true, total - driven - 30.0)).unwrap();
    let k = a.len() / 2;
    let (j, dist) = nearest(&a, k, &b);
    assert!(dist < 2.0, "b passes a's scan {k} within {dist:.2} m");
    let dyaw = (a.scan_pose(k).inverse() * b.scan_pose(j))
        .rotation
        .angle()
        .abs();
    assert!(
        dyaw.to_degrees() > 150.0,
        "opposite direction: {:.1} deg",
        dyaw.to_degrees()
    );
    let (et, er) = registration_error(&a, k, &b, j);
    eprintln!("reversed, other day: {et:.3} m, {er:.3} deg ({dist:.2} m apart)");
    // the any-rotation registration does not compensate motion: driving the other way,
    // the two scans' distortions add up (0.31 m measured) instead of cancelling
    assert!(et < 0.5 && er < 1.0, "{et:.3} m, {er:.3} deg");
}

#[test]
fn every_dataset_writes_world_poses_that_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = traversal(42, 2, 3.0, true, 50.0);
    let summary = radar_sim::simulate(&cfg, dir.path()).unwrap();
    let path = dir.path().join("gt").join(radar_sim::WORLD_POSES_FILE);
    let poses = radar_sim::read_world_poses(&path).unwrap();
    assert_eq!(poses.len(), summary.scans);
    let sim = Simulator::new(cfg).unwrap();
    for (k, p) in poses.iter().enumerate() {
        assert_eq!(p.radar_timestamp, sim.scan_times(k).0);
        let e = sim.scan_pose(k).inverse() * p.pose;
        assert!(e.translation.vector.norm() < 1e-5 && e.rotation.angle().abs() < 1e-8);
    }
    // a damaged file names itself and the line
    std::fs::write(&path, "radar_timestamp,x,y,yaw\n1,2,3\n").unwrap();
    let err = radar_sim::read_world_poses(&path).unwrap_err().to_string();
    assert!(err.contains("world_poses.csv:2"), "{err}");
}
