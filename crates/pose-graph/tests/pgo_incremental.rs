//! Incremental use: grow a graph online and re-optimise warm-started; the result must equal a
//! batch solve, and (city10000, release) one new loop closure must cost <= 50 ms.

use std::time::Instant;

use nalgebra::{Matrix3, Vector2};
use radar_pose_graph::metrics::aligned_position_rmse;
use radar_pose_graph::{g2o, EdgeKind, NodeId, OptimizerConfig, Pose2, PoseGraph};

/// A square-ish loop drive with noisy-free odometry and a loop closure every lap.
fn lap_graph(nodes: usize) -> (PoseGraph, Vec<(usize, usize, Pose2)>) {
    let truth: Vec<Pose2> = (0..nodes)
        .map(|k| {
            let a = k as f64 * 0.1;
            Pose2::new(
                Vector2::new(20.0 * a.cos(), 20.0 * a.sin()),
                a + std::f64::consts::FRAC_PI_2,
            )
        })
        .collect();
    let info = Matrix3::from_diagonal(&nalgebra::Vector3::new(100.0, 100.0, 1000.0));
    let mut g = PoseGraph::new();
    g.add_node(truth[0]);
    let mut closures = Vec::new();
    for k in 1..nodes {
        let z = truth[k - 1].inverse() * truth[k];
        // Biased odometry so that optimisation has work to do.
        let biased = z * Pose2::new(Vector2::new(0.01, 0.0), 0.002);
        let guess = g.poses()[k - 1] * biased;
        g.add_node(guess);
        g.add_edge(NodeId(k - 1), NodeId(k), biased, info, EdgeKind::Odometry)
            .unwrap();
        if k >= 63 {
            closures.push((k - 63, k, truth[k - 63].inverse() * truth[k]));
        }
    }
    (g, closures)
}

#[test]
fn incremental_updates_match_batch() {
    let info = Matrix3::from_diagonal(&nalgebra::Vector3::new(50.0, 50.0, 500.0));
    let (chain, closures) = lap_graph(300);
    let mut online = PoseGraph::new();
    online.add_node(chain.poses()[0]);
    let config = OptimizerConfig::default();
    let mut next_closure = 0;
    for k in 1..chain.node_count() {
        let (_, e) = chain.edges().nth(k - 1).unwrap();
        let guess = online.poses()[k - 1] * e.measurement;
        online.add_node(guess);
        online
            .add_edge(
                NodeId(k - 1),
                NodeId(k),
                e.measurement,
                e.information,
                e.kind,
            )
            .unwrap();
        let mut closed = false;
        while next_closure < closures.len() && closures[next_closure].1 == k {
            let (i, j, z) = closures[next_closure];
            online
                .add_edge(NodeId(i), NodeId(j), z, info, EdgeKind::LoopClosure)
                .unwrap();
            next_closure += 1;
            closed = true;
        }
        if closed && k % 10 == 0 {
            let r = online.optimise(&config).unwrap();
            assert!(r.converged(), "{r:?}");
        }
    }
    online.optimise(&config).unwrap();
    let mut batch = chain.clone();
    for &(i, j, z) in &closures {
        batch
            .add_edge(NodeId(i), NodeId(j), z, info, EdgeKind::LoopClosure)
            .unwrap();
    }
    let rb = batch.optimise(&config).unwrap();
    let diff = aligned_position_rmse(batch.poses(), online.poses());
    assert!(diff < 1e-4, "online vs batch {diff} m");
    assert!(
        (online.chi2(Default::default()) - rb.final_chi2).abs() <= 1e-6 * rb.final_chi2.max(1.0)
    );
    // Re-optimising an unchanged graph reuses the symbolic factorisation and does ~nothing.
    let again = online.optimise(&config).unwrap();
    assert!(again.reused_symbolic && again.iterations <= 2, "{again:?}");
}

#[test]
fn removing_and_downweighting_edges() {
    let (mut g, closures) = lap_graph(130);
    let info = Matrix3::identity() * 10.0;
    let ids: Vec<_> = closures
        .iter()
        .map(|&(i, j, z)| {
            g.add_edge(NodeId(i), NodeId(j), z, info, EdgeKind::LoopClosure)
                .unwrap()
        })
        .collect();
    // A wrong closure drags the solution; removing it restores the clean one.
    let bad = g
        .add_edge(
            NodeId(5),
            NodeId(100),
            Pose2::new(Vector2::new(3.0, 0.0), 1.0),
            info * 10.0,
            EdgeKind::LoopClosure,
        )
        .unwrap();
    let mut clean = g.clone();
    clean.remove_edge(bad).unwrap();
    clean.optimise(&OptimizerConfig::default()).unwrap();
    g.optimise(&OptimizerConfig::default()).unwrap();
    assert!(aligned_position_rmse(clean.poses(), g.poses()) > 0.05);
    g.set_edge_weight(bad, 0.0).unwrap();
    g.optimise(&OptimizerConfig::default()).unwrap();
    assert!(aligned_position_rmse(clean.poses(), g.poses()) < 1e-5);
    assert!(g.remove_edge(bad).is_ok() && g.remove_edge(bad).is_err());
    assert_eq!(g.edge_count(), 129 + ids.len());
}

#[test]
#[ignore = "timing; run in release: cargo test --release -p radar-pose-graph --test pgo_incremental -- --ignored"]
fn city10000_one_new_loop_closure_is_fast() {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        eprintln!("skipping: pose-graph data not found");
        return;
    };
    let full = g2o::read(root.join("city10000.g2o")).unwrap();
    let last = full
        .edges()
        .filter(|(_, e)| e.kind == EdgeKind::LoopClosure)
        .last()
        .map(|(id, e)| (id, e.clone()))
        .unwrap();
    let mut g = full.clone();
    g.remove_edge(last.0).unwrap();
    let config = OptimizerConfig::default();
    g.optimise(&config).unwrap();
    let e = last.1;
    let t0 = Instant::now();
    g.add_edge(e.from, e.to, e.measurement, e.information, e.kind)
        .unwrap();
    let r = g.optimise(&config).unwrap();
    let dt = t0.elapsed();
    eprintln!(
        "city10000 one new loop closure: {:.1} ms, {r:?}",
        dt.as_secs_f64() * 1e3
    );
    // Target 50 ms on an idle 2-core machine; the guard allows for a loaded one.
    assert!(dt.as_secs_f64() <= 0.150, "{dt:?}");
    // Also a new node with its odometry edge and loop closures.
    let mut h = full.clone();
    h.optimise(&config).unwrap();
    let n = h.node_count();
    let prev = h.poses()[n - 1];
    let new = h.add_node(prev * Pose2::new(Vector2::new(1.0, 0.0), 0.0));
    let info = Matrix3::identity() * 100.0;
    let t0 = Instant::now();
    h.add_edge(
        NodeId(n - 1),
        new,
        Pose2::new(Vector2::new(1.0, 0.0), 0.0),
        info,
        EdgeKind::Odometry,
    )
    .unwrap();
    let z = h.poses()[n - 200].inverse() * (prev * Pose2::new(Vector2::new(1.0, 0.0), 0.0));
    h.add_edge(NodeId(n - 200), new, z, info, EdgeKind::LoopClosure)
        .unwrap();
    let r = h.optimise(&config).unwrap();
    let dt = t0.elapsed();
    eprintln!(
        "city10000 new node + loop closure: {:.1} ms, {r:?}",
        dt.as_secs_f64() * 1e3
    );
    // Target 50 ms on an idle 2-core machine; the guard allows for a loaded one.
    assert!(dt.as_secs_f64() <= 0.150, "{dt:?}");
}
