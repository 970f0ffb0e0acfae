//! Process-to-process pose latency (issue 8): this program publishes poses and starts a copy
//! of itself as the subscriber process, which measures publish -> receive per pose.
//!
//! ```text
//! cargo run --release -p radar-ipc --example latency -- [poses] [interval_us]
//! ```
//! Default 5000 poses, one every 1000 us. Each message carries its send time (UNIX ns, the
//! system clock both processes share) in `radar_timestamp`; the subscriber subtracts it from
//! its clock on receipt. Two subscriber modes run one after the other:
//! - `poll`: [`PoseSubscriber::recv_timeout`] with the default 200 us poll interval (what
//!   `radar-slam listen` does): latency = the hop plus up to one poll interval;
//! - `spin`: `try_recv` in a loop with `yield_now` (the shared-memory hop itself).
//!
//! Also reports the publisher's cost (`publish` call duration) with the subscriber connected.
//! Prints median / p90 / p99 / max in microseconds.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use radar_io::se2::{pose_from_xyyaw, StampedPose};
use radar_ipc::{
    ChannelConfig, IpcError, PoseKind, PoseMessage, PosePublisher, PoseSubscriber,
    FLAG_HAS_COVARIANCE,
};

const CHILD: &str = "RADAR_IPC_LATENCY_CHILD";

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// median, p90, p99, max of `values` (sorted in place), as one line in microseconds.
fn stats_us(values: &mut [f64]) -> String {
    if values.is_empty() {
        return "no samples".into();
    }
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    format!(
        "n {} median {:.1} us, p90 {:.1} us, p99 {:.1} us, max {:.1} us",
        values.len(),
        at(0.5),
        at(0.9),
        at(0.99),
        values[values.len() - 1]
    )
}

/// The subscriber process: receives `count` poses, prints the latency statistics.
fn child(service: &str, mode: &str, count: usize) -> Result<(), Box<dyn std::error::Error>> {
    let start = Instant::now();
    let subscriber = loop {
        match PoseSubscriber::new(service) {
            Ok(s) => break s,
            Err(IpcError::NoService { .. }) if start.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(5))
            }
            Err(e) => return Err(e.into()),
        }
    };
    let mut latencies = Vec::with_capacity(count);
    let mut last = Instant::now();
    while latencies.len() < count && last.elapsed() < Duration::from_secs(3) {
        let message = if mode == "spin" {
            match subscriber.try_recv()? {
                Some(m) => Some(m),
                None => {
                    std::thread::yield_now();
                    None
                }
            }
        } else {
            subscriber.recv_timeout(Duration::from_millis(100))?
        };
        if let Some(m) = message {
            latencies.push((now_ns() - m.radar_timestamp) as f64 * 1e-3);
            last = Instant::now();
        }
    }
    println!(
        "publish -> receive ({mode}, other process): {}",
        stats_us(&mut latencies)
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if let Ok(spec) = std::env::var(CHILD) {
        let mut parts = spec.splitn(3, ' ');
        let (mode, count, service) = (
            parts.next().unwrap_or("poll"),
            parts.next().unwrap_or("0").parse()?,
            parts.next().unwrap_or(""),
        );
        return child(service, mode, count);
    }
    let mut args = std::env::args().skip(1);
    let count: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(5000);
    let interval =
        Duration::from_micros(args.next().map(|a| a.parse()).transpose()?.unwrap_or(1000));
    for mode in ["poll", "spin"] {
        let service = format!("radar_slam/latency/{mode}/{}", std::process::id());
        let config = ChannelConfig {
            history: 0,
            ..ChannelConfig::default()
        };
        let publisher = PosePublisher::with_config(&service, &config)?;
        let mut subscriber_process = Command::new(std::env::current_exe()?)
            .env(CHILD, format!("{mode} {count} {service}"))
            .stdout(Stdio::inherit())
            .spawn()?;
        let start = Instant::now();
        while publisher.subscribers() == 0 {
            if start.elapsed() > Duration::from_secs(20) {
                return Err("the subscriber process never connected".into());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        publisher.update_connections()?;
        std::thread::sleep(Duration::from_millis(50));
        let mut publish_cost = Vec::with_capacity(count);
        let pose = StampedPose {
            radar_timestamp: 0,
            timestamp: 0,
            pose: pose_from_xyyaw(1.0, 2.0, 0.1),
            covariance: None,
        };
        let mut message = PoseMessage::new(PoseKind::Odometry, "odom", &pose)?;
        message.covariance = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-6];
        message.flags |= FLAG_HAS_COVARIANCE;
        let begin = Instant::now();
        for k in 0..count {
            let due = interval * k as u32;
            if let Some(wait) = due.checked_sub(begin.elapsed()) {
                std::thread::sleep(wait);
            }
            let t = Instant::now();
            message.radar_timestamp = now_ns();
            publisher.publish_message(message)?;
            publish_cost.push(t.elapsed().as_secs_f64() * 1e6);
        }
        let status = subscriber_process.wait()?;
        if !status.success() {
            return Err(format!("subscriber process failed: {status}").into());
        }
        println!(
            "publish call ({mode} subscriber connected):      {}",
            stats_us(&mut publish_cost)
        );
    }
    Ok(())
}
