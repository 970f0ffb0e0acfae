//! Pose publishing across two processes (issue 8): this test binary spawns itself as the
//! subscriber (`child_process` with `RADAR_IPC_ROLE` set), on a unique service name.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nalgebra::Matrix3;
use radar_io::se2::{pose_from_xyyaw, StampedPose};
use radar_ipc::{ChannelConfig, IpcError, PoseKind, PoseMessage, PosePublisher, PoseSubscriber};

const ROLE: &str = "RADAR_IPC_ROLE";
const SERVICE: &str = "RADAR_IPC_SERVICE";
const OUT: &str = "RADAR_IPC_OUT";
const COUNT: &str = "RADAR_IPC_COUNT";

fn unique_service(test: &str) -> String {
    radar_ipc::unique_service_name(&format!("radar_slam/test/{test}"))
}

/// Pose k: distinct, non-round values in every field; every third one without covariance.
fn pose(k: u64) -> (PoseKind, StampedPose) {
    let t = 1_547_131_046_353_776 + 250_000 * k as i64;
    let kind = if k % 5 == 4 {
        PoseKind::Optimised
    } else {
        PoseKind::Odometry
    };
    let covariance = (k % 3 != 0).then(|| {
        Matrix3::new(
            1e-4 * (k + 1) as f64,
            1e-6,
            2e-6,
            1e-6,
            2e-4,
            3e-6,
            2e-6,
            3e-6,
            1e-5 / (k + 1) as f64,
        )
    });
    let pose = StampedPose {
        radar_timestamp: t,
        timestamp: t + 124_913,
        pose: pose_from_xyyaw(
            0.731 * k as f64,
            -0.0123 * (k * k) as f64,
            (0.017 * k as f64).sin(),
        ),
        covariance,
    };
    (kind, pose)
}

/// A message as one line of exact bits, for comparing across processes.
fn fingerprint(m: &PoseMessage) -> String {
    let mut s = format!(
        "{} {} {} {} {} {} {:x} {:x} {:x}",
        m.sequence,
        m.kind,
        m.flags,
        m.frame_id(),
        m.radar_timestamp,
        m.timestamp,
        m.x.to_bits(),
        m.y.to_bits(),
        m.yaw.to_bits()
    );
    for c in m.covariance {
        s.push_str(&format!(" {:x}", c.to_bits()));
    }
    s
}

fn expected_fingerprint(k: u64) -> String {
    let (kind, p) = pose(k);
    let mut m = PoseMessage::new(kind, kind.default_frame(), &p).unwrap();
    m.sequence = k;
    fingerprint(&m)
}

/// Spawns this test binary as `role`; it writes what it receives to `out`.
fn spawn_child(role: &str, service: &str, out: &Path, count: u64) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "child_process",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(ROLE, role)
        .env(SERVICE, service)
        .env(OUT, out)
        .env(COUNT, count.to_string())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn the child test process")
}

