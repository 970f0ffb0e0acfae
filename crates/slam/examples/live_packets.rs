//! Feeding raw azimuth packets: the template for a vehicle whose driver hands over the
//! radar's messages one azimuth at a time.
//!
//! `cargo run --release -p radar-slam --example live_packets -- <dataset>`
//! Here the packets come from a dataset folder (each scan split with `radar_io::packets`);
//! on a vehicle, build each `AzimuthPacket` from the driver's message (timestamp in UNIX us,
//! encoder 0..5600, valid byte, power of every range bin) instead.

use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::{packets, AssemblerConfig, PolarScan, ScanAssembler};
use radar_slam::{Slam, SlamConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dataset = Dataset::open(
        std::env::args()
            .nth(1)
            .ok_or("usage: live_packets <dataset>")?,
    )?;
    // CTS350-X layout: 400 azimuths, 3768 bins, 5600 encoder ticks per turn (another layout:
    // AssemblerConfig::matching(&a_scan) or set the fields)
    let config = AssemblerConfig {
        range_resolution: dataset.range_resolution(),
        ..AssemblerConfig::default()
    };
    let mut assembler = ScanAssembler::new(config)?;
    let mut slam = Slam::new(SlamConfig::default())?;
    let mut feed = |scan: PolarScan| -> Result<(), radar_slam::SlamError> {
        let update = slam.process(scan)?;
        let [x, y, yaw] = radar_io::pose_to_xyyaw(&update.pose);
        println!(
            "{} x {x:.2} m  y {y:.2} m  yaw {:.1} deg",
            update.radar_timestamp,
            yaw.to_degrees()
        );
        Ok(())
    };
    for (_, scan) in dataset.stream(StreamOptions::default()) {
        for packet in packets(&scan?) {
            // a bad packet or a dropped rotation is reported; the stream carries on
            match assembler.push(packet) {
                Ok(Some(scan)) => feed(scan)?,
                Ok(None) => {}
                Err(e) => eprintln!("{e}"),
            }
        }
    }
    // the last rotation has no following wrap: flush it at the end of the stream
    if let Some(scan) = assembler.flush()? {
        feed(scan)?;
    }
    let stats = assembler.stats();
    let result = slam.finish()?;
    println!(
        "{} scans assembled ({} rows filled, {} rotations dropped), {} poses",
        stats.scans_emitted,
        stats.azimuths_filled,
        stats.rotations_dropped,
        result.trajectory.len()
    );
    Ok(())
}
