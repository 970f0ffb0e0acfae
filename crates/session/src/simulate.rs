//! `radar-slam simulate` as a library call: a [`SimulateRequest`] (the CLI's flags, the
//! Python keywords) applied onto a simulator configuration, the dataset written in the
//! Oxford layout or converted to Boreas / MulRan, and the optional realism tables. The CLI
//! and the Python package both call [`simulate`], so the two cannot drift apart.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use radar_io::DatasetFormat;
use radar_sim::{realism, RouteSource, SimConfig, SimSummary, Simulator};

/// One simulation as asked for by a user; every field overrides `config` where it is set.
#[derive(Debug, Clone)]
pub struct SimulateRequest {
    /// The dataset folder to write (created).
    pub output: PathBuf,
    /// Base simulator configuration (a `--config` file, or the defaults).
    pub config: SimConfig,
    /// `loop` (procedural urban loop) or a ground-truth odometry CSV to follow.
    pub route: String,
    /// Master seed: traffic, parked cars that moved, noise, timing; also the world and the
    /// route unless `world_seed` is set.
    pub seed: u64,
    /// Seed of the static world and the route (`None`: the configuration's, else `seed`).
    pub world_seed: Option<u64>,
    /// Drive the route the other way.
    pub reverse: bool,
    /// Start this many metres along the (possibly reversed) route; 0 keeps the config's.
    pub start_offset_m: f64,
    /// Mean number of moving vehicles within sensor range.
    pub traffic: f64,
    /// Seconds to drive (`None`: the configuration's, by default the whole route once).
    pub duration_s: Option<f64>,
    /// Also write per-bin static/moving labels under `labels/`.
    pub labels: bool,
    /// Folder layout to write.
    pub layout: DatasetFormat,
    /// A real dataset folder to compare the simulated scans with (realism tables).
    pub compare: Option<PathBuf>,
}

impl SimulateRequest {
    /// The CLI's defaults (`radar-slam simulate -o <output>`).
    pub fn new(output: impl Into<PathBuf>) -> Self {
        SimulateRequest {
            output: output.into(),
            config: SimConfig::default(),
            route: "loop".into(),
            seed: 1,
            world_seed: None,
            reverse: false,
            start_offset_m: 0.0,
            traffic: 4.0,
            duration_s: None,
            labels: false,
            layout: DatasetFormat::Oxford,
            compare: None,
        }
    }

    /// The simulator configuration this request describes.
    pub fn sim_config(&self) -> SimConfig {
        let mut config = self.config.clone();
        config.seed = self.seed;
        if self.world_seed.is_some() {
            config.traversal.world_seed = self.world_seed;
        }
        config.traversal.reverse |= self.reverse;
        if self.start_offset_m != 0.0 {
            config.traversal.start_offset_m = self.start_offset_m;
        }
        config.traffic.vehicles_in_range = self.traffic;
        if self.duration_s.is_some() {
            config.duration_s = self.duration_s;
        }
        config.route.source = if self.route == "loop" {
            RouteSource::Loop
        } else {
            RouteSource::GroundTruth(PathBuf::from(&self.route))
        };
        config.write_labels |= self.labels;
        // Boreas and MulRan radars: their bin size and count
        if self.layout != DatasetFormat::Oxford {
            config.sensor.range_resolution_m = self.layout.range_resolution(config.start_time_us);
            config.sensor.bins = self.layout.nominal_bins();
        }
        config
    }
}

/// What a simulation wrote.
#[derive(Debug, Clone)]
pub struct SimulateOutcome {
    /// The simulator's summary (`out_dir` is the requested output folder).
    pub summary: SimSummary,
    /// With [`SimulateRequest::compare`]: the raw-byte and structure realism tables.
    pub realism_table: Option<String>,
}

/// Reads a simulator configuration file (JSON `SimConfig`; missing fields take defaults).
pub fn read_sim_config(path: &Path) -> anyhow::Result<SimConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Runs one simulation. `announce` sees the simulator once it is set up (before the first
/// scan: route length, world size); `progress` gets `(done, total)` scans as they are
/// written. Boreas and MulRan folders are simulated into an Oxford folder beside the
/// output, converted by [`radar_io::write_layout`], then that folder is removed.
pub fn simulate(
    request: &SimulateRequest,
    announce: &dyn Fn(&Simulator),
    progress: &dyn Fn(usize, usize),
) -> anyhow::Result<SimulateOutcome> {
    let config = request.sim_config();
    let converted = request.layout != DatasetFormat::Oxford;
    let oxford_dir = if converted {
        let mut name = request
            .output
            .file_name()
            .unwrap_or_default()
            .to_os_string();
        name.push(".oxford-tmp");
        request.output.with_file_name(name)
    } else {
        request.output.clone()
    };
    let range_resolution_m = config.sensor.range_resolution_m;
    let sim = Simulator::new(config).context("setting up the simulation")?;
    announce(&sim);
    let mut summary = radar_sim::write_dataset(&sim, &oxford_dir, progress)
        .with_context(|| format!("writing {}", oxford_dir.display()))?;
    let realism_table = match &request.compare {
        Some(real_dir) => Some(realism_tables(real_dir, &oxford_dir)?),
        None => None,
    };
    if converted {
        let options = radar_io::LayoutOptions {
            source_range_resolution_m: Some(range_resolution_m),
            ..Default::default()
        };
        radar_io::write_layout(&oxford_dir, &request.output, request.layout, &options)
            .with_context(|| {
                format!(
                    "writing {} in the {} layout",
                    request.output.display(),
                    request.layout.name()
                )
            })?;
        // the simulation's description (world model, seed) stays with the data
        let from = oxford_dir.join("sim.json");
        if from.exists() {
            std::fs::copy(&from, request.output.join("sim.json"))
                .with_context(|| format!("copying {}", from.display()))?;
        }
        std::fs::remove_dir_all(&oxford_dir)
            .with_context(|| format!("removing {}", oxford_dir.display()))?;
        summary.out_dir = request.output.clone();
    }
    Ok(SimulateOutcome {
        summary,
        realism_table,
    })
}

/// The raw-byte and structure tables of up to 22 scans of each folder, real first.
fn realism_tables(real_dir: &Path, simulated_dir: &Path) -> anyhow::Result<String> {
    let real = read_spread_scans(&real_dir.join("radar"), 22)?;
    let simulated = read_spread_scans(&simulated_dir.join("radar"), 22)?;
    let mut table = realism::comparison_table(
        &realism::ScanStatistics::compute(&real),
        &realism::ScanStatistics::compute(&simulated),
    );
    table.push('\n');
    table.push_str(&realism::structure_table(
        &realism::StructureStatistics::compute(&real),
        &realism::StructureStatistics::compute(&simulated),
    ));
    Ok(table)
}

/// Up to `n` scans spread evenly over a `radar/` folder.
fn read_spread_scans(dir: &Path, n: usize) -> anyhow::Result<Vec<radar_io::PolarScan>> {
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
