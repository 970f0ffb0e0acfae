//! Replays a dataset folder (Oxford layout) into a scan service, for
//! `radar-slam run --scans-from <service>` or any other consumer.
//!
//! ```text
//! cargo run -p radar-ipc --example replay -- <dataset> <service> [speed] [--drop]
//! ```
//! `speed` is a multiple of real time (default 1; `max` = as fast as the consumer goes).
//! By default nothing is dropped: the replay waits when the consumer's buffer is full
//! (`Overflow::Block`); `--drop` behaves like a live sensor instead (the consumer loses its
//! oldest scans). Waits up to 10 s for a consumer before starting.

use radar_ipc::replay::{replay_dataset, ReplayOptions};
use radar_ipc::{Overflow, ScanPublisher};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let drop = args.iter().any(|a| a == "--drop");
    let positional: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let [dataset, service, rest @ ..] = positional.as_slice() else {
        return Err("usage: replay <dataset> <service> [speed|max] [--drop]".into());
    };
    let speed = match rest.first().map(|s| s.as_str()) {
        None => 1.0,
        Some("max") => f64::INFINITY,
        Some(s) => s.parse()?,
    };
    let dataset = radar_io::Dataset::open(dataset.as_str())?;
    let overflow = if drop {
        Overflow::DropOldest
    } else {
        Overflow::Block
    };
    let mut publisher = ScanPublisher::new(service, overflow)?;
    eprintln!(
        "replaying {} scans into {service} at {speed}x ...",
        dataset.len()
    );
    let options = ReplayOptions {
        speed,
        ..ReplayOptions::default()
    };
    let report = replay_dataset(&dataset, &mut publisher, &options)?;
    eprintln!(
        "sent {} scans in {:.2} s: {:.1}x real time, {} late",
        report.scans,
        report.wall_s,
        report.speed(),
        report.late
    );
    Ok(())
}
