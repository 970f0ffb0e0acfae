//! Writing a simulated traversal in the Oxford layout.
//!
//! ```text
//! <out>/radar/<first-row-ts>.png     polar scans (radar-io codec)
//! <out>/radar.timestamps             "<ts> 1" per scan
//! <out>/gt/radar_odometry.csv        T_{k-1,k} with the Oxford timestamps
//! <out>/gt/world_poses.csv           T_world_scan of every scan (see below)
//! <out>/sim.json                     config (seed included), absolute poses, route, counts
//! <out>/labels/<ts>.png              optional: 0 noise / 1 static / 2 moving per bin
//! ```
//!
//! `gt/world_poses.csv` relates traversals of one world (same
//! [`crate::TraversalConfig::world_seed`]) to each other: a header line
//! `radar_timestamp,x,y,yaw`, then one row per scan in time order with the scan's PNG name
//! (first-row timestamp, UNIX us) and its pose `T_world_scan` at the scan mid-time in the
//! simulator's world frame (x, y metres; yaw radians in (-pi, pi], positive = right turn,
//! DESIGN.md section 2). Two datasets of the same world seed share that frame whatever their
//! seed, direction or start offset; [`read_world_poses`] reads it back.

use radar_io::{Pose2, TimestampUs};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::config::SimConfig;
use crate::error::{Result, SimError};
use crate::route::{Route, RouteKind, TrajectorySample};
use crate::simulator::{SimScan, Simulator};

/// What a simulation run produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSummary {
    /// The dataset folder.
    pub out_dir: PathBuf,
    /// Scans written.
    pub scans: usize,
    /// Time span from the first scan's first row to the last scan's last row, seconds.
    pub duration_s: f64,
    /// Distance driven between the first and last scan mid-times, metres.
    pub distance_m: f64,
    /// Static surfaces and point reflectors in the world.
    pub world_surfaces: usize,
    /// Point reflectors (poles, signs, trunks).
    pub world_points: usize,
    /// Moving vehicles.
    pub vehicles: usize,
    /// Wall-clock time of the generation, seconds.
    pub elapsed_s: f64,
    /// Generation speed, scans per second.
    pub scans_per_second: f64,
}

/// One scan's entry in `sim.json`: the absolute pose at its mid-time.
#[derive(Debug, Clone, Serialize)]
struct ScanRecord {
    radar_timestamp: TimestampUs,
    timestamp: TimestampUs,
    /// `T_world_scan` (x, y metres, yaw radians).
    world: [f64; 3],
    /// `T_0_k`: the pose in scan 0's frame (the gt chain composed).
    from_first: [f64; 3],
}

#[derive(Serialize)]
struct SimJson<'a> {
    format: &'static str,
    /// The world model (`"v1"`, `"v2"`, `"v3"`): results from different models must not be
    /// mixed.
    world_model: &'static str,
    conventions: &'static str,
    config: &'a SimConfig,
    /// The summary without run-dependent values (folder, timings): datasets stay
    /// byte-identical for the same config.
    summary: serde_json::Value,
    route: RouteJson<'a>,
    scans: Vec<ScanRecord>,
}

#[derive(Serialize)]
struct RouteJson<'a> {
    kind: &'a RouteKind,
    start_time_us: TimestampUs,
    closed: bool,
    path_length_m: f64,
    /// Trajectory samples (t seconds since start_time_us, world x, y, unwrapped yaw, s).
    samples: &'a [TrajectorySample],
}

/// Simulates `config` into `out_dir` (created if needed) in the Oxford layout.
pub fn simulate(config: &SimConfig, out_dir: &Path) -> Result<SimSummary> {
    let sim = Simulator::new(config.clone())?;
    write_dataset(&sim, out_dir, &|_, _| {})
}

