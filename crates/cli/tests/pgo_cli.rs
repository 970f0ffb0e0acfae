//! `radar-slam pgo` end to end: the JSON report on a real benchmark graph, the written g2o
//! file, and a malformed file reported with its line number.

use std::process::Command;

fn radar_slam() -> Command {
    Command::new(env!("CARGO_BIN_EXE_radar-slam"))
}

#[test]
fn csail_reaches_the_reference_minimum_and_writes_a_readable_graph() {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("csail_opt.g2o");
    let run = radar_slam()
        .arg("pgo")
        .arg(root.join("CSAIL.g2o"))
        .arg("-o")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).expect("one JSON object");
    let chi2 = report["final_chi2"].as_f64().unwrap();
    // GTSAM 4.3 reference minimum 40.55 (issue 5); within 0.1 %.
    assert!((chi2 - 40.55).abs() / 40.55 < 1e-3, "final chi2 {chi2}");
    assert_eq!(report["nodes"], 1045);
    assert_eq!(report["edges"], 1172);
    // The optimised file is a valid graph again: re-optimising it starts at the minimum.
    let again = radar_slam()
        .arg("pgo")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(again.status.success());
    let report: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    let initial = report["chi2_before_initialisation"].as_f64().unwrap();
    assert!((initial - chi2).abs() / chi2 < 1e-3, "{initial} vs {chi2}");
}

#[test]
fn the_default_start_reaches_the_lower_minimum_and_reports_it() {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        return;
    };
    let run = |init: Option<&str>| {
        let mut c = radar_slam();
        c.arg("pgo").arg(root.join("MITb.g2o")).arg("--json");
        if let Some(i) = init {
            c.args(["--init", i]);
        }
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("one JSON object")
    };
    // From the file's vertices LM stops at chi2 770.7 on MITb; chordal reaches 41.2.
    let file = run(Some("file"));
    assert_eq!(file["initialisation"], "file");
    assert!(file["final_chi2"].as_f64().unwrap() > 100.0, "{file}");
    let default = run(None);
    assert_eq!(default["initialisation"], "chordal", "{default}");
    let chi2 = default["final_chi2"].as_f64().unwrap();
    assert!(chi2 <= 41.2 * 1.001, "default start: final chi2 {chi2}");
}

#[test]
fn a_malformed_line_is_reported_with_its_number_and_a_non_zero_exit() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.g2o");
    std::fs::write(
        &bad,
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 x\n",
    )
    .unwrap();
    let run = radar_slam().arg("pgo").arg(&bad).output().unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("bad.g2o:3"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
