//! `radar-slam calibrate` through the binary on the real tiny set: it reaches the target mean
//! Mahalanobis distance, writes a configuration that uses the temperature it found, and the
//! distance it starts from is the one `eval` reports for `odometry`'s output with the same
//! configuration (frame-to-keyframe matches included: the calibration sees the volumes the
//! run's covariances come from).

use std::process::Command;

fn run_ok(args: &[&str]) -> Vec<u8> {
    let out = Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(args)
        .output()
        .expect("radar-slam starts");
    assert!(
        out.status.success(),
        "radar-slam {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn json(args: &[&str]) -> serde_json::Value {
    serde_json::from_slice(&run_ok(args)).expect("one JSON object on stdout")
}

#[test]
fn calibration_reaches_the_target_and_agrees_with_eval() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let tiny = tiny.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("dense.toml");
    let config = config.to_str().unwrap();
    let cal = json(&["calibrate", tiny, "-o", config, "--json"]);
    assert_eq!(cal["frames"], 10);
    assert!(
        (cal["mean_d2_after"].as_f64().unwrap() - 3.0).abs() < 0.05,
        "{cal}"
    );
    let written =
        radar_odom::DenseOdometryConfig::from_toml_str(&std::fs::read_to_string(config).unwrap())
            .unwrap();
    assert_eq!(
        written.matcher.beta_cov,
        cal["beta_cov_after"].as_f64().unwrap()
    );

    // the default configuration's d^2, as the run reports it
    let odom = dir.path().join("odometry.csv");
    let odom = odom.to_str().unwrap();
    run_ok(&["odometry", tiny, "-o", odom, "-q"]);
    let eval = json(&["eval", tiny, odom, "--json"]);
    let reported = eval["report"]["sequences"][0]["mahalanobis"]["d2"]["mean"]
        .as_f64()
        .unwrap();
    let before = cal["mean_d2_before"].as_f64().unwrap();
    assert!(
        (reported / before - 1.0).abs() < 0.02,
        "eval {reported} vs calibrate {before}"
    );

    // and the calibrated configuration's, which must be the target
    run_ok(&["odometry", tiny, "-c", config, "-o", odom, "-q"]);
    let eval = json(&["eval", tiny, odom, "--json"]);
    let calibrated = eval["report"]["sequences"][0]["mahalanobis"]["d2"]["mean"]
        .as_f64()
        .unwrap();
    assert!(
        (calibrated / 3.0 - 1.0).abs() < 0.02,
        "eval d^2 {calibrated} with the calibrated beta_cov"
    );
}