/// Writes every scan of `sim` into `out_dir`; `progress(done, total)` is called after each
/// batch of scans (from the calling thread).
pub fn write_dataset(
    sim: &Simulator,
    out_dir: &Path,
    progress: &dyn Fn(usize, usize),
) -> Result<SimSummary> {
    let started = Instant::now();
    let radar_dir = out_dir.join("radar");
    let gt_dir = out_dir.join("gt");
    for d in [&radar_dir, &gt_dir] {
        std::fs::create_dir_all(d).map_err(|e| SimError::file(d, e))?;
    }
    let labels_dir = out_dir.join("labels");
    if sim.config().write_labels {
        std::fs::create_dir_all(&labels_dir).map_err(|e| SimError::file(&labels_dir, e))?;
    }
    let n = sim.len();
    let batch = (rayon::current_num_threads() * 2).max(2);
    let mut records = Vec::with_capacity(n);
    let mut first_pose: Option<Pose2> = None;
    let mut k = 0;
    while k < n {
        let end = (k + batch).min(n);
        let done: Vec<Result<(TimestampUs, TimestampUs, Pose2)>> = (k..end)
            .into_par_iter()
            .map(|i| write_scan(&sim.scan(i), &radar_dir, &labels_dir))
            .collect();
        for r in done {
            let (radar_ts, mid, pose) = r?;
            let p0 = *first_pose.get_or_insert(pose);
            records.push(ScanRecord {
                radar_timestamp: radar_ts,
                timestamp: mid,
                world: xyyaw(&pose),
                from_first: xyyaw(&(p0.inverse() * pose)),
            });
        }
        k = end;
        progress(k, n);
    }
    let world: Vec<WorldPose> = records
        .iter()
        .map(|r| WorldPose {
            radar_timestamp: r.radar_timestamp,
            pose: Pose2::new(nalgebra::Vector2::new(r.world[0], r.world[1]), r.world[2]),
        })
        .collect();
    write_world_poses(&gt_dir.join(WORLD_POSES_FILE), &world)?;
    let stamps: Vec<TimestampUs> = records.iter().map(|r| r.radar_timestamp).collect();
    radar_io::dataset::write_radar_timestamps(&out_dir.join("radar.timestamps"), &stamps)?;
    // ground truth
    let gt = sim.ground_truth();
    radar_io::gt::write_odometry_csv(gt_dir.join("radar_odometry.csv"), &gt, false)?;
    let distance_m = gt.iter().map(|r| r.pose.translation.vector.norm()).sum();
    let elapsed_s = started.elapsed().as_secs_f64();
    let first = records.first().map_or(0, |r| r.radar_timestamp);
    let last_rows = sim.row_timestamps(n - 1);
    let summary = SimSummary {
        out_dir: out_dir.to_path_buf(),
        scans: n,
        duration_s: (last_rows[last_rows.len() - 1] - first) as f64 * 1e-6,
        distance_m,
        world_surfaces: sim.world().surfaces().len(),
        world_points: sim.world().points().len(),
        vehicles: sim.traffic().vehicles.len(),
        elapsed_s,
        scans_per_second: n as f64 / elapsed_s.max(1e-9),
    };
    write_sim_json(sim, out_dir, &summary, records)?;
    Ok(summary)
}

/// Name of the world-pose file inside a dataset's `gt/` folder.
pub const WORLD_POSES_FILE: &str = "world_poses.csv";

/// One row of `gt/world_poses.csv`: a scan's pose in the simulator's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldPose {
    /// The scan's first-row timestamp (its PNG name), UNIX microseconds.
    pub radar_timestamp: TimestampUs,
    /// `T_world_scan` at the scan mid-time (metres, radians).
    pub pose: Pose2,
}

/// Writes `gt/world_poses.csv` (format in the module docs) atomically.
pub fn write_world_poses(path: &Path, poses: &[WorldPose]) -> Result<()> {
    let mut text = String::from("radar_timestamp,x,y,yaw\n");
    for p in poses {
        let v = p.pose.translation.vector;
        text.push_str(&format!(
            "{},{:.6},{:.6},{:.9}\n",
            p.radar_timestamp,
            v.x,
            v.y,
            p.pose.rotation.angle()
        ));
    }
    radar_io::polar::write_atomically(path, text.as_bytes())?;
    Ok(())
}

