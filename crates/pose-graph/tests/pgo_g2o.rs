//! g2o reading and writing: conventions, initial guesses and every error path.

use std::path::Path;

use nalgebra::{Matrix3, Vector2};
use radar_pose_graph::{g2o, EdgeKind, NodeId, OptimizerConfig, Pose2, PoseGraph, PoseGraphError};

fn parse(text: &str) -> Result<PoseGraph, PoseGraphError> {
    g2o::parse(text, Path::new("test.g2o")).map(|(g, _)| g)
}

fn parse_error(text: &str) -> (usize, String) {
    match parse(text) {
        Err(PoseGraphError::Parse { line, reason, .. }) => (line, reason),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

const INFO: &str = "100 0 0 100 0 1000";

#[test]
fn composes_odometry_when_there_are_no_vertices() {
    let text = format!(
        "EDGE_SE2 0 1 1 0 1.5707963267948966 {INFO}\nEDGE_SE2 1 2 1 0 0 {INFO}\n\
         # loop closure written i > j, and a repeated odometry edge\n\
         EDGE_SE2 2 0 1.1 -0.9 -1.5 {INFO}\nEDGE_SE2 1 2 1.02 0 0 {INFO}\n"
    );
    let g = parse(&text).unwrap();
    assert_eq!(g.node_count(), 3);
    assert_eq!(g.edge_count(), 4);
    let p2 = g.poses()[2];
    assert!(
        (p2.translation.vector - Vector2::new(1.0, 1.0)).norm() < 1e-12,
        "{p2}"
    );
    let kinds: Vec<_> = g.edges().map(|(_, e)| e.kind).collect();
    assert_eq!(
        kinds,
        [
            EdgeKind::Odometry,
            EdgeKind::Odometry,
            EdgeKind::LoopClosure,
            EdgeKind::Odometry
        ]
    );
}

#[test]
fn odometry_chain_is_preferred_over_loop_closures() {
    // Node 3 is reachable directly from 0 by a (wrong) closure, but the chain defines it.
    let text = format!(
        "EDGE_SE2 0 3 5 5 0 {INFO}\nEDGE_SE2 0 1 1 0 0 {INFO}\nEDGE_SE2 1 2 1 0 0 {INFO}\nEDGE_SE2 2 3 1 0 0 {INFO}\n"
    );
    let g = parse(&text).unwrap();
    assert!((g.poses()[3].translation.x - 3.0).abs() < 1e-12);
}

#[test]
fn round_trip_preserves_graph() {
    let text = format!(
        "VERTEX_SE2 10 0 0 0\nVERTEX_SE2 11 1 0.1 0.2\nVERTEX_SE2 12 2 0.3 0.1\n\
         EDGE_SE2 10 11 1 0 0 1 0.5 0.1 2 0.2 3\nEDGE_SE2 11 12 1 0.2 -0.1 {INFO}\nEDGE_SE2 12 10 -2 0 0 {INFO}\nFIX 10\n"
    );
    let (g, ids) = g2o::parse(&text, Path::new("a.g2o")).unwrap();
    assert_eq!(ids, vec![10, 11, 12]);
    assert_eq!(g.anchor(), Some(NodeId(0)));
    let info = g.edges().next().unwrap().1.information;
    assert_eq!(
        info,
        Matrix3::new(1.0, 0.5, 0.1, 0.5, 2.0, 0.2, 0.1, 0.2, 3.0)
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.g2o");
    g2o::write_with_ids(&path, &g, Some(&ids)).unwrap();
    let (h, ids2) = g2o::read_with_ids(&path).unwrap();
    assert_eq!(ids2, ids);
    let close = |p: &Pose2, q: &Pose2| {
        (p.inverse() * q).translation.vector.norm() < 1e-12
            && (p.inverse() * q).rotation.angle().abs() < 1e-12
    };
    assert!(h.poses().iter().zip(g.poses()).all(|(p, q)| close(p, q)));
    assert_eq!(h.edge_count(), 3);
    for ((_, a), (_, b)) in g.edges().zip(h.edges()) {
        assert_eq!(
            (a.from, a.to, a.kind, a.information),
            (b.from, b.to, b.kind, b.information)
        );
        assert!(close(&a.measurement, &b.measurement));
    }
}

#[test]
fn malformed_lines_name_the_line() {
    let ok = format!("EDGE_SE2 0 1 1 0 0 {INFO}\n");
    let (line, reason) = parse_error(&format!("{ok}\nEDGE_SE2 1 2 1 0 {INFO}\n"));
    assert_eq!(line, 3);
    assert!(reason.contains("needs 11 values"), "{reason}");
    let (line, reason) = parse_error(&format!("{ok}VERTEX_SE2 0 0 zero 0\n"));
    assert_eq!(
        (line, reason.contains("bad number 'zero'")),
        (2, true),
        "{reason}"
    );
    let (line, reason) = parse_error(&format!("{ok}EDGE_SE2 1 2 nan 0 0 {INFO}\n"));
    assert_eq!((line, reason.contains("not finite")), (2, true), "{reason}");
    let (line, reason) = parse_error(&format!("{ok}EDGE_SE2 1 2 1 0 0 1 2 0 1 0 1\n"));
    assert_eq!(
        (line, reason.contains("not positive definite")),
        (2, true),
        "{reason}"
    );
    let (line, reason) = parse_error(&format!("{ok}EDGE_SE2 1 2 1 0 0 -1 0 0 1 0 1\n"));
    assert_eq!(
        (line, reason.contains("not positive definite")),
        (2, true),
        "{reason}"
    );
    let (line, reason) = parse_error(&format!("{ok}VERTEX_XY 3 0 0\n"));
    assert_eq!(
        (line, reason.contains("unsupported element")),
        (2, true),
        "{reason}"
    );
    let (line, reason) = parse_error(&format!("{ok}EDGE_SE2 2 2 1 0 0 {INFO}\n"));
    assert_eq!((line, reason.contains("itself")), (2, true), "{reason}");
    let (line, reason) = parse_error("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n");
    assert_eq!((line, reason.contains("twice")), (2, true), "{reason}");
    let (line, _) = parse_error(&format!("{ok}EDGE_SE2 x 2 1 0 0 {INFO}\n"));
    assert_eq!(line, 2);
    let e = parse("FIX 0\n").unwrap_err();
    assert!(matches!(e, PoseGraphError::Empty), "{e:?}");
    let e = g2o::read("/nonexistent/graph.g2o").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/graph.g2o"), "{e}");
}

#[test]
fn disconnected_graphs_are_reported() {
    // Without vertices: the second component cannot be initialised.
    let (_, reason) = parse_error(&format!(
        "EDGE_SE2 0 1 1 0 0 {INFO}\nEDGE_SE2 2 3 1 0 0 {INFO}\n"
    ));
    assert!(reason.contains("disconnected"), "{reason}");
    // With vertices: reading works, optimising says which nodes are cut off.
    let text = format!(
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 5 0 0\nVERTEX_SE2 3 6 0 0\n\
         EDGE_SE2 0 1 1 0 0 {INFO}\nEDGE_SE2 2 3 1 0 0 {INFO}\n"
    );
    let mut g = parse(&text).unwrap();
    let e = g.optimise(&OptimizerConfig::default()).unwrap_err();
    match e {
        PoseGraphError::Disconnected { unreachable, first } => {
            assert_eq!((unreachable, first), (2, NodeId(2)))
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn api_rejects_bad_edges() {
    let mut g = PoseGraph::new();
    let a = g.add_node(Pose2::identity());
    let b = g.add_node(Pose2::identity());
    let z = Pose2::new(Vector2::new(1.0, 0.0), 0.0);
    assert!(matches!(
        g.add_edge(a, a, z, Matrix3::identity(), EdgeKind::Odometry),
        Err(PoseGraphError::SelfLoop(_))
    ));
    assert!(matches!(
        g.add_edge(a, NodeId(7), z, Matrix3::identity(), EdgeKind::Odometry),
        Err(PoseGraphError::UnknownNode(NodeId(7)))
    ));
    assert!(matches!(
        g.add_edge(
            a,
            b,
            z,
            Matrix3::from_diagonal_element(-1.0),
            EdgeKind::Odometry
        ),
        Err(PoseGraphError::NotPositiveDefinite { .. })
    ));
    let mut info = Matrix3::identity();
    info[(0, 1)] = f64::NAN;
    assert!(matches!(
        g.add_edge(a, b, z, info, EdgeKind::Odometry),
        Err(PoseGraphError::NonFinite { .. })
    ));
    let bad = Pose2::new(Vector2::new(f64::INFINITY, 0.0), 0.0);
    assert!(matches!(
        g.add_edge(a, b, bad, Matrix3::identity(), EdgeKind::Odometry),
        Err(PoseGraphError::NonFinite { .. })
    ));
    assert!(g.set_edge_weight(radar_pose_graph::EdgeId(3), 1.0).is_err());
    assert!(matches!(
        PoseGraph::new().optimise(&OptimizerConfig::default()),
        Err(PoseGraphError::Empty)
    ));
}
