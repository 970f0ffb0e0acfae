//! Marginal covariance of poses: closed form on a single edge, growth along a chain,
//! shrinkage by a loop closure.

use nalgebra::{Matrix3, Vector2};
use radar_pose_graph::{EdgeKind, NodeId, OptimizerConfig, Pose2, PoseGraph};

#[test]
fn single_edge_matches_closed_form() {
    let mut g = PoseGraph::new();
    let x0 = Pose2::new(Vector2::new(1.0, 2.0), 0.7);
    let z = Pose2::new(Vector2::new(3.0, -1.0), 0.4);
    let a = g.add_node(x0);
    let b = g.add_node(x0 * z);
    let info = Matrix3::new(40.0, 5.0, 1.0, 5.0, 20.0, -2.0, 1.0, -2.0, 300.0);
    g.add_edge(a, b, z, info, EdgeKind::Odometry).unwrap();
    let cov = g.marginal_covariance(b).unwrap();
    // e = t2v(Z^-1 X0^-1 X1); d e / d(x, y, yaw of X1) = blockdiag(R(-(theta0 + thetaz)), 1).
    let r = nalgebra::Rotation2::new(-(0.7 + 0.4));
    let mut j = Matrix3::identity();
    j.fixed_view_mut::<2, 2>(0, 0).copy_from(r.matrix());
    let ji = j.try_inverse().unwrap();
    let expected = ji * info.try_inverse().unwrap() * ji.transpose();
    assert!((cov - expected).abs().max() < 1e-12, "{cov} vs {expected}");
    assert_eq!(g.marginal_covariance(a).unwrap(), Matrix3::zeros());
    assert!(g.marginal_covariance(NodeId(9)).is_err());
}

#[test]
fn chain_uncertainty_grows_and_loop_closure_shrinks_it() {
    let mut g = PoseGraph::new();
    let step = Pose2::new(Vector2::new(1.0, 0.0), 0.1);
    let info = Matrix3::from_diagonal(&nalgebra::Vector3::new(100.0, 100.0, 1000.0));
    g.add_node(Pose2::identity());
    for k in 1..40 {
        let p = g.poses()[k - 1] * step;
        g.add_node(p);
        g.add_edge(NodeId(k - 1), NodeId(k), step, info, EdgeKind::Odometry)
            .unwrap();
    }
    g.optimise(&OptimizerConfig::default()).unwrap();
    let traces: Vec<f64> = (1..40)
        .map(|k| g.marginal_covariance(NodeId(k)).unwrap().trace())
        .collect();
    assert!(traces.windows(2).all(|w| w[1] > w[0]));
    let before = g.marginal_covariance(NodeId(39)).unwrap();
    let z = g.poses()[0].inverse() * g.poses()[39];
    g.add_edge(NodeId(0), NodeId(39), z, info, EdgeKind::LoopClosure)
        .unwrap();
    g.optimise(&OptimizerConfig::default()).unwrap();
    let after = g.marginal_covariance(NodeId(39)).unwrap();
    assert!(
        after.trace() < 0.2 * before.trace(),
        "{} vs {}",
        after.trace(),
        before.trace()
    );
    assert!(after.cholesky().is_some());
}
