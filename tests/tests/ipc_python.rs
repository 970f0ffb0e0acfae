//! A Python subscriber (PyPI `iceoryx2`, `crates/ipc/examples/listen.py`) reads what the Rust
//! `PosePublisher` sends: the `#[repr(C)]` layout and type name agree across languages.
//! Skipped (with a message) without `.venv` or its `iceoryx2` package, unless
//! `RADAR_SLAM_REQUIRE_REAL_DATA=1`.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nalgebra::Matrix3;
use radar_io::se2::{pose_from_xyyaw, StampedPose};
use radar_ipc::{PoseKind, PosePublisher};

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `.venv/bin/python` when it can import iceoryx2; otherwise skip (or fail in CI).
fn python_with_iceoryx2() -> Option<PathBuf> {
    let python = workspace().join(".venv/bin/python");
    let ok = python.is_file()
        && Command::new(&python)
            .args(["-c", "import iceoryx2"])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        return Some(python);
    }
    let why = format!(
        "{} cannot import iceoryx2 (run scripts/setup-python.sh)",
        python.display()
    );
    if std::env::var("RADAR_SLAM_REQUIRE_REAL_DATA").as_deref() == Ok("1") {
        panic!("required (RADAR_SLAM_REQUIRE_REAL_DATA=1): {why}");
    }
    eprintln!("skipped: {why}");
    None
}

fn pose(k: u64) -> StampedPose {
    let t = 1_547_131_046_353_776 + 250_000 * k as i64;
    StampedPose {
        radar_timestamp: t,
        timestamp: t + 124_913,
        pose: pose_from_xyyaw(1.25 * k as f64, -0.5 * k as f64, 0.01 * k as f64),
        covariance: (k % 2 == 0).then(|| Matrix3::from_diagonal(&[1e-4, 2e-4, 3e-6].into())),
    }
}

#[test]
fn python_subscriber_reads_rust_poses() {
    let Some(python) = python_with_iceoryx2() else {
        return;
    };
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let service = format!("radar_slam/test/python/{}/{nanos}", std::process::id());
    const N: u64 = 10;
    // Everything is published before Python starts: it arrives as history on connecting.
    let publisher = PosePublisher::new(&service, N as usize).unwrap();
    for k in 0..N {
        let kind = if k == N - 1 {
            PoseKind::Optimised
        } else {
            PoseKind::Odometry
        };
        publisher.publish(kind, &pose(k)).unwrap();
    }
    let mut child = Command::new(python)
        .arg(workspace().join("crates/ipc/examples/listen.py"))
        .args([service.as_str(), &N.to_string(), "--json"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        // New subscribers get their history when the publisher updates its connections.
        publisher.update_connections().unwrap();
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "python subscriber hung"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success());
    let lines: Vec<serde_json::Value> = String::from_utf8(output.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len() as u64, N);
    for (k, line) in lines.iter().enumerate() {
        let k = k as u64;
        let expected = pose(k);
        assert_eq!(line["sequence"], k);
        assert_eq!(line["radar_timestamp"], expected.radar_timestamp);
        assert_eq!(line["timestamp"], expected.timestamp);
        let kind = if k == N - 1 { "optimised" } else { "odometry" };
        assert_eq!(line["kind"], kind);
        assert_eq!(line["frame_id"], if k == N - 1 { "map" } else { "odom" });
        let close = |key: &str, want: f64| {
            let got = line[key].as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{key}: {got} != {want}"
            );
        };
        close("x", 1.25 * k as f64);
        close("y", -0.5 * k as f64);
        close("yaw", 0.01 * k as f64);
        match expected.covariance {
            Some(c) => {
                let got: Vec<f64> = line["covariance"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let want: Vec<f64> = c.transpose().iter().copied().collect(); // row-major
                assert_eq!(got.len(), 9);
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() <= 1e-15, "covariance {got:?} != {want:?}");
                }
            }
            None => assert!(line["covariance"].is_null()),
        }
    }
}
