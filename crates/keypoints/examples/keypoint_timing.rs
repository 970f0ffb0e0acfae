//! Per-stage timing of classical keypoint odometry over the real tiny Oxford scans (or a
//! short simulated-free fallback: nothing, when the data are absent).
//!
//! `cargo run --release -p radar-keypoints --example keypoint_timing -- [passes]` prints wall
//! and CPU milliseconds per frame for the whole `KeypointOdometry::process` and for its stages
//! (Cartesian conversion, front end, registration), with the load average.

use std::time::Instant;

use radar_io::cartesian::CartesianGrid;
use radar_io::{PolarScan, Pose2};
use radar_keypoints::{register, ClassicalFrontEnd, KeypointOdometry, KeypointOdometryConfig};

/// Process CPU time (user + system), seconds, from /proc/self/stat (0 when unavailable).
fn cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let passes: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        eprintln!("skipped: the tiny Oxford scans are not available");
        return Ok(());
    };
    let mut paths: Vec<_> = std::fs::read_dir(tiny.join("radar"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    paths.sort();
    let scans: Vec<PolarScan> = paths
        .iter()
        .map(PolarScan::read_png)
        .collect::<Result<_, _>>()?;
    // Ping-pong so consecutive frames overlap.
    let order: Vec<usize> = (0..scans.len()).chain((1..scans.len() - 1).rev()).collect();
    let config = KeypointOdometryConfig::default();
    let mut odo = KeypointOdometry::new(config.clone())?;
    for s in &scans {
        odo.process(s)?;
    }
    let frames = passes * order.len();
    let (t0, c0) = (Instant::now(), cpu_s());
    let mut each = Vec::with_capacity(frames);
    for k in 0..frames {
        let t = Instant::now();
        odo.process(&scans[order[k % order.len()]])?;
        each.push(t.elapsed().as_secs_f64());
    }
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
    each.sort_by(f64::total_cmp);
    println!(
        "odometry: {:.2} ms wall (median {:.2}, fastest {:.2}), {:.2} ms CPU per frame over {frames} frames (load {})",
        1e3 * wall / frames as f64,
        1e3 * each[frames / 2],
        1e3 * each[0],
        1e3 * cpu / frames as f64,
        load()
    );
    // Stages.
    let geometry = radar_keypoints::CartesianGeometry {
        resolution_m: config.resolution_m,
        width_px: config.width_px,
    };
    let grid = CartesianGrid::for_scan(geometry.cartesian_config(0.0), &scans[0])?;
    let front = ClassicalFrontEnd::new(geometry, config.classical.clone())?;
    let n = frames.min(200);
    let t0 = Instant::now();
    let mut images = Vec::new();
    for k in 0..n {
        images.push(grid.convert(&scans[order[k % order.len()]]));
    }
    let convert = t0.elapsed().as_secs_f64() / n as f64;
    let t0 = Instant::now();
    let mut frames_v = Vec::new();
    for img in images.iter().take(scans.len()) {
        frames_v.push(front.process(img)?);
    }
    let extra = n.saturating_sub(scans.len());
    for k in 0..extra {
        std::hint::black_box(front.process(&images[k % scans.len()])?);
    }
    let fe = t0.elapsed().as_secs_f64() / n.max(scans.len()) as f64;
    let reg_cfg = radar_keypoints::RegistrationConfig {
        search_radii_m: config.tracking_radii_m.clone(),
        ..config.registration.clone()
    };
    let t0 = Instant::now();
    for k in 0..n {
        let i = 1 + k % (frames_v.len() - 1);
        std::hint::black_box(register(
            &frames_v[i],
            &frames_v[i - 1],
            &Pose2::identity(),
            &reg_cfg,
        )?);
    }
    let reg = t0.elapsed().as_secs_f64() / n as f64;
    println!(
        "stages (wall ms): convert {:.2}, front end {:.2}, registration (tracking radii) {:.2} (load {})",
        1e3 * convert,
        1e3 * fe,
        1e3 * reg,
        load()
    );
    Ok(())
}
