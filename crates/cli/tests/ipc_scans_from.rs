//! `radar-slam run --scans-from <service>` (issue 8), two processes: this test replays a
//! simulated dataset folder into a scan service (radar-ipc's replay, as
//! `crates/ipc/examples/replay.rs` does) while the `radar-slam` binary consumes it. The
//! trajectory must be the one `radar-slam run <folder>` computes, bit for bit; a replayer
//! that goes away or is killed mid-stream and a silent service must still end the run with
//! valid outputs.
//!
//! (Here rather than in `tests/tests/`: only this package's tests get the freshly built
//! binary, `CARGO_BIN_EXE_radar-slam`.)

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use radar_io::Dataset;
use radar_ipc::replay::{replay_dataset, ReplayOptions};
use radar_ipc::{Overflow, ScanPublisher};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_radar-slam"))
}

fn unique_service(test: &str) -> String {
    radar_ipc::unique_service_name(&format!("radar_slam/test/scans_from/{test}"))
}

/// A short simulated drive (about 24 scans, full-size scans) in `dir`.
fn small_sim(dir: &Path) -> PathBuf {
    let data = dir.join("sim");
    radar_sim::quick_dataset(&data, 6.0, 5, 2.0).unwrap();
    data
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn assert_ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Starts `radar-slam run --scans-from service -o out` with `extra` arguments.
fn spawn_consumer(service: &str, out: &Path, extra: &[&str]) -> Child {
    bin()
        .args(["run", "--scans-from", service, "-o"])
        .arg(out)
        .args(["-q", "-c"])
        .arg(quick_config(out.parent().unwrap()))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("radar-slam starts")
}

/// A configuration without the MCAP and the plot (not what this test is about; faster).
fn quick_config(dir: &Path) -> PathBuf {
    let path = dir.join("quick.toml");
    std::fs::write(&path, "[output]\nmcap = false\nplot = false\n").unwrap();
    path
}

/// Waits for `child` to exit (killing it after `limit`) and returns its output.
fn finish(child: Child, limit: Duration) -> Output {
    let id = child.id();
    let start = Instant::now();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    loop {
        if let Ok(out) = rx.try_recv() {
            return out.unwrap();
        }
        if start.elapsed() > limit {
            let _ = Command::new("kill").arg(id.to_string()).status();
            panic!("radar-slam run --scans-from did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

const TRAJECTORY_FILES: &[&str] = &[
    "odometry.csv",
    "poses.csv",
    "poses_kitti.txt",
    "poses_tum.txt",
    "loop_closures.csv",
];

#[test]
fn a_replay_through_shared_memory_gives_the_folder_trajectory_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    let dataset = Dataset::open(&data).unwrap();

    let from_folder = tmp.path().join("folder");
    let out = bin()
        .arg("run")
        .arg(&data)
        .arg("-o")
        .arg(&from_folder)
        .args(["-q", "-c"])
        .arg(quick_config(tmp.path()))
        .output()
        .unwrap();
    assert_ok(&out, "radar-slam run <folder>");

    let service = unique_service("same");
    let from_shm = tmp.path().join("shm");
    let gt = data.join("gt/radar_odometry.csv");
    let gt = gt.to_str().unwrap();
    let consumer = spawn_consumer(&service, &from_shm, &["--gt", gt, "--idle-timeout", "60"]);
    let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
    let options = ReplayOptions {
        speed: 10.0,
        wait_for_subscriber: Some(Duration::from_secs(30)),
        ..ReplayOptions::default()
    };
    let report = replay_dataset(&dataset, &mut publisher, &options).unwrap();
    let out = finish(consumer, Duration::from_secs(120));
    assert_ok(&out, "radar-slam run --scans-from");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(&format!(
            "{} received, 0 dropped (published but never received), ended: end of stream",
            dataset.len()
        )),
        "{stdout}"
    );
    eprintln!("{report:?}\n{stdout}");

    for file in TRAJECTORY_FILES {
        let a = std::fs::read(from_folder.join(file)).unwrap();
        let b = std::fs::read(from_shm.join(file)).unwrap();
        assert!(
            a == b,
            "{file} differs between the folder and the shared-memory run"
        );
    }
    let (a, b) = (summary(&from_folder), summary(&from_shm));
    assert_eq!(a["scans_processed"], dataset.len());
    assert_eq!(b["scans_processed"], a["scans_processed"]);
    assert_eq!(b["scans_in_dataset"], a["scans_in_dataset"]);
    // a blocking replay never drops
    assert_eq!(b["scans_dropped"], 0);
    assert_eq!(b["dataset"], format!("iceoryx2:{service}"));
    // --gt gives the same metrics as the dataset's own gt.
    assert!(a["odometry_metrics"].is_object(), "{a}");
    assert_eq!(b["odometry_metrics"], a["odometry_metrics"]);
    assert_eq!(b["optimised_metrics"], a["optimised_metrics"]);
}

#[test]
fn a_replayer_dying_mid_stream_or_a_silent_service_still_ends_with_valid_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    let dataset = Dataset::open(&data).unwrap();

    // The replayer sends 8 scans and goes away without an end-of-stream marker.
    let service = unique_service("gone");
    let out_dir = tmp.path().join("gone");
    let consumer = spawn_consumer(&service, &out_dir, &[]);
    {
        let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
        let options = ReplayOptions {
            speed: f64::INFINITY,
            wait_for_subscriber: Some(Duration::from_secs(30)),
            max_scans: Some(8),
            end_of_stream: false,
        };
        assert_eq!(
            replay_dataset(&dataset, &mut publisher, &options)
                .unwrap()
                .scans,
            8
        );
    }
    let out = finish(consumer, Duration::from_secs(60));
    assert_ok(&out, "radar-slam run --scans-from (publisher gone)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ended: the publisher has gone"), "{stdout}");
    let s = summary(&out_dir);
    assert_eq!(s["scans_processed"], 8, "{s}");
    assert!(s["odometry_metrics"].is_null(), "no gt given: {s}");
    let poses = std::fs::read_to_string(out_dir.join("poses.csv")).unwrap();
    assert_eq!(poses.lines().count(), 7 + 1, "header + 7 relative poses");

    // Nobody ever publishes: --idle-timeout ends the run, with empty but valid outputs.
    let silent = tmp.path().join("silent");
    let start = Instant::now();
    let consumer = spawn_consumer(
        &unique_service("silent"),
        &silent,
        &["--idle-timeout", "0.5"],
    );
    let out = finish(consumer, Duration::from_secs(30));
    assert!(start.elapsed() < Duration::from_secs(20));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "no service is an error: {stdout}");
    assert!(stderr.contains("no service"), "{stderr}");
    assert_eq!(summary(&silent)["scans_processed"], 0);
}

