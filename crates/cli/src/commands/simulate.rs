//! `radar-slam simulate`: simulate a realistic radar traversal into a folder in the Oxford
//! layout (or, with `--layout`, the Boreas or MulRan layout).

use anyhow::Context;
use radar_io::DatasetFormat;
use radar_sim::{realism, RouteSource, SimConfig, Simulator};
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
    let mut config = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            serde_json::from_str::<SimConfig>(&text)
                .with_context(|| format!("parsing {}", p.display()))?
        }
        None => SimConfig::default(),
    };
    config.seed = args.seed;
    if args.world_seed.is_some() {
        config.traversal.world_seed = args.world_seed;
    }
    config.traversal.reverse |= args.reverse;
    if args.start_offset != 0.0 {
        config.traversal.start_offset_m = args.start_offset;
    }
    config.traffic.vehicles_in_range = args.traffic;
    if args.duration.is_some() {
        config.duration_s = args.duration;
    }
    config.route.source = if args.route == "loop" {
        RouteSource::Loop
    } else {
        RouteSource::GroundTruth(PathBuf::from(&args.route))
    };
    config.write_labels |= args.labels;
    // Boreas and MulRan: simulate their radar into an Oxford folder beside the output, then
    // convert it
    let converted = args.layout != DatasetFormat::Oxford;
    if converted {
        config.sensor.range_resolution_m = args.layout.range_resolution(config.start_time_us);
        config.sensor.bins = args.layout.nominal_bins();
    }
    let oxford_dir = if converted {
        let mut name = args.output.file_name().unwrap_or_default().to_os_string();
        name.push(".oxford-tmp");
        args.output.with_file_name(name)
    } else {
        args.output.clone()
    };
    let range_resolution_m = config.sensor.range_resolution_m;
    let sim = Simulator::new(config).context("setting up the simulation")?;
    let total = sim.len();
    let tty = std::io::stderr().is_terminal() && !args.json;
    if !args.json {
        eprintln!(
            "simulating {total} scans ({:.0} m of route, {} surfaces, {} point reflectors, {} vehicles) into {}",
            sim.route().path.length(),
            sim.world().surfaces().len(),
            sim.world().points().len(),
            sim.traffic().vehicles.len(),
            args.output.display()
        );
    }
    let started = std::time::Instant::now();
    let json = args.json;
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
    let mut summary = radar_sim::write_dataset(&sim, &oxford_dir, &progress)
        .with_context(|| format!("writing {}", oxford_dir.display()))?;
    if tty {
        eprintln!();
    }
    let mut table = None;
    if let Some(real_dir) = &args.compare {
        let real = read_scans(&real_dir.join("radar"), 22)?;
        let simulated = read_scans(&oxford_dir.join("radar"), 22)?;
        let mut t = realism::comparison_table(
            &realism::ScanStatistics::compute(&real),
            &realism::ScanStatistics::compute(&simulated),
        );
        t.push('\n');
        t.push_str(&realism::structure_table(
            &realism::StructureStatistics::compute(&real),
            &realism::StructureStatistics::compute(&simulated),
        ));
        table = Some(t);
    }
    if converted {
        let options = radar_io::LayoutOptions {
            source_range_resolution_m: Some(range_resolution_m),
            ..Default::default()
        };
        radar_io::write_layout(&oxford_dir, &args.output, args.layout, &options).with_context(
            || {
                format!(
                    "writing {} in the {} layout",
                    args.output.display(),
                    args.layout.name()
                )
            },
        )?;
        // the simulation's description (world model, seed) stays with the data
        let from = oxford_dir.join("sim.json");
        if from.exists() {
            std::fs::copy(&from, args.output.join("sim.json"))
                .with_context(|| format!("copying {}", from.display()))?;
        }
        std::fs::remove_dir_all(&oxford_dir)
            .with_context(|| format!("removing {}", oxford_dir.display()))?;
        summary.out_dir = args.output.clone();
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

/// Up to `n` scans spread over the `radar/` folder.
fn read_scans(dir: &std::path::Path, n: usize) -> anyhow::Result<Vec<radar_io::PolarScan>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    files.sort();
    anyhow::ensure!(!files.is_empty(), "{}: no scans", dir.display());
    let step = (files.len() / n).max(1);
    files
        .iter()
        .step_by(step)
        .take(n)
        .map(|p| radar_io::PolarScan::read_png(p).map_err(anyhow::Error::from))
        .collect()
}
