//! Prints the poses `radar-slam run --publish <service>` sends, one line each.
//!
//! ```text
//! cargo run -p radar-ipc --example subscriber -- radar_slam/poses [count]
//! ```
//! Waits for the publisher to appear; exits after `count` poses (if given) or when the
//! publisher has gone and nothing arrived for 2 s.

use std::time::{Duration, Instant};

use radar_ipc::{IpcError, PoseSubscriber};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let service = args
        .next()
        .unwrap_or_else(|| "radar_slam/poses".to_string());
    let count: Option<u64> = args.next().map(|c| c.parse()).transpose()?;

    let subscriber = loop {
        match PoseSubscriber::new(&service) {
            Ok(s) => break s,
            Err(IpcError::NoService { .. }) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(e.into()),
        }
    };
    let mut received = 0;
    let mut last = Instant::now();
    while count.is_none_or(|c| received < c) {
        match subscriber.recv_timeout(Duration::from_millis(100))? {
            Some(m) => {
                println!(
                    "{} {} {} {} {} {:.6} {:.6} {:.9}",
                    m.sequence,
                    m.pose_kind()?.as_str(),
                    m.frame_id(),
                    m.radar_timestamp,
                    m.timestamp,
                    m.x,
                    m.y,
                    m.yaw
                );
                received += 1;
                last = Instant::now();
            }
            None if !subscriber.publisher_connected()
                && last.elapsed() > Duration::from_secs(2) =>
            {
                break;
            }
            None => {}
        }
    }
    Ok(())
}
