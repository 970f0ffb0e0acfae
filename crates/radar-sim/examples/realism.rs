//! Simulates a short drive, prints real vs simulated raw-byte statistics and writes a
//! side-by-side Cartesian PNG of a real and a simulated scan; the simulated polar scans go to
//! `<out_dir>/polar/`.
//!
//! `cargo run --release -p radar-sim --example realism -- <out_dir> [seconds] [seed] [traffic] [start_s] [stride]`

use radar_sim::{realism, SimConfig, Simulator};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(
        args.get(1)
            .map(String::as_str)
            .unwrap_or("/tmp/sim_realism"),
    );
    let seconds: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(6.0);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let traffic: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(4.0);
    let start_s: f64 = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(30.0);
    // every `stride`-th scan (1: consecutive scans; larger: scenes spread along the route)
    let stride: usize = args.get(6).and_then(|s| s.parse().ok()).unwrap_or(1).max(1);
    let mut config = match std::env::var("SIM_CONFIG") {
        Ok(p) => serde_json::from_str(&std::fs::read_to_string(p)?)?,
        Err(_) => SimConfig::quick(seconds + start_s, seed, traffic),
    };
    config.seed = seed;
    config.traffic.vehicles_in_range = traffic;
    config.duration_s = Some(seconds + start_s);
    let sim = Simulator::new(config)?;
    let first = (start_s * 4.0) as usize;
    let t = std::time::Instant::now();
    let scans: Vec<_> = (first..sim.len())
        .step_by(stride)
        .map(|k| sim.scan(k))
        .collect();
    let el = t.elapsed().as_secs_f64();
    eprintln!(
        "{} scans in {el:.2} s: {:.1} scans/s (no PNG)",
        scans.len(),
        scans.len() as f64 / el
    );
    let real_dir = radar_io::test_data::oxford_tiny().ok_or("no real data")?;
    let mut real = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(real_dir.join("radar"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    for f in &files {
        real.push(radar_io::PolarScan::read_png(f)?);
    }
    let sim_scans: Vec<_> = scans.iter().map(|s| s.scan.clone()).collect();
    let table = realism::comparison_table(
        &realism::ScanStatistics::compute(&real),
        &realism::ScanStatistics::compute(&sim_scans),
    );
    println!("{table}");
    std::fs::create_dir_all(out.join("polar"))?;
    for s in &sim_scans {
        let name = format!("{}.png", s.first_timestamp());
        s.write_png(out.join("polar").join(name))?;
    }
    let mid = &sim_scans[sim_scans.len() / 2];
    realism::side_by_side_png(
        &[&real[0], mid],
        0.2,
        801,
        2.0,
        &out.join("side_by_side.png"),
    )?;
    realism::side_by_side_png(
        &[&real[0], mid],
        0.1,
        801,
        2.0,
        &out.join("side_by_side_near.png"),
    )?;
    eprintln!("wrote {}", out.join("side_by_side.png").display());
    Ok(())
}
