//! `radar-slam listen`: print poses published over shared memory by `radar-slam run --publish`.
//!
//! Text mode prints a header and one row per pose; `--json` prints one JSON object per pose
//! per line (JSON Lines) and nothing else on stdout. Status (waiting, dropped poses, publisher
//! gone) goes to stderr.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use radar_ipc::{IpcError, PoseMessage, PoseSubscriber, ReceiveConfig};

/// How long to keep listening after the publisher has gone, for poses still in flight.
const PUBLISHER_GONE_GRACE: Duration = Duration::from_secs(2);

/// Arguments of `radar-slam listen`.
#[derive(clap::Args)]
pub struct Args {
    /// iceoryx2 service name, as given to `radar-slam run --publish`.
    pub service: String,
    /// One JSON object per pose and line (JSON Lines) instead of text rows.
    #[arg(long)]
    pub json: bool,
    /// Exit after this many poses.
    #[arg(long)]
    pub count: Option<u64>,
    /// Seconds to wait for the publisher and for each pose (default: forever). With
    /// `--count`, running out of time before the count is reached is an error.
    #[arg(long)]
    pub timeout: Option<f64>,
    /// Poses of history to request on joining (default: all the publisher keeps).
    #[arg(long)]
    pub history: Option<usize>,
}

/// Runs `radar-slam listen`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let timeout = args
        .timeout
        .map(|t| {
            anyhow::ensure!(
                t.is_finite() && t > 0.0,
                "--timeout must be positive seconds, got {t}"
            );
            Ok(Duration::from_secs_f64(t))
        })
        .transpose()?;
    let config = ReceiveConfig {
        history: args.history,
        ..ReceiveConfig::default()
    };
    let Some(subscriber) = connect(&args.service, &config, timeout)? else {
        return out_of_time(&args, 0);
    };
    eprintln!("listening on {}", args.service);

    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if !args.json && write_line(&mut out, TEXT_HEADER)?.is_none() {
        return Ok(());
    }
    let mut received = 0u64;
    let mut expected_sequence = None;
    let mut last_pose = Instant::now();
    while args.count.is_none_or(|c| received < c) {
        let Some(message) = subscriber.recv_timeout(Duration::from_millis(50))? else {
            let idle = last_pose.elapsed();
            if timeout.is_some_and(|t| idle >= t) {
                return out_of_time(&args, received);
            }
            if !subscriber.publisher_connected() && idle >= PUBLISHER_GONE_GRACE {
                eprintln!(
                    "publisher on {} has gone after {received} poses",
                    args.service
                );
                return Ok(());
            }
            continue;
        };
        if let Some(expected) = expected_sequence {
            if message.sequence > expected {
                eprintln!(
                    "missed {} poses (sequence {expected}..{}): this listener was too slow",
                    message.sequence - expected,
                    message.sequence - 1
                );
            } else if message.sequence < expected {
                eprintln!(
                    "sequence restarted at {}: a new publisher",
                    message.sequence
                );
            }
        }
        expected_sequence = Some(message.sequence + 1);
        let line = if args.json {
            json_line(&message)?
        } else {
            text_line(&message)?
        };
        if write_line(&mut out, &line)?.is_none() {
            return Ok(()); // stdout closed (e.g. `| head`): a normal end
        }
        received += 1;
        last_pose = Instant::now();
    }
    Ok(())
}

/// Connects, waiting for the publisher to create the service; `None` when `timeout` passed.
fn connect(
    service: &str,
    config: &ReceiveConfig,
    timeout: Option<Duration>,
) -> anyhow::Result<Option<PoseSubscriber>> {
    let start = Instant::now();
    let mut announced = false;
    loop {
        match PoseSubscriber::with_config(service, config) {
            Ok(subscriber) => return Ok(Some(subscriber)),
            Err(IpcError::NoService { .. }) => {
                if timeout.is_some_and(|t| start.elapsed() >= t) {
                    return Ok(None);
                }
                if !announced {
                    eprintln!("waiting for a publisher on {service} ...");
                    announced = true;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(e).context("radar-slam listen"),
        }
    }
}

/// The end of a `--timeout`: an error when `--count` was not reached.
fn out_of_time(args: &Args, received: u64) -> anyhow::Result<()> {
    match args.count {
        Some(count) => anyhow::bail!(
            "timed out on {} after {received} of {count} poses (--timeout {} s)",
            args.service,
            args.timeout.unwrap_or_default()
        ),
        None => {
            eprintln!(
                "no pose for {} s on {}; stopping",
                args.timeout.unwrap_or_default(),
                args.service
            );
            Ok(())
        }
    }
}

/// Writes one line; `None` when stdout has been closed by the reader.
fn write_line(out: &mut impl Write, line: &str) -> anyhow::Result<Option<()>> {
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Ok(()) => Ok(Some(())),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(None),
        Err(e) => Err(e).context("writing to stdout"),
    }
}

const TEXT_HEADER: &str =
    "# sequence kind frame radar_timestamp_us mid_timestamp_us x_m y_m yaw_deg sd_x_m sd_y_m sd_yaw_deg";

/// One text row; standard deviations are `-` when the covariance is unknown.
fn text_line(m: &PoseMessage) -> anyhow::Result<String> {
    let sd = match m.covariance() {
        Some(c) => format!(
            "{:.4} {:.4} {:.4}",
            c[(0, 0)].max(0.0).sqrt(),
            c[(1, 1)].max(0.0).sqrt(),
            c[(2, 2)].max(0.0).sqrt().to_degrees()
        ),
        None => "- - -".to_string(),
    };
    Ok(format!(
        "{} {} {} {} {} {:.4} {:.4} {:.4} {sd}",
        m.sequence,
        m.pose_kind()?.as_str(),
        m.frame_id(),
        m.radar_timestamp,
        m.timestamp,
        m.x,
        m.y,
        m.yaw.to_degrees()
    ))
}

/// One JSON object: metres, radians, UNIX microseconds; `covariance` is the row-major 3x3
/// over (x, y, yaw) or null.
fn json_line(m: &PoseMessage) -> anyhow::Result<String> {
    let covariance = m.covariance().map(|c| {
        (0..3)
            .map(|r| (0..3).map(|k| c[(r, k)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    });
    let value = serde_json::json!({
        "sequence": m.sequence,
        "kind": m.pose_kind()?.as_str(),
        "frame_id": m.frame_id(),
        "radar_timestamp": m.radar_timestamp,
        "timestamp": m.timestamp,
        "x": m.x,
        "y": m.y,
        "yaw": m.yaw,
        "covariance": covariance,
        // prior-map poses (`run --map --publish`): anchored to the map, or odometry only
        "localised": (m.pose_kind()? == radar_ipc::PoseKind::Localised).then(|| m.localised()),
    });
    Ok(value.to_string())
}
