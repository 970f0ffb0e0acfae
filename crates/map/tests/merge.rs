//! Merging sessions (issue 16): a second short drive of the same world, localised against a
//! one-session map and merged into it, with the multi-session pose graph re-optimised. The map
//! was made on a busy day (traffic biases the odometry), the second drive on a quiet one;
//! re-optimisation makes the merged graph consistent (its chi2 drops) and brings the map's
//! keyframes closer to the simulator's world truth than the map alone or the merge without
//! it. (With equal traffic on both days the gain is within the noise either way: measured in
//! the README.) The busy-day test runs on world model v2, whose traffic bends the map more
//! than v3's; on v3 (the default) only the merge's consistency and shape are checked.

use std::collections::HashMap;

use radar_io::{PolarScan, Pose2, TimestampUs};
use radar_map::{LocalisationConfig, Map, MergeConfig, OptimiseConfig};
use radar_sim::{SimConfig, Simulator, TraversalConfig, WorldConfig, WorldModel};
use radar_slam::SlamConfig;

const WORLD: u64 = 2024;

fn traversal(seed: u64, seconds: f64, offset_m: f64, reverse: bool, traffic: f64) -> Simulator {
    traversal_on(
        seed,
        seconds,
        offset_m,
        reverse,
        traffic,
        WorldModel::default(),
    )
}

fn traversal_on(
    seed: u64,
    seconds: f64,
    offset_m: f64,
    reverse: bool,
    traffic: f64,
    model: WorldModel,
) -> Simulator {
    Simulator::new(SimConfig {
        traversal: TraversalConfig {
            world_seed: Some(WORLD),
            start_offset_m: offset_m,
            reverse,
            ..TraversalConfig::default()
        },
        world: WorldConfig {
            world_model: model,
            ..WorldConfig::default()
        },
        ..SimConfig::quick(seconds, seed, traffic)
    })
    .unwrap()
}

fn scans(sim: &Simulator) -> impl Iterator<Item = radar_map::Result<PolarScan>> + '_ {
    sim.iter().map(|s| Ok(s.scan))
}

fn truth(sims: &[&Simulator]) -> HashMap<TimestampUs, Pose2> {
    sims.iter()
        .flat_map(|sim| (0..sim.len()).map(|k| (sim.scan_times(k).0, sim.scan_pose(k))))
        .collect()
}

/// Position errors of the map's keyframes against the world truth (map frame = `t_world_map`).
fn keyframe_errors(
    map: &Map,
    truth: &HashMap<TimestampUs, Pose2>,
    t_world_map: &Pose2,
) -> Vec<f64> {
    map.keyframes
        .iter()
        .map(|k| {
            let t = t_world_map.inverse() * truth[&k.radar_timestamp];
            (k.pose.translation.vector - t.translation.vector).norm()
        })
        .collect()
}

