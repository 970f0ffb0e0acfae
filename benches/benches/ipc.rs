//! Shared-memory pose publishing (issue 8): the publisher's cost per pose, and the latency
//! from `publish` to `try_recv` returning it in another thread and in another process
//! (ping-pong / 2; the bench binary starts a copy of itself as the echo process). Per-pose
//! percentiles: `cargo run --release -p radar-ipc --example latency`.
//!
//! `cargo bench -p radar-benches --bench ipc -- --warm-up-time 1 --measurement-time 3`

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion};
use radar_io::se2::{pose_from_xyyaw, StampedPose};
use radar_ipc::{
    ChannelConfig, PoseKind, PoseMessage, PosePublisher, PoseSubscriber, FLAG_HAS_COVARIANCE,
};

fn service(name: &str) -> String {
    format!("radar_slam/bench/{name}/{}", std::process::id())
}

/// A typical message: a pose with a full covariance.
fn message(k: u64) -> PoseMessage {
    let t = 1_547_131_046_353_776 + 250_000 * k as i64;
    let pose = StampedPose {
        radar_timestamp: t,
        timestamp: t + 125_000,
        pose: pose_from_xyyaw(0.5 * k as f64, 0.1, 0.01),
        covariance: None,
    };
    let mut m = PoseMessage::new(PoseKind::Odometry, "odom", &pose).unwrap();
    m.covariance = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-6];
    m.flags |= FLAG_HAS_COVARIANCE;
    m
}

fn publisher_cost(c: &mut Criterion) {
    let mut group = c.benchmark_group("ipc_publish");
    let publisher = PosePublisher::new(&service("alone"), 64).unwrap();
    let mut k = 0;
    group.bench_function("no_subscriber", |b| {
        b.iter(|| {
            k += 1;
            publisher.publish_message(message(k)).unwrap()
        })
    });

    // A subscriber that never reads: its buffer is full, every publish overwrites the oldest.
    let stalled_name = service("stalled");
    let stalled_publisher = PosePublisher::new(&stalled_name, 64).unwrap();
    let _stalled = PoseSubscriber::new(&stalled_name).unwrap();
    group.bench_function("stalled_subscriber", |b| {
        b.iter(|| {
            k += 1;
            stalled_publisher.publish_message(message(k)).unwrap()
        })
    });

    // Publish and receive in the same thread: the shared-memory hop without scheduling.
    let pair_name = service("pair");
    let pair_publisher = PosePublisher::new(&pair_name, 0).unwrap();
    let pair_subscriber = PoseSubscriber::new(&pair_name).unwrap();
    group.bench_function("publish_then_receive_same_thread", |b| {
        b.iter(|| {
            k += 1;
            pair_publisher.publish_message(message(k)).unwrap();
            pair_subscriber.try_recv().unwrap().unwrap()
        })
    });
    group.finish();
}

/// One-way latency between threads: A publishes on `ping`, B (spinning on `try_recv`)
/// republishes on `pong`, A polls until it returns; one-way = round trip / 2. Both poll with
/// `yield_now`, so on a loaded machine the figure includes scheduling delays.
fn latency(c: &mut Criterion) {
    let ping = service("ping");
    let pong = service("pong");
    let config = ChannelConfig {
        history: 0,
        ..ChannelConfig::default()
    };
    let to_echo = PosePublisher::with_config(&ping, &config).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let echo = {
        let (ping, pong, stop) = (ping.clone(), pong.clone(), stop.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let from_main = PoseSubscriber::new(&ping).unwrap();
            let back = PosePublisher::with_config(&pong, &config).unwrap();
            ready_tx.send(()).unwrap();
            while !stop.load(Ordering::Relaxed) {
                if let Some(m) = from_main.try_recv().unwrap() {
                    back.publish_message(m).unwrap();
                } else {
                    std::thread::yield_now();
                }
            }
        });
        ready_rx.recv().unwrap();
        handle
    };
    let from_echo = PoseSubscriber::new(&pong).unwrap();
    to_echo.update_connections().unwrap();
    one_way_latency(c, "ipc_latency_one_way", &to_echo, &from_echo);
    stop.store(true, Ordering::Relaxed);
    echo.join().unwrap();
}

/// Benchmarks half the round trip `to_echo` -> echo -> `from_echo` as `name`.
fn one_way_latency(
    c: &mut Criterion,
    name: &str,
    to_echo: &PosePublisher,
    from_echo: &PoseSubscriber,
) {
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter_custom(|iterations| {
            let mut total = Duration::ZERO;
            for _ in 0..iterations {
                k += 1;
                let start = Instant::now();
                to_echo.publish_message(message(k)).unwrap();
                while from_echo.try_recv().unwrap().is_none() {
                    std::thread::yield_now();
                }
                total += start.elapsed();
            }
            total / 2
        })
    });
}

/// Environment variable that turns this binary into the echo process: "<ping> <pong>".
const ECHO_PROCESS: &str = "RADAR_IPC_BENCH_ECHO";

/// The echo process: republishes every pose from `ping` on `pong` until the `ping`
/// publisher has gone.
fn echo_process(spec: &str) {
    let (ping, pong) = spec.split_once(' ').expect("<ping> <pong>");
    let config = ChannelConfig {
        history: 0,
        ..ChannelConfig::default()
    };
    let back = PosePublisher::with_config(pong, &config).unwrap();
    let from_main = PoseSubscriber::new(ping).unwrap();
    let mut idle = Instant::now();
    loop {
        if let Some(m) = from_main.try_recv().unwrap() {
            back.publish_message(m).unwrap();
            idle = Instant::now();
        } else if !from_main.publisher_connected() || idle.elapsed() > Duration::from_secs(60) {
            return;
        } else {
            std::thread::yield_now();
        }
    }
}

/// One-way latency between processes, as [`latency`] but with the echo in a child process.
fn latency_process(c: &mut Criterion) {
    let ping = service("process_ping");
    let pong = service("process_pong");
    let config = ChannelConfig {
        history: 0,
        ..ChannelConfig::default()
    };
    let to_echo = PosePublisher::with_config(&ping, &config).unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .env(ECHO_PROCESS, format!("{ping} {pong}"))
        .spawn()
        .expect("start the echo process");
    let start = Instant::now();
    let from_echo = loop {
        match PoseSubscriber::new(&pong) {
            Ok(s) if to_echo.subscribers() > 0 => break s,
            _ if start.elapsed() > Duration::from_secs(20) => {
                let _ = child.kill();
                panic!("the echo process never connected");
            }
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
    };
    to_echo.update_connections().unwrap();
    one_way_latency(c, "ipc_latency_one_way_process", &to_echo, &from_echo);
    drop(to_echo);
    if child.wait().is_err() {
        let _ = child.kill();
    }
}

criterion_group!(benches, publisher_cost, latency, latency_process);

fn main() {
    if let Ok(spec) = std::env::var(ECHO_PROCESS) {
        echo_process(&spec);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
