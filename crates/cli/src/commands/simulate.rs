//! `radar-slam simulate`: simulate a realistic radar traversal into a folder in the Oxford
//! layout (or, with `--layout`, the Boreas or MulRan layout).

use radar_io::DatasetFormat;
use radar_session::simulate::{read_sim_config, simulate, SimulateOutcome, SimulateRequest};
use radar_sim::{SimConfig, Simulator};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `radar-slam simulate`.
#[derive(clap::Args)]
pub struct Args {
    /// Output dataset folder (created): radar/<ts>.png, radar.timestamps,
    /// gt/radar_odometry.csv, gt/world_poses.csv, sim.json.
    #[arg(short, long)]
    pub output: PathBuf,
    /// `loop` (procedural urban loop, default) or a ground-truth odometry CSV to follow.
    #[arg(long, default_value = "loop")]
    pub route: String,
    /// Seconds to drive (default: the whole route once).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Master seed: same seed and parameters give a byte-identical dataset. It varies the
    /// traffic, the parked cars that moved, noise and timing, and also the static world and
    /// the route unless `--world-seed` is given.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the static world and the route (default: `--seed`): two datasets with the
    /// same world seed are the same streets on different days, related by their
    /// `gt/world_poses.csv`.
    #[arg(long)]
    pub world_seed: Option<u64>,
    /// Drive the route the other way.
    #[arg(long)]
    pub reverse: bool,
    /// Start this many metres along the (possibly reversed) route.
    #[arg(long, default_value_t = 0.0)]
    pub start_offset: f64,
    /// Mean number of moving vehicles within sensor range.
    #[arg(long, default_value_t = 4.0)]
    pub traffic: f64,
    /// A JSON simulation config (SimConfig; missing fields take their defaults). The
    /// options above override its values when given.
    #[arg(short, long)]
    pub config: Option<PathBuf>,
    /// Also write per-bin static/moving labels under labels/.
    #[arg(long)]
    pub labels: bool,
    /// After simulating, compare the simulated scans (up to 22 spread over the drive) with
    /// the real scans of this dataset folder (e.g. ../shared/data/oxford/tiny) and print two
    /// tables: raw-byte statistics, and structure (strong returns per range band at bytes 60
    /// and 90, azimuth share, bright runs, isolated point returns, near/far ratio).
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Folder layout to write: `oxford` (default), `boreas` or `mulran`. Boreas and MulRan
    /// get their radar's 0.0596 m x 3360 bins and their absolute pose files (converted by
    /// `radar_io::write_layout` from a simulated Oxford folder, which is then removed).
    #[arg(long, value_parser = super::info::parse_format, default_value = "oxford")]
    pub layout: DatasetFormat,
    /// Print one JSON summary on stdout and nothing else there.
    #[arg(long)]
    pub json: bool,
}

/// Runs `radar-slam simulate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let request = SimulateRequest {
        output: args.output.clone(),
        config: match &args.config {
            Some(p) => read_sim_config(p)?,
            None => SimConfig::default(),
        },
        route: args.route.clone(),
        seed: args.seed,
        world_seed: args.world_seed,
        reverse: args.reverse,
        start_offset_m: args.start_offset,
        traffic: args.traffic,
        duration_s: args.duration,
        labels: args.labels,
        layout: args.layout,
        compare: args.compare.clone(),
    };
    let tty = std::io::stderr().is_terminal() && !args.json;
    let json = args.json;
    let announce = |sim: &Simulator| {
        if !json {
            eprintln!(
                "simulating {} scans ({:.0} m of route, {} surfaces, {} point reflectors, {} vehicles) into {}",
                sim.len(),
                sim.route().path.length(),
                sim.world().surfaces().len(),
                sim.world().points().len(),
                sim.traffic().vehicles.len(),
                args.output.display()
            );
        }
    };
    let started = std::time::Instant::now();
    let last_logged = std::sync::atomic::AtomicUsize::new(0);
    let progress = move |done: usize, total: usize| {
        if json {
            return;
        }
        let rate = done as f64 / started.elapsed().as_secs_f64().max(1e-9);
        let eta = (total - done) as f64 / rate.max(1e-9);
        if tty {
            eprint!("\r{done}/{total} scans, {rate:.1} scans/s, ETA {eta:.0} s   ");
        } else {
            let last = last_logged.load(std::sync::atomic::Ordering::Relaxed);
            if done == total || done >= last + 200 {
                last_logged.store(done, std::sync::atomic::Ordering::Relaxed);
                eprintln!("{done}/{total} scans, {rate:.1} scans/s");
            }
        }
    };
    let SimulateOutcome {
        summary,
        realism_table: table,
    } = simulate(&request, &announce, &progress)?;
    if tty {
        eprintln!();
    }
    if args.json {
        let mut v = serde_json::to_value(&summary)?;
        if let Some(t) = table {
            v["realism_table"] = serde_json::Value::String(t);
        }
        say!("{}", serde_json::to_string(&v)?);
    } else {
        say!(
            "wrote {} scans ({:.1} s, {:.0} m) to {} in {:.1} s: {:.1} scans/s",
            summary.scans,
            summary.duration_s,
            summary.distance_m,
            summary.out_dir.display(),
            summary.elapsed_s,
            summary.scans_per_second
        );
        if let Some(t) = table {
            say!("{t}");
        }
    }
    Ok(())
}
