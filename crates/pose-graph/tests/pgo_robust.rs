//! Robustness to wrong loop closures: random false closures (10, 25, 50 % of the true ones)
//! added to M3500 (and city10000, ignored tier); the outlier-rejecting solve must stay within
//! 0.1 m ATE of the clean solution and reject every injected closure.

use radar_pose_graph::metrics::aligned_position_rmse;
use radar_pose_graph::outliers::inject_false_loop_closures;
use radar_pose_graph::{g2o, EdgeKind, OptimizerConfig, OutlierRejectionConfig};

fn check(file: &str, fractions: &[f64]) {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        eprintln!("skipping: pose-graph data not found");
        return;
    };
    let original = g2o::read(root.join(file)).unwrap();
    let config = OptimizerConfig::default();
    let mut clean = original.clone();
    let report = clean.optimise(&config).unwrap();
    assert!(report.converged(), "{report:?}");
    let closures = original
        .edges()
        .filter(|(_, e)| e.kind == EdgeKind::LoopClosure)
        .count();
    for &fraction in fractions {
        let mut g = original.clone();
        let count = (closures as f64 * fraction).round() as usize;
        let injected = inject_false_loop_closures(&mut g, count, 7).unwrap();
        let r = g
            .optimise_rejecting_outliers(&config, &OutlierRejectionConfig::default())
            .unwrap();
        let ate = aligned_position_rmse(clean.poses(), g.poses());
        let caught = r.rejected.iter().filter(|id| injected.contains(id)).count();
        eprintln!(
            "{file} +{:.0} % ({count} false): ATE vs clean {ate:.4} m, rejected {} ({caught} false), \
             chi2 {:.3} (clean {:.3}), {:.0} ms",
            fraction * 100.0,
            r.rejected.len(),
            r.refined.final_chi2,
            report.final_chi2,
            r.total_time.as_secs_f64() * 1e3
        );
        assert!(ate < 0.1, "ATE {ate} m with {fraction} false closures");
        assert_eq!(caught, injected.len(), "every injected closure is rejected");
    }
}

#[test]
fn m3500_survives_false_loop_closures() {
    check("M3500.g2o", &[0.1, 0.25, 0.5]);
}

#[test]
#[ignore = "city10000: several seconds; run with --ignored (also in the bench report)"]
fn city10000_survives_false_loop_closures() {
    check("city10000.g2o", &[0.1, 0.25, 0.5]);
}
