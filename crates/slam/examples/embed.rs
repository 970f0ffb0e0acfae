//! Embedding radar-slam: build the pipeline from a config, feed scans, read poses.
//!
//! `cargo run --release -p radar-slam --example embed -- <dataset> [config.toml]`
//! Scans may come from anywhere (a driver, shared memory): any `PolarScan` in time order.

use radar_io::dataset::{Dataset, StreamOptions};
use radar_slam::{Slam, SlamConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dataset = Dataset::open(args.next().ok_or("usage: embed <dataset> [config.toml]")?)?;
    let config = match args.next() {
        Some(path) => SlamConfig::from_toml(&std::fs::read_to_string(path)?)?,
        None => SlamConfig::default(),
    };
    let mut slam = Slam::new(config)?;
    for (_, scan) in dataset.stream(StreamOptions::default()) {
        let update = slam.process(scan?)?;
        let [x, y, yaw] = radar_io::pose_to_xyyaw(&update.pose);
        let sigma_x = update
            .odometry
            .and_then(|o| o.covariance)
            .map_or(f64::NAN, |c| c[(0, 0)].sqrt());
        println!("{} x {x:.2} m  y {y:.2} m  yaw {:.1} deg  odometry sigma_x {sigma_x:.3} m  closures {}",
            update.radar_timestamp, yaw.to_degrees(), update.loop_closures.len());
    }
    let result = slam.finish()?;
    println!(
        "{} scans, {} loop closures",
        result.trajectory.len(),
        result.loop_closures.len()
    );
    Ok(())
}