/// Reads a `gt/world_poses.csv` written by [`write_world_poses`]; a malformed line gives
/// [`SimError::Parse`] naming the file and line.
pub fn read_world_poses(path: &Path) -> Result<Vec<WorldPose>> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::file(path, e))?;
    let bad = |line: usize, reason: String| SimError::Parse {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if i == 0 {
            if line != "radar_timestamp,x,y,yaw" {
                return Err(bad(
                    1,
                    format!("header {line:?}: expected radar_timestamp,x,y,yaw"),
                ));
            }
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 4 {
            return Err(bad(i + 1, format!("{} fields, expected 4", f.len())));
        }
        let ts: TimestampUs = f[0]
            .parse()
            .map_err(|_| bad(i + 1, format!("timestamp {:?} is not an integer", f[0])))?;
        let mut v = [0.0; 3];
        for k in 0..3 {
            v[k] = f[k + 1]
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(i + 1, format!("{:?} is not a finite number", f[k + 1])))?;
        }
        if out
            .last()
            .is_some_and(|l: &WorldPose| l.radar_timestamp >= ts)
        {
            return Err(bad(i + 1, format!("timestamp {ts} does not increase")));
        }
        out.push(WorldPose {
            radar_timestamp: ts,
            pose: Pose2::new(nalgebra::Vector2::new(v[0], v[1]), v[2]),
        });
    }
    Ok(out)
}

fn write_scan(
    s: &SimScan,
    radar_dir: &Path,
    labels_dir: &Path,
) -> Result<(TimestampUs, TimestampUs, Pose2)> {
    let ts = s.scan.first_timestamp();
    s.scan.write_png(radar_dir.join(format!("{ts}.png")))?;
    if let Some(labels) = &s.labels {
        write_labels_png(
            &labels_dir.join(format!("{ts}.png")),
            labels,
            s.scan.bins,
            s.scan.rows(),
        )?;
    }
    Ok((ts, s.scan.mid_timestamp(), s.pose))
}

fn write_labels_png(path: &Path, labels: &[u8], width: usize, height: usize) -> Result<()> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc
            .write_header()
            .map_err(|e| SimError::file(path, std::io::Error::other(e.to_string())))?;
        w.write_image_data(labels)
            .map_err(|e| SimError::file(path, std::io::Error::other(e.to_string())))?;
    }
    radar_io::polar::write_atomically(path, &out)?;
    Ok(())
}

fn xyyaw(p: &Pose2) -> [f64; 3] {
    [
        p.translation.vector.x,
        p.translation.vector.y,
        p.rotation.angle(),
    ]
}

fn write_sim_json(
    sim: &Simulator,
    out_dir: &Path,
    summary: &SimSummary,
    scans: Vec<ScanRecord>,
) -> Result<()> {
    let route: &Route = sim.route();
    let mut summary_value = serde_json::to_value(summary).map_err(|e| SimError::Json {
        path: out_dir.join("sim.json"),
        reason: e.to_string(),
    })?;
    if let Some(m) = summary_value.as_object_mut() {
        for key in ["out_dir", "elapsed_s", "scans_per_second"] {
            m.remove(key);
        }
    }
    let doc = SimJson {
        format: "radar-sim/1",
        world_model: sim.config().world.world_model.name(),
        conventions: "x forward, y right, yaw positive = right turn; world poses T_world_scan at scan mid-times; \
                      gt/radar_odometry.csv rows are T_{k-1,k} = inv(T_world_{k-1}) * T_world_k",
        config: sim.config(),
        summary: summary_value,
        route: RouteJson {
            kind: &route.kind,
            start_time_us: route.start_time_us,
            closed: route.closed,
            path_length_m: route.path.length(),
            samples: &route.samples,
        },
        scans,
    };
    let path = out_dir.join("sim.json");
    let text = serde_json::to_string(&doc).map_err(|e| SimError::Json {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    let mut bytes = Vec::with_capacity(text.len() + 1);
    bytes
        .write_all(text.as_bytes())
        .map_err(|e| SimError::file(&path, e))?;
    bytes.push(b'\n');
    radar_io::polar::write_atomically(&path, &bytes)?;
    Ok(())
}
