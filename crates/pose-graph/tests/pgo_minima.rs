//! Reference minima on the benchmark files (chi2 within 0.1 % of the values GTSAM reaches, or
//! at most the best-known minima with the chordal initialisation). Small and medium files run
//! by default; the large ones are in the ignored tier (and in benches/gtsam_bench.py).

use radar_pose_graph::{g2o, Algorithm, Initialisation, OptimizerConfig, ResidualForm};

fn solve(file: &str, config: OptimizerConfig) -> Option<f64> {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        eprintln!("skipping {file}: pose-graph data not found");
        return None;
    };
    let mut g = g2o::read(root.join(file)).unwrap();
    let r = g.optimise(&config).unwrap();
    assert!(r.converged(), "{file}: {r:?}");
    eprintln!(
        "{file}: chi2 {:.4} in {} iterations, {:?}",
        r.final_chi2, r.iterations, r.time
    );
    Some(r.final_chi2)
}

fn near(file: &str, chi2: Option<f64>, reference: f64) {
    if let Some(c) = chi2 {
        assert!(
            (c - reference).abs() <= 1e-3 * reference,
            "{file}: chi2 {c} vs {reference}"
        );
    }
}

fn at_most(file: &str, chi2: Option<f64>, best_known: f64) {
    if let Some(c) = chi2 {
        assert!(
            c <= best_known * 1.001,
            "{file}: chi2 {c} vs best known {best_known}"
        );
    }
}

fn lm() -> OptimizerConfig {
    OptimizerConfig::default()
}

fn gn() -> OptimizerConfig {
    OptimizerConfig {
        algorithm: Algorithm::GaussNewton,
        ..Default::default()
    }
}

fn chordal() -> OptimizerConfig {
    OptimizerConfig {
        initialisation: Initialisation::Chordal,
        ..Default::default()
    }
}

#[test]
fn csail_lm_gn_and_logmap() {
    near("CSAIL", solve("CSAIL.g2o", lm()), 40.55);
    near("CSAIL", solve("CSAIL.g2o", gn()), 40.55);
    let logmap = OptimizerConfig {
        residual: ResidualForm::Logmap,
        ..Default::default()
    };
    near("CSAIL", solve("CSAIL.g2o", logmap), 40.55);
}

#[test]
fn intel_from_its_vertices() {
    near("intel", solve("intel.g2o", lm()), 45.00);
    near("intel", solve("intel.g2o", gn()), 45.00);
}

#[test]
fn m3500_from_odometry() {
    near("M3500", solve("M3500.g2o", gn()), 137.91);
}

#[test]
fn mitb_needs_the_chordal_initialisation() {
    at_most("MITb", solve("MITb.g2o", chordal()), 41.2);
    // From the file's odometry LM stops in a worse local minimum.
    if let Some(c) = solve("MITb.g2o", lm()) {
        assert!(c > 100.0, "{c}");
    }
}

#[test]
fn best_start_keeps_the_lower_minimum_and_says_which() {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        eprintln!("skipping: pose-graph data not found");
        return;
    };
    let best = OptimizerConfig {
        initialisation: Initialisation::Best,
        ..Default::default()
    };
    // MITb: the file's start stops in a local minimum (> 100), chordal reaches 41.2.
    let mut g = g2o::read(root.join("MITb.g2o")).unwrap();
    let r = g.optimise(&best).unwrap();
    assert!(r.final_chi2 <= 41.2 * 1.001, "MITb: {r:?}");
    assert_eq!(r.initialisation, Initialisation::Chordal);
    // The graph holds the kept solution, not the other start's.
    let held = g.chi2(ResidualForm::G2o);
    assert!(
        (held - r.final_chi2).abs() <= 1e-9 * r.final_chi2,
        "{held} vs {r:?}"
    );
    // intel: both starts reach 45.00, and a tie keeps the file's start.
    let mut g = g2o::read(root.join("intel.g2o")).unwrap();
    let r = g.optimise(&best).unwrap();
    assert!((r.final_chi2 - 45.00).abs() <= 1e-3 * 45.0, "intel: {r:?}");
}

#[test]
fn kitti_00_without_vertices() {
    near("kitti_00", solve("kitti_00.g2o", lm()), 98.32);
}

#[test]
#[ignore = "large files: seconds in debug; run with --ignored (release recommended)"]
fn large_files() {
    near("city10000", solve("city10000.g2o", lm()), 511.99);
    near("city10000", solve("city10000.g2o", gn()), 511.99);
    near("ais2klinik", solve("ais2klinik.g2o", chordal()), 172.8);
    near("M3500", solve("M3500.g2o", lm()), 137.91);
    at_most("M3500a", solve("M3500a.g2o", chordal()), 948.7);
    at_most("M3500b", solve("M3500b.g2o", chordal()), 2055.0);
    at_most("M3500c", solve("M3500c.g2o", chordal()), 2787.0);
}
