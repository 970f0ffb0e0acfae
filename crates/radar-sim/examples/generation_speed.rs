//! Generation speed with PNG output (issue 18: >= 20 scans/s on 2 cores): writes the default
//! loop (seed 1, 4 vehicles in range) for `seconds` of driving in world model `model` into
//! a temporary folder, as `radar-slam simulate` does, and prints scans per second.
//!
//! `cargo run --release -p radar-sim --example generation_speed -- [v1|v2|v3] [seconds]`
//! (default `v3 60`).

use radar_sim::{simulate, SimConfig, WorldModel};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let model = match args.get(1).map(String::as_str) {
        Some("v1") => WorldModel::V1,
        Some("v2") => WorldModel::V2,
        _ => WorldModel::V3,
    };
    let seconds: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let mut config = SimConfig::quick(seconds, 1, 4.0);
    config.world.world_model = model;
    let dir = std::env::temp_dir().join(format!("radar_sim_speed_{}", std::process::id()));
    let started = std::time::Instant::now();
    let summary = simulate(&config, &dir)?;
    let secs = started.elapsed().as_secs_f64();
    std::fs::remove_dir_all(&dir)?;
    println!(
        "{}: {} scans in {secs:.1} s = {:.1} scans/s with PNG output ({} threads)",
        model.name(),
        summary.scans,
        summary.scans as f64 / secs,
        rayon::current_num_threads()
    );
    Ok(())
}
