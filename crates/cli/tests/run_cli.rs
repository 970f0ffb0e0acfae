//! End-to-end tests of `radar-slam run` and `radar-slam config` through the binary: the real
//! tiny set, a simulated drive without gt, bad inputs, the MCAP read back by Python's `mcap`
//! package, and two runs giving identical outputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_radar-slam"))
}

fn run_ok(args: &[&str]) -> Output {
    let out = bin().args(args).output().expect("radar-slam starts");
    assert!(
        out.status.success(),
        "radar-slam {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn run_err(args: &[&str]) -> String {
    let out = bin().args(args).output().expect("radar-slam starts");
    assert!(!out.status.success(), "radar-slam {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count()
}

/// A short simulated drive (about 32 scans) in `dir`.
fn small_sim(dir: &Path) -> PathBuf {
    let data = dir.join("sim");
    radar_sim::quick_dataset(&data, 8.0, 3, 2.0).unwrap();
    data
}

const OUTPUTS: &[&str] = &[
    "odometry.csv",
    "poses.csv",
    "poses_kitti.txt",
    "poses_tum.txt",
    "loop_closures.csv",
    "run.mcap",
    "trajectory.png",
    "summary.json",
];

#[test]
fn real_tiny_set_gives_every_output_and_metrics() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = run_ok(&[
        "run",
        tiny.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    for f in OUTPUTS {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let s = summary(&out);
    assert_eq!(s["scans_processed"], 11);
    assert_eq!(s["scans_skipped"].as_array().unwrap().len(), 0);
    // 10 relative poses + header; 11 absolute poses.
    assert_eq!(lines(&out.join("odometry.csv")), 11);
    assert_eq!(lines(&out.join("poses.csv")), 11);
    assert_eq!(lines(&out.join("poses_kitti.txt")), 11);
    assert_eq!(lines(&out.join("poses_tum.txt")), 11);
    // The odometry reads back as gt-format CSV with covariances, consecutive scans.
    let odo = radar_io::gt::read_odometry_csv(out.join("odometry.csv")).unwrap();
    assert_eq!(odo.len(), 10);
    assert!(odo.iter().all(|r| r.covariance.is_some()));
    // Metrics against the real gt: the 19 m drive is matched frame by frame within 0.5 m.
    let ate = s["odometry_metrics"]["report"]["ate_rmse_m"]
        .as_f64()
        .unwrap();
    assert!(ate < 0.5, "ATE {ate}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("odometry :") && stdout.contains("ATE"),
        "{stdout}"
    );
}

#[test]
fn simulated_drive_without_gt_runs_without_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    std::fs::remove_dir_all(data.join("gt")).unwrap();
    let out = tmp.path().join("out");
    let o = run_ok(&[
        "run",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    let s = summary(&out);
    let n = s["scans_in_dataset"].as_u64().unwrap();
    assert!(n >= 30, "{n} scans");
    assert_eq!(s["scans_processed"].as_u64().unwrap(), n);
    assert!(s["odometry_metrics"].is_null() && s["optimised_metrics"].is_null());
    assert!(String::from_utf8_lossy(&o.stdout).contains("no ground truth"));
    assert!(out.join("trajectory.png").is_file());
}

#[test]
fn a_corrupt_scan_in_the_middle_is_reported_and_skipped() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    let mut scans: Vec<PathBuf> = std::fs::read_dir(data.join("radar"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    scans.sort();
    let victim = &scans[scans.len() / 2];
    let bytes = std::fs::read(victim).unwrap();
    std::fs::write(victim, &bytes[..bytes.len() / 3]).unwrap(); // truncated PNG
    let out = tmp.path().join("out");
    let o = bin()
        .args(["run", data.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    let name = victim.file_stem().unwrap().to_str().unwrap();
    assert!(
        stderr.contains("skipped scan") && stderr.contains(name),
        "{stderr}"
    );
    let s = summary(&out);
    let skipped = s["scans_skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1);
    assert_eq!(skipped[0]["radar_timestamp"].to_string(), name);
    let n = scans.len();
    assert_eq!(s["scans_processed"].as_u64().unwrap() as usize, n - 1);
    // One relative pose per processed scan after the first, bridging the gap.
    assert_eq!(lines(&out.join("odometry.csv")), n - 1);
    assert!(s["optimised_metrics"].is_object());
}

#[test]
fn bad_inputs_fail_with_a_clear_message() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("no-such-dataset");
    let err = run_err(&[
        "run",
        missing.to_str().unwrap(),
        "-o",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(err.contains("no-such-dataset"), "{err}");
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(empty.join("radar")).unwrap();
    std::fs::write(empty.join("radar.timestamps"), "").unwrap();
    let err = run_err(&[
        "run",
        empty.to_str().unwrap(),
        "-o",
        tmp.path().join("o").to_str().unwrap(),
    ]);
    assert!(err.contains("empty") && err.contains("scan"), "{err}");
    let bad_config = tmp.path().join("bad.toml");
    std::fs::write(&bad_config, "[keyframes]\nmin_distance_mm = 3.0\n").unwrap();
    let err = run_err(&["config", "--check", bad_config.to_str().unwrap()]);
    assert!(err.contains("min_distance_mm"), "{err}");
    std::fs::write(&bad_config, "[output]\nmcap_colour = true\n").unwrap();
    let err = run_err(&["config", "--check", bad_config.to_str().unwrap()]);
    assert!(err.contains("mcap_colour"), "{err}");
    std::fs::write(&bad_config, "[loop_closure]\nmax_chi2 = -1.0\n").unwrap();
    let err = run_err(&["config", "--check", bad_config.to_str().unwrap()]);
    assert!(err.contains("loop_closure.max_chi2"), "{err}");
}

#[test]
fn the_printed_default_configuration_checks_and_is_commented() {
    let o = run_ok(&["config", "--print-default"]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("[keyframes]") && text.contains("[output]"));
    assert!(text.contains("# New keyframe once the path"));
    // every model shipped in models/ is named where its option is documented
    let models = radar_io::test_data::workspace_root().join("models");
    for entry in std::fs::read_dir(&models).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".onnx") {
            assert!(
                text.contains(&format!("models/{name}")),
                "models/{name} is shipped but not listed by config --print-default"
            );
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("default.toml");
    std::fs::write(&path, &text).unwrap();
    run_ok(&["config", "--check", path.to_str().unwrap()]);
}

/// Python's `mcap` reader: topic -> (schema name, message count), or `None` (skipped) when
/// the project's Python environment is absent.
fn python_mcap_counts(path: &Path) -> Option<serde_json::Value> {
    let python = radar_io::test_data::workspace_root().join(".venv/bin/python");
    if !python.is_file() {
        eprintln!(
            "skipped: {} not found (scripts/setup-python.sh)",
            python.display()
        );
        return None;
    }
    let script = r#"
import json, sys
from mcap.reader import make_reader
counts = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        json.loads(message.data)
        c = counts.setdefault(channel.topic, [schema.name, 0])
        c[1] += 1
print(json.dumps(counts))
"#;
    let out = Command::new(python)
        .args(["-c", script, path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python mcap reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn the_mcap_opens_in_python_with_the_expected_channels_and_counts() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    let out = tmp.path().join("out");
    run_ok(&[
        "run",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    let Some(counts) = python_mcap_counts(&out.join("run.mcap")) else {
        return;
    };
    let s = summary(&out);
    let n = s["scans_processed"].as_u64().unwrap();
    let expect = [
        // One image every output.mcap_image_every_scans (default 4) scans.
        (
            "/radar/image",
            "foxglove.CompressedImage",
            Some(n.div_ceil(4)),
        ),
        ("/slam/pose", "foxglove.PoseInFrame", Some(n)),
        ("/slam/odometry_pose", "foxglove.PoseInFrame", Some(n)),
        ("/radar/keypoints", "foxglove.PointCloud", Some(n)),
        (
            "/slam/odometry_health",
            "radar_slam.OdometryHealth",
            Some(n),
        ),
        ("/slam/trajectory", "foxglove.PosesInFrame", None),
        ("/slam/loop_closures", "foxglove.SceneUpdate", None),
    ];
    for (topic, schema, count) in expect {
        let c = &counts[topic];
        assert_eq!(c[0], schema, "{topic}");
        let got = c[1].as_u64().unwrap();
        if let Some(n) = count {
            assert_eq!(got, n, "{topic}");
        }
        assert!(got >= 1, "{topic}");
        assert_eq!(s["mcap_messages"][topic].as_u64().unwrap(), got, "{topic}");
    }
    assert_eq!(counts.as_object().unwrap().len(), expect.len());
}

#[test]
fn two_runs_give_identical_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    for o in [&a, &b] {
        run_ok(&[
            "run",
            data.to_str().unwrap(),
            "-o",
            o.to_str().unwrap(),
            "-q",
        ]);
    }
    // every output but summary.json, which holds timings
    for f in OUTPUTS.iter().filter(|f| **f != "summary.json") {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs between two runs"
        );
    }
}

#[test]
fn published_poses_reach_a_listener() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let service = format!("radar-slam-test-run-publish-{}", std::process::id());
    // 11 scans x (odometry + optimised) + the final optimised trajectory (11).
    let listener = bin()
        .args([
            "listen",
            &service,
            "--json",
            "--count",
            "33",
            "--timeout",
            "60",
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = tmp.path().join("out");
    run_ok(&[
        "run",
        tiny.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
        "--publish",
        &service,
    ]);
    let received = listener.wait_with_output().unwrap();
    assert!(received.status.success(), "listener failed");
    let rows: Vec<serde_json::Value> = String::from_utf8(received.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 33);
    let odometry = rows.iter().filter(|r| r["kind"] == "odometry").count();
    assert_eq!(odometry, 11);
    // The last optimised pose is the last line of poses_tum.txt.
    let tum = std::fs::read_to_string(out.join("poses_tum.txt")).unwrap();
    let last: Vec<f64> = tum
        .lines()
        .last()
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    let x = rows[32]["x"].as_f64().unwrap();
    assert!((x - last[1]).abs() < 1e-6, "{x} vs {}", last[1]);
}

#[test]
fn ctrl_c_stops_cleanly_with_valid_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("sim");
    radar_sim::quick_dataset(&data, 25.0, 5, 2.0).unwrap();
    let out = tmp.path().join("out");
    let mut child = bin()
        .args([
            "run",
            data.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Interrupt once some scans are done.
    let csv = out.join("odometry.csv");
    let started = std::time::Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 12 {
        assert!(started.elapsed().as_secs() < 120, "run did not progress");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    assert!(child.wait().unwrap().success());
    let s = summary(&out);
    assert_eq!(s["interrupted"], true);
    let processed = s["scans_processed"].as_u64().unwrap() as usize;
    assert!(processed < s["scans_in_dataset"].as_u64().unwrap() as usize);
    assert_eq!(lines(&csv), processed); // header + processed - 1 rows
    assert_eq!(lines(&out.join("poses_kitti.txt")), processed);
    if let Some(counts) = python_mcap_counts(&out.join("run.mcap")) {
        assert_eq!(
            counts["/slam/pose"][1].as_u64().unwrap() as usize,
            processed
        );
    }
}
