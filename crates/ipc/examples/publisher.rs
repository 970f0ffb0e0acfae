//! Publishes a synthetic trajectory (a 10 m radius circle at 4 Hz) as odometry poses, for
//! trying `radar-slam listen`, the `subscriber` example or `listen.py` without a dataset.
//!
//! ```text
//! cargo run -p radar-ipc --example publisher -- radar_slam/poses [count] [rate_hz]
//! ```

use std::time::Duration;

use nalgebra::Matrix3;
use radar_io::se2::{pose_from_xyyaw, StampedPose};
use radar_ipc::{PoseKind, PosePublisher};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let service = args
        .next()
        .unwrap_or_else(|| "radar_slam/poses".to_string());
    let count: u64 = args.next().map(|c| c.parse()).transpose()?.unwrap_or(40);
    let rate_hz: f64 = args.next().map(|r| r.parse()).transpose()?.unwrap_or(4.0);

    let publisher = PosePublisher::new(&service, 16)?;
    for k in 0..count {
        let angle = 0.05 * k as f64;
        let radar_timestamp = 1_547_131_046_000_000 + 250_000 * k as i64;
        let pose = StampedPose {
            radar_timestamp,
            timestamp: radar_timestamp + 125_000,
            pose: pose_from_xyyaw(10.0 * angle.sin(), 10.0 * (1.0 - angle.cos()), angle),
            covariance: Some(Matrix3::from_diagonal_element(1e-4)),
        };
        let sequence = publisher.publish(PoseKind::Odometry, &pose)?;
        eprintln!(
            "published {sequence} to {} subscriber(s)",
            publisher.subscribers()
        );
        std::thread::sleep(Duration::from_secs_f64(1.0 / rate_hz));
    }
    Ok(())
}
