//! Localisation against a prior map on short simulated drives of one world (issue 16): a
//! second traversal with other traffic, started part-way, localises from its first scans with
//! no initial guess and tracks the map; drives that are not on the map (another world, and
//! another street of the same world) never produce a fix.

use radar_io::{PolarScan, Pose2, TimestampUs};
use radar_map::{LocalisationConfig, Map, MapPose};
use radar_sim::{SimConfig, Simulator, TraversalConfig};
use radar_slam::SlamConfig;

fn traversal(world_seed: u64, seed: u64, seconds: f64, reverse: bool, offset_m: f64) -> Simulator {
    Simulator::new(SimConfig {
        traversal: TraversalConfig {
            world_seed: Some(world_seed),
            reverse,
            start_offset_m: offset_m,
            ..TraversalConfig::default()
        },
        ..SimConfig::quick(seconds, seed, 4.0)
    })
    .unwrap()
}

fn scans(sim: &Simulator) -> impl Iterator<Item = radar_map::Result<PolarScan>> + '_ {
    sim.iter().map(|s| Ok(s.scan))
}

fn world(sim: &Simulator) -> Vec<(TimestampUs, Pose2)> {
    (0..sim.len())
        .map(|k| (sim.scan_times(k).0, sim.scan_pose(k)))
        .collect()
}

/// A one-session map of `sim`, and the map frame in the world (its first scan's pose).
fn map_of(sim: &Simulator) -> (Map, Pose2) {
    let config = SlamConfig::default();
    let (session, _) = radar_map::map_session(scans(sim), &config, "mapping", "simulated").unwrap();
    let mut map = Map::new(config.place_recognition.clone());
    map.add_session(session, &Pose2::identity()).unwrap();
    (map, sim.scan_pose(0))
}

fn localise(map: Map, sim: &Simulator) -> Vec<MapPose> {
    let (poses, stats, _) = radar_map::localise_session(
        scans(sim),
        &SlamConfig::default(),
        map,
        &LocalisationConfig::default(),
    )
    .unwrap();
    eprintln!("{stats:?}");
    poses
}

#[test]
fn a_second_traversal_with_other_traffic_localises_from_its_first_scans() {
    let mapping = traversal(2024, 1, 30.0, false, 0.0);
    let (map, t_world_map) = map_of(&mapping);
    assert!(map.keyframes.len() > 10);
    // the map's own keyframe poses against the truth (odometry drift of the mapping drive)
    let truth_of: std::collections::HashMap<TimestampUs, Pose2> =
        world(&mapping).into_iter().collect();
    let map_error: Vec<(Pose2, nalgebra::Vector2<f64>)> = map
        .keyframes
        .iter()
        .map(|k| {
            let truth = t_world_map.inverse() * truth_of[&k.radar_timestamp];
            (k.pose, k.pose.translation.vector - truth.translation.vector)
        })
        .collect();
    // another day: other traffic and parked cars, started 30 m along the route
    let day2 = traversal(2024, 2, 18.0, false, 30.0);
    let poses = localise(map, &day2);
    let truth = world(&day2);
    let m = radar_map::evaluate(&poses, &truth, &t_world_map, 5.0);
    eprintln!("{m:?}");
    assert_eq!(m.false_fixes, 0);
    let first = m.first_fix_frame.expect("localised");
    assert!(first <= 5, "first fix at scan {first}");
    assert!(
        m.localised_share >= 0.9,
        "{:.3} localised",
        m.localised_share
    );
    // against the world: the map's own drift included (its keyframes are up to a metre off
    // at the far end of a 30 s drive without loop closure)
    assert!(m.position_error_median_m < 1.0, "{m:?}");
    assert!(m.position_error_p95_m < 1.5, "{m:?}");
    // against the map: the error left once the nearest map keyframe's own error is taken
    // out, i.e. how well the scan is placed relative to the map it localises in
    let mut relative: Vec<f64> = poses
        .iter()
        .zip(&truth)
        .filter(|(p, _)| p.localised)
        .map(|(p, (_, w))| {
            let est = p.pose.unwrap().translation.vector;
            let t = (t_world_map.inverse() * w).translation.vector;
            let nearest = map_error
                .iter()
                .min_by(|a, b| {
                    let da = (a.0.translation.vector - est).norm();
                    let db = (b.0.translation.vector - est).norm();
                    da.total_cmp(&db)
                })
                .unwrap();
            (est - t - nearest.1).norm()
        })
        .collect();
    relative.sort_by(f64::total_cmp);
    let median = relative[relative.len() / 2];
    let p95 = relative[(relative.len() - 1) * 95 / 100];
    eprintln!("relative to the map: median {median:.3} m, p95 {p95:.3} m");
    assert!(
        median < 0.15 && p95 < 0.3,
        "median {median:.3} m, p95 {p95:.3} m"
    );
    assert!(poses.iter().filter(|p| p.closure.is_some()).count() >= 10);
}

#[test]
fn a_map_file_with_damaged_scans_still_localises_on_the_rest() {
    let mapping = traversal(2025, 1, 20.0, false, 0.0);
    let (map, t_world_map) = map_of(&mapping);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.map");
    map.save(&path).unwrap();
    // every third keyframe's scan damaged on disk (a PNG signature, then garbage)
    let conn = rusqlite::Connection::open(&path).unwrap();
    let damaged = conn
        .execute(
            "UPDATE keyframes SET scan_png = X'89504E470D0A1A0A0000000049' WHERE id % 3 = 1",
            [],
        )
        .unwrap();
    drop(conn);
    assert!(damaged >= 4);
    // the scans stay in the file until used: the load succeeds, the localiser skips them
    let loaded = Map::load(&path).unwrap();
    let day2 = traversal(2025, 2, 10.0, false, 15.0);
    let (poses, stats, _) = radar_map::localise_session(
        scans(&day2),
        &SlamConfig::default(),
        loaded,
        &LocalisationConfig::default(),
    )
    .unwrap();
    eprintln!("{stats:?}");
    assert!(stats.unreadable_scans > 0, "{stats:?}");
    let first = stats.unreadable_first.as_deref().unwrap();
    assert!(first.contains("street.map"), "{first}");
    let m = radar_map::evaluate(&poses, &world(&day2), &t_world_map, 5.0);
    assert_eq!(m.false_fixes, 0);
    assert!(m.localised_share >= 0.8, "{m:?}");
}

#[test]
fn drives_off_the_map_never_localise() {
    let mapping = traversal(2024, 1, 12.0, false, 0.0);
    let (map, t_world_map) = map_of(&mapping);
    // another world altogether
    let elsewhere = traversal(77, 3, 8.0, false, 0.0);
    let poses = localise(map.clone(), &elsewhere);
    assert!(poses.iter().all(|p| !p.localised && p.pose.is_none()));
    // the same world, a street the map never saw (the loop's far side): similar-looking
    // urban frontage from the same generator, but not the same place
    let far = traversal(2024, 4, 8.0, false, 900.0);
    let d = (far.scan_pose(0).translation.vector
        - mapping.scan_pose(mapping.len() - 1).translation.vector)
        .norm();
    assert!(d > 150.0, "the far street is {d:.0} m from the mapped one");
    let poses = localise(map, &far);
    let m = radar_map::evaluate(&poses, &world(&far), &t_world_map, 5.0);
    eprintln!("{m:?}");
    assert_eq!(m.localised, 0, "{m:?}");
}