/// Environment variables of the replayer child process (this test binary started again).
const REPLAYER_DATASET: &str = "RADAR_SCANS_FROM_REPLAYER_DATASET";
const REPLAYER_SERVICE: &str = "RADAR_SCANS_FROM_REPLAYER_SERVICE";

/// The replayer child: replays its dataset at real time without an end-of-stream marker,
/// until killed. A normal test run does nothing here.
#[test]
fn replayer_child_process() {
    let (Ok(data), Ok(service)) = (
        std::env::var(REPLAYER_DATASET),
        std::env::var(REPLAYER_SERVICE),
    ) else {
        return;
    };
    let dataset = Dataset::open(data).unwrap();
    let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
    let options = ReplayOptions {
        speed: 1.0,
        wait_for_subscriber: Some(Duration::from_secs(30)),
        max_scans: None,
        end_of_stream: false,
    };
    replay_dataset(&dataset, &mut publisher, &options).unwrap();
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn a_killed_replayer_process_ends_the_run_with_valid_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_sim(tmp.path());
    let service = unique_service("killed");
    let out_dir = tmp.path().join("killed");
    let consumer = spawn_consumer(&service, &out_dir, &[]);
    let mut replayer = Command::new(std::env::current_exe().unwrap())
        .args(["replayer_child_process", "--exact", "--nocapture"])
        .env(REPLAYER_DATASET, &data)
        .env(REPLAYER_SERVICE, &service)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it (SIGKILL: no clean-up) once the run has processed a few scans.
    let start = Instant::now();
    let rows = || {
        std::fs::read_to_string(out_dir.join("odometry.csv"))
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0)
    };
    while rows() < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run never got scans"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    replayer.kill().unwrap();
    replayer.wait().unwrap();
    let killed_at = Instant::now();
    let out = finish(consumer, Duration::from_secs(30));
    assert_ok(&out, "radar-slam run --scans-from (publisher killed)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ended: the publisher has gone"), "{stdout}");
    // Found dead within the dead-node check period plus a poll, not on a timeout.
    assert!(
        killed_at.elapsed() < radar_ipc::DEAD_NODE_CHECK * 5 + Duration::from_secs(3),
        "{:?}",
        killed_at.elapsed()
    );
    let processed = summary(&out_dir)["scans_processed"].as_u64().unwrap();
    assert!(processed >= 4, "{processed} scans");
    let poses = std::fs::read_to_string(out_dir.join("poses.csv")).unwrap();
    assert_eq!(poses.lines().count() as u64, processed);
}

#[test]
fn scans_from_refuses_a_dataset_folder_too_and_gt_without_it() {
    let out = bin()
        .args(["run", "some/folder", "--scans-from", "radar_slam/x"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let out = bin()
        .args(["run", "some/folder", "--gt", "gt.csv"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let out = bin().args(["run"]).output().unwrap();
    assert!(!out.status.success(), "a dataset or --scans-from is needed");
}