/// Position errors after the best rigid 2D alignment of the keyframes onto the truth (the map's
/// shape, without the gauge of its first keyframe).
fn aligned_errors(map: &Map, truth: &HashMap<TimestampUs, Pose2>) -> Vec<f64> {
    let est: Vec<nalgebra::Vector2<f64>> = map
        .keyframes
        .iter()
        .map(|k| k.pose.translation.vector)
        .collect();
    let gt: Vec<nalgebra::Vector2<f64>> = map
        .keyframes
        .iter()
        .map(|k| truth[&k.radar_timestamp].translation.vector)
        .collect();
    let n = est.len() as f64;
    let ce = est.iter().sum::<nalgebra::Vector2<f64>>() / n;
    let cg = gt.iter().sum::<nalgebra::Vector2<f64>>() / n;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (e, g) in est.iter().zip(&gt) {
        let (a, b) = (e - ce, g - cg);
        sxx += a.x * b.x + a.y * b.y;
        sxy += a.x * b.y - a.y * b.x;
    }
    let r = nalgebra::Rotation2::new(sxy.atan2(sxx));
    est.iter()
        .zip(&gt)
        .map(|(e, g)| (r * (e - ce) - (g - cg)).norm())
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Mean keyframe errors (m) of a busy day-1 map merged with a quiet day 2 on `model`.
struct BusyQuiet {
    /// Against the world in the map frame: day-1 map alone, its day-1 keyframes after
    /// re-optimising the merge, the whole merge before and after.
    one_session: f64,
    day1_after: f64,
    merged_before: f64,
    merged_after: f64,
    /// After the best rigid alignment: day-1 map alone, the merge before and after.
    shape_one: f64,
    shape_before: f64,
    shape_after: f64,
    initial_chi2: f64,
    final_chi2: f64,
    rejected: usize,
}

fn busy_map_merged_with_a_quiet_day(model: WorldModel) -> BusyQuiet {
    let traversal = |seed, seconds, offset_m, reverse, traffic| {
        traversal_on(seed, seconds, offset_m, reverse, traffic, model)
    };
    let config = SlamConfig::default();
    // mapped on a busy day: 12 vehicles bias the odometry (DESIGN 2b: returns of moving
    // traffic pull the registration), so the map is bent
    let day1 = traversal(1, 20.0, 0.0, false, 12.0);
    let (session, _) = radar_map::map_session(scans(&day1), &config, "day1", "simulated").unwrap();
    let mut map = Map::new(config.place_recognition.clone());
    map.add_session(session, &Pose2::identity()).unwrap();
    let t_world_map = day1.scan_pose(0);
    // a quiet day over the same stretch: its odometry is the better one
    let day2 = traversal(3, 20.0, 5.0, false, 1.0);
    let gt = truth(&[&day1, &day2]);
    let one_session = keyframe_errors(&map, &gt, &t_world_map);
    let merged = radar_map::update_map(
        scans(&day2),
        &config,
        map,
        &LocalisationConfig::default(),
        &MergeConfig {
            reoptimise: false,
            ..MergeConfig::default()
        },
        "day2",
        "simulated",
    )
    .unwrap();
    eprintln!("{:?}\n{:?}", merged.stats, merged.report);
    assert!(
        merged.report.inter_session_edges >= 5,
        "{:?}",
        merged.report
    );
    let before = merged.map.clone();
    let mut after = merged.map;
    let report = after.optimise(&OptimiseConfig::default()).unwrap();
    eprintln!("{report:?}");
    assert_eq!(
        after.keyframes[0].pose, before.keyframes[0].pose,
        "the map frame moved"
    );
    let e_before = keyframe_errors(&before, &gt, &t_world_map);
    let e_after = keyframe_errors(&after, &gt, &t_world_map);
    let n1 = one_session.len();
    let day1_only = |m: &Map| {
        let mut m = m.clone();
        m.keyframes.truncate(n1);
        m
    };
    let (shape_one, shape_before, shape_after) = (
        mean(&aligned_errors(&day1_only(&before), &gt)),
        mean(&aligned_errors(&before, &gt)),
        mean(&aligned_errors(&after, &gt)),
    );
    eprintln!(
        "mean keyframe error vs world (map frame / best-aligned): one session {:.3} / {shape_one:.3} m; \
         merged {:.3} / {shape_before:.3} m; re-optimised {:.3} / {shape_after:.3} m \
         (day-1 keyframes {:.3} m)",
        mean(&one_session),
        mean(&e_before),
        mean(&e_after),
        mean(&e_after[..n1]),
    );
    BusyQuiet {
        one_session: mean(&one_session),
        day1_after: mean(&e_after[..n1]),
        merged_before: mean(&e_before),
        merged_after: mean(&e_after),
        shape_one,
        shape_before,
        shape_after,
        initial_chi2: report.initial_chi2,
        final_chi2: report.final_chi2,
        rejected: report.rejected,
    }
}

#[test]
fn reoptimising_merged_sessions_reduces_the_error_against_the_world() {
    // pinned to world model v2: its busy day bends the day-1 map (0.707 m mean keyframe
    // error against the world) for the quiet day to straighten (0.645 m after). On v3 the
    // traffic biases the odometry much less (tests/tests/co_moving.rs), the day-1 map is
    // already at 0.328 m and re-optimising leaves its keyframes at 0.371 m (the shape still
    // improves: the v3 test below)
    let r = busy_map_merged_with_a_quiet_day(WorldModel::V2);
    assert_consistent_and_straighter(&r);
    // and closer to the world: the day-1 keyframes (moved by the quiet day's odometry).
    // Loosened from 0.85 when the registrations began to compensate each scan's own sweep:
    // on same-direction revisits at the simulator's equal speeds the uncompensated
    // distortions cancel and the estimated twists only add their noise. Day-1 error after
    // re-optimisation, day-2 seeds (3, 4, 6, 8) with day-1 seeds (1, 2, 5, 7): 0.592 / 0.646 /
    // 5.671 / 3.257 m -> 0.645 / 0.640 / 5.657 / 3.258 m (one session 0.707 / 0.934 / 6.076 /
    // 3.261 m); reversed revisits gain (see the reversed-drive test).
    assert!(
        r.day1_after < 0.95 * r.one_session,
        "day-1 keyframes {:.3} m after, {:.3} m before",
        r.day1_after,
        r.one_session
    );
    assert!(r.merged_after < r.merged_before);
}

/// The re-optimised merge is consistent (chi2 well down, no closure rejected) and its shape
/// (best-aligned keyframe error) straighter than both the merge and day 1 alone (by 10 %;
/// 15 % before the registrations compensated each scan's sweep: v3 shape after
/// re-optimisation on the seed pairs of the v2 test 0.118 / 0.496 / 1.004 / 0.580 m ->
/// 0.135 / 0.504 / 1.033 / 0.602 m).
fn assert_consistent_and_straighter(r: &BusyQuiet) {
    assert!(
        r.final_chi2 < 0.6 * r.initial_chi2,
        "chi2 {} -> {}",
        r.initial_chi2,
        r.final_chi2
    );
    assert_eq!(r.rejected, 0);
    assert!(
        r.shape_after < 0.9 * r.shape_before && r.shape_after < 0.9 * r.shape_one,
        "shape {:.3} m after, {:.3} m before, {:.3} m alone",
        r.shape_after,
        r.shape_before,
        r.shape_one
    );
}

#[test]
fn on_v3_reoptimising_the_merge_makes_it_consistent_and_straightens_its_shape() {
    // measured: chi2 16.1 -> 6.4, shape 0.158 m alone, 0.192 m merged, 0.135 m re-optimised;
    // in the map frame the keyframes end 0.448 m off (0.425 m merged, 0.328 m day 1 alone):
    // v3's busy day bends the map too little for the gauge-fixed errors to gain
    let r = busy_map_merged_with_a_quiet_day(WorldModel::V3);
    assert_consistent_and_straighter(&r);
    assert!(
        r.day1_after < 1.5 * r.one_session,
        "{:.3} vs {:.3} m",
        r.day1_after,
        r.one_session
    );
}

#[test]
fn a_reversed_drive_over_the_mapped_stretch_is_thinned_but_still_joins_the_graph() {
    let config = SlamConfig::default();
    let day1 = traversal(5, 16.0, 0.0, false, 4.0);
    let (session, _) = radar_map::map_session(scans(&day1), &config, "day1", "simulated").unwrap();
    let mut map = Map::new(config.place_recognition.clone());
    map.add_session(session, &Pose2::identity()).unwrap();
    let before = map.keyframes.len();
    // the same stretch the other way: start where the mapped drive ended, minus a margin
    let route = day1.route();
    let total = route.samples.last().unwrap().s;
    let covered = route.distance_at(16.0);
    let day2 = traversal(6, 12.0, total - covered + 10.0, true, 4.0);
    let merged = radar_map::update_map(
        scans(&day2),
        &config,
        map,
        &LocalisationConfig::default(),
        &MergeConfig::default(),
        "day2 reversed",
        "simulated",
    )
    .unwrap();
    let r = &merged.report;
    eprintln!("{:?}\n{r:?}", merged.stats);
    let day2_keyframes = r.added + r.thinned;
    assert!(day2_keyframes > 20, "{r:?}");
    // a spinning radar sees the same place whichever way it faces: (nearly) nothing added
    assert!(r.added * 10 <= day2_keyframes, "{r:?}");
    assert_eq!(merged.map.keyframes.len(), before + r.added);
    // ... but its measurements are in the graph, and consistent with the map
    assert!(r.inter_session_edges >= 5, "{r:?}");
    let o = r.optimisation.as_ref().expect("re-optimised by default");
    assert!(o.rejected * 5 <= r.inter_session_edges, "{o:?}");
    // no tearing (a wrong closure moves keyframes by tens of metres), and consistent: on v3
    // (the default) the largest move was 2.43 m, initial chi2 253 and 2 of 21 edges rejected
    // while the registrations ignored each scan's sweep (a reversed revisit sees every wall
    // half a sweep apart in time); compensated, 0.70 m, chi2 18.3 -> 4.9, none rejected
    assert!(o.max_moved_m < 1.5, "{o:?}");
    assert!(o.initial_chi2 < 60.0 && o.rejected == 0, "{o:?}");
}

#[test]
fn a_surveyed_map_keeps_its_accuracy_when_a_busy_day_is_merged_into_it() {
    // measured (README "Maps"): nine merges of 30 s drives into a surveyed map moved its
    // keyframes by up to 0.82 m before surveyed sessions were held
    let config = SlamConfig::default();
    let day1 = traversal(11, 20.0, 0.0, false, 4.0);
    let gt_day1: Vec<(TimestampUs, Pose2)> = (0..day1.len())
        .map(|k| (day1.scan_times(k).0, day1.scan_pose(k)))
        .collect();
    let (mut session, _) =
        radar_map::map_session(scans(&day1), &config, "day1", "simulated").unwrap();
    session.use_surveyed_poses(&gt_day1).unwrap();
    assert!(session.session.surveyed);
    let mut surveyed = Map::new(config.place_recognition.clone());
    surveyed.add_session(session, &Pose2::identity()).unwrap();
    let t_world_map = day1.scan_pose(0);
    // a busy day: 12 vehicles bias its odometry, and with it the edges it adds
    let day2 = traversal(12, 20.0, 5.0, false, 12.0);
    let gt = truth(&[&day1, &day2]);
    let n1 = surveyed.keyframes.len();
    let mut slam = surveyed.clone();
    slam.sessions[0].surveyed = false;
    let merge = |map: Map| {
        radar_map::update_map(
            scans(&day2),
            &config,
            map,
            &LocalisationConfig::default(),
            &MergeConfig::default(),
            "day2",
            "simulated",
        )
        .unwrap()
    };
    let held = merge(surveyed);
    let free = merge(slam);
    let o = held.report.optimisation.as_ref().unwrap();
    assert_eq!(o.held, n1 - 1, "{o:?}");
    assert!(held.report.inter_session_edges >= 5, "{:?}", held.report);
    let worst = |m: &Map| {
        keyframe_errors(m, &gt, &t_world_map)[..n1]
            .iter()
            .fold(0.0f64, |a, &b| a.max(b))
    };
    let (w_held, w_free) = (worst(&held.map), worst(&free.map));
    eprintln!(
        "day-1 keyframes' worst error against the world: held {w_held:.3} m, free {w_free:.3} m"
    );
    assert!(
        w_held < 0.05,
        "surveyed keyframes moved to {w_held:.3} m off"
    );
    assert!(w_held < w_free, "{w_held:.3} vs {w_free:.3} m");
    // the day-2 keyframes it added (past the mapped stretch) are fitted to the survey
    assert!(held.report.added > 0, "{:?}", held.report);
    let day2_errors = &keyframe_errors(&held.map, &gt, &t_world_map)[n1..];
    assert!(mean(day2_errors) < 0.3, "{day2_errors:?}");
}