/// Waits until the child has connected (it creates `<out>.ready`).
fn wait_ready(out: &Path, child: &mut Child) {
    let ready = ready_file(out);
    let start = Instant::now();
    while !ready.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("subscriber process exited early: {status}");
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "subscriber never connected"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn ready_file(out: &Path) -> PathBuf {
    out.with_extension("ready")
}

fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("subscriber process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The child side: connect, signal ready, then write `count` received messages (or, with
/// count 0, keep receiving until killed).
#[test]
fn child_process() {
    let Ok(role) = std::env::var(ROLE) else {
        return; // a normal test run: nothing to do
    };
    let service = std::env::var(SERVICE).unwrap();
    let out = PathBuf::from(std::env::var(OUT).unwrap());
    let count: u64 = std::env::var(COUNT).unwrap().parse().unwrap();
    if role == "publisher" {
        // Publishes until killed.
        let publisher = PosePublisher::new(&service, 4).unwrap();
        std::fs::write(ready_file(&out), b"").unwrap();
        for k in 0.. {
            let (kind, p) = pose(k);
            publisher.publish(kind, &p).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    assert_eq!(role, "subscriber");
    let start = Instant::now();
    let subscriber = loop {
        match PoseSubscriber::new(&service) {
            Ok(s) => break s,
            Err(IpcError::NoService { .. }) if start.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => panic!("{e}"),
        }
    };
    std::fs::write(ready_file(&out), b"").unwrap();
    let mut file = std::fs::File::create(&out).unwrap();
    let mut received = 0;
    while count == 0 || received < count {
        if let Some(m) = subscriber.recv_timeout(Duration::from_secs(20)).unwrap() {
            writeln!(file, "{}", fingerprint(&m)).unwrap();
            file.flush().unwrap();
            received += 1;
        } else {
            panic!("no pose within 20 s after {received}");
        }
    }
}

#[test]
fn every_pose_arrives_in_order_with_exact_values() {
    let service = unique_service("order");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("received.txt");
    let publisher = PosePublisher::new(&service, 0).unwrap();
    const N: u64 = 200;
    let mut child = spawn_child("subscriber", &service, &out, N);
    wait_ready(&out, &mut child);
    for k in 0..N {
        let (kind, p) = pose(k);
        assert_eq!(publisher.publish(kind, &p).unwrap(), k);
        std::thread::sleep(Duration::from_micros(200));
    }
    assert!(wait_exit(&mut child, Duration::from_secs(30)).success());
    let lines: Vec<String> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(lines.len() as u64, N);
    for (k, line) in lines.iter().enumerate() {
        assert_eq!(line, &expected_fingerprint(k as u64), "pose {k}");
    }
}

#[test]
fn killing_and_restarting_a_subscriber_does_not_disturb_the_publisher() {
    let service = unique_service("restart");
    let dir = tempfile::tempdir().unwrap();
    let config = ChannelConfig {
        history: 8,
        subscriber_buffer: 32,
        max_subscribers: 4,
        ..ChannelConfig::default()
    };
    let publisher = PosePublisher::with_config(&service, &config).unwrap();
    let publish_for = |duration: Duration, from: u64| -> (u64, Duration) {
        let start = Instant::now();
        let (mut k, mut worst) = (from, Duration::ZERO);
        while start.elapsed() < duration {
            let (kind, p) = pose(k);
            let t = Instant::now();
            assert_eq!(publisher.publish(kind, &p).unwrap(), k);
            worst = worst.max(t.elapsed());
            k += 1;
            std::thread::sleep(Duration::from_micros(500));
        }
        (k, worst)
    };

    // A first subscriber that reads forever, killed mid-stream (its buffer then fills up).
    let first_out = dir.path().join("first.txt");
    let mut first = spawn_child("subscriber", &service, &first_out, 0);
    wait_ready(&first_out, &mut first);
    let (k, worst_before) = publish_for(Duration::from_millis(300), 0);
    first.kill().unwrap();
    first.wait().unwrap();
    let (k, worst_dead) = publish_for(Duration::from_millis(300), k);

    // A restarted subscriber gets the history, then every pose in order.
    let second_out = dir.path().join("second.txt");
    let mut second = spawn_child("subscriber", &service, &second_out, 100);
    wait_ready(&second_out, &mut second);
    let mut k = k;
    let mut worst_after = Duration::ZERO;
    while second.try_wait().unwrap().is_none() {
        let (next, worst) = publish_for(Duration::from_millis(20), k);
        k = next;
        worst_after = worst_after.max(worst);
        assert!(k < 100_000, "second subscriber never finished");
    }
    assert!(second.wait().unwrap().success());

    let first_lines = std::fs::read_to_string(&first_out).unwrap();
    assert!(
        first_lines.lines().count() > 10,
        "first subscriber received poses"
    );
    let sequences: Vec<u64> = std::fs::read_to_string(&second_out)
        .unwrap()
        .lines()
        .map(|l| l.split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(sequences.len(), 100);
    for pair in sequences.windows(2) {
        assert_eq!(
            pair[1],
            pair[0] + 1,
            "second subscriber saw a gap or reordering"
        );
    }
    for (line, &s) in std::fs::read_to_string(&second_out)
        .unwrap()
        .lines()
        .zip(&sequences)
    {
        assert_eq!(line, expected_fingerprint(s));
    }
    // A dead subscriber with a full buffer never blocks the publisher (the bound is loose
    // only for preemption on a loaded machine; measured: under 100 us).
    for (phase, worst) in [
        ("before", worst_before),
        ("dead", worst_dead),
        ("after", worst_after),
    ] {
        assert!(
            worst < Duration::from_millis(250),
            "publish took {worst:?} {phase}"
        );
    }
    eprintln!(
        "published {k} poses; worst publish: {worst_before:?} live, {worst_dead:?} with a dead subscriber, {worst_after:?} after restart"
    );
}

#[test]
fn a_publisher_restarted_after_a_crash_takes_over_its_service() {
    let service = unique_service("crash");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("crashed");
    let mut crashed = spawn_child("publisher", &service, &out, 0);
    wait_ready(&out, &mut crashed);
    std::thread::sleep(Duration::from_millis(50));
    crashed.kill().unwrap(); // SIGKILL: no clean-up ran
    crashed.wait().unwrap();
    // The dead publisher's resources are reclaimed; a new one publishes from sequence 0.
    let publisher = PosePublisher::new(&service, 4).unwrap();
    let subscriber = PoseSubscriber::new(&service).unwrap();
    for k in 0..5 {
        let (kind, p) = pose(k);
        assert_eq!(publisher.publish(kind, &p).unwrap(), k);
    }
    let got: Vec<String> = std::iter::from_fn(|| subscriber.try_recv().unwrap())
        .map(|m| fingerprint(&m))
        .collect();
    assert_eq!(got, (0..5).map(expected_fingerprint).collect::<Vec<_>>());
}
