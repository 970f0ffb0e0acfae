//! Replays a dataset folder (Oxford layout) into a scan service, for
//! `radar-slam run --scans-from <service>` or any other consumer.
//!
//! ```text
//! cargo run --release -p radar-ipc --example replay -- <dataset> <service> \
//!     [--rate <N>|max] [--drop] [--buffer <scans>] [--max-scans <N>] [--wait <seconds>] [--no-end]
//! ```
//! - `--rate`: multiple of real time (default 1; `max` = as fast as the consumer goes).
//! - Back-pressure: by default nothing is dropped: the replay waits when the consumer's
//!   buffer is full (`Overflow::Block`) and reports how many scans went out late. `--drop`
//!   behaves like a live sensor instead: the replay keeps time and a slow consumer loses its
//!   oldest scans (it counts them from the gaps in the sequence numbers). `--buffer`: scans
//!   each consumer buffers (default `SCAN_BUFFER` = 4).
//! - Waits up to `--wait` seconds (default 10) for a consumer before the first scan.
//! - After the last scan it sends the end-of-stream marker (`--no-end`: it does not, and
//!   the consumer ends when it sees the publisher gone or on its idle timeout).
//!
//! Prints one line: scans sent, wall time, achieved rate (x real time, scans/s), late scans
//! and the most the replay fell behind its schedule.

use std::time::Duration;

use radar_ipc::replay::{replay_dataset, ReplayOptions};
use radar_ipc::{Overflow, ScanPublisher, SCAN_BUFFER};

const USAGE: &str = "usage: replay <dataset> <service> [--rate <N>|max] [--drop] [--buffer <scans>] [--max-scans <N>] [--wait <seconds>] [--no-end]";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut positional = Vec::new();
    let mut options = ReplayOptions::default();
    let mut overflow = Overflow::Block;
    let mut buffer = SCAN_BUFFER;
    while let Some(arg) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| format!("{arg} needs a value\n{USAGE}"))
        };
        match arg.as_str() {
            "--rate" => {
                options.speed = match value()?.as_str() {
                    "max" => f64::INFINITY,
                    s => s.parse().map_err(|e| format!("--rate {s}: {e}"))?,
                }
            }
            "--drop" => overflow = Overflow::DropOldest,
            "--buffer" => buffer = value()?.parse()?,
            "--max-scans" => options.max_scans = Some(value()?.parse()?),
            "--wait" => {
                options.wait_for_subscriber = Some(Duration::from_secs_f64(value()?.parse()?))
            }
            "--no-end" => options.end_of_stream = false,
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            s if s.starts_with("--") => return Err(format!("unknown option {s}\n{USAGE}").into()),
            _ => positional.push(arg),
        }
    }
    let [dataset, service] = positional.as_slice() else {
        return Err(USAGE.into());
    };
    let dataset = radar_io::Dataset::open(dataset.as_str())?;
    let mut publisher = ScanPublisher::with_buffer(service, overflow, buffer)?;
    let total = options.max_scans.unwrap_or(usize::MAX).min(dataset.len());
    eprintln!(
        "replaying {total} scans into {service} at {} ({overflow:?}, {buffer} buffered) ...",
        if options.speed.is_finite() {
            format!("{}x real time", options.speed)
        } else {
            "the consumer's pace".to_string()
        }
    );
    let report = replay_dataset(&dataset, &mut publisher, &options)?;
    println!(
        "sent {} scans in {:.2} s: {:.2}x real time, {:.1} scans/s, {} late, most behind {:.3} s",
        report.scans,
        report.wall_s,
        report.speed(),
        report.scans as f64 / report.wall_s.max(1e-9),
        report.late,
        report.max_lag_s
    );
    Ok(())
}
