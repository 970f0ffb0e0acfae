//! `radar-slam demo`: simulate a short urban drive with revisits and traffic, run the full
//! pipeline on it, evaluate against the simulation's ground truth and say where everything is.

use std::cell::RefCell;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;

use crate::commands::run::{run_dataset, RunOptions};
use crate::output::progress::Progress;
use crate::output::settings::RunConfig;

/// Arguments of `radar-slam demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Folder for the simulated dataset (`<dir>/dataset`) and the run's outputs (`<dir>/run`).
    #[arg(short, long, default_value = "radar-slam-demo")]
    pub output: PathBuf,
    /// Simulation seed (same seed, same drive).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seconds of driving: 240 s covers about 1.5 km of the procedural loop including its
    /// first revisits; 330 s drives the whole loop once (2 km).
    #[arg(long, default_value_t = 240.0)]
    pub duration: f64,
    /// Mean number of moving vehicles within radar range.
    #[arg(long, default_value_t = 6.0)]
    pub traffic: f64,
    /// Pipeline configuration file (default: the built-in defaults).
    #[arg(short, long)]
    pub config: Option<PathBuf>,
}

/// Runs `radar-slam demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let config = match &args.config {
        Some(p) => RunConfig::read(p)?,
        None => RunConfig::default(),
    };
    let dataset = args.output.join("dataset");
    let outputs = args.output.join("run");
    if dataset.exists() {
        std::fs::remove_dir_all(&dataset)
            .with_context(|| format!("removing the previous demo dataset {}", dataset.display()))?;
    }
    let sim_config = radar_sim::SimConfig {
        seed: args.seed,
        duration_s: Some(args.duration),
        traffic: radar_sim::TrafficConfig {
            vehicles_in_range: args.traffic,
            ..Default::default()
        },
        ..Default::default()
    };
    eprintln!(
        "simulating an urban drive (seed {}, {} vehicles in range) into {} ...",
        args.seed,
        args.traffic,
        dataset.display()
    );
    let simulator = radar_sim::Simulator::new(sim_config).context("setting up the demo drive")?;
    let bar: RefCell<Option<Progress>> = RefCell::new(None);
    let sim = radar_sim::write_dataset(&simulator, &dataset, &|done, total| {
        let mut bar = bar.borrow_mut();
        bar.get_or_insert_with(|| Progress::new(total, false))
            .update(done, || "simulating".into());
    })
    .context("simulating the demo drive")?;
    if let Some(bar) = bar.borrow().as_ref() {
        bar.finish();
    }
    eprintln!(
        "simulated {} scans, {:.0} s, {:.0} m of driving in {:.1} s",
        sim.scans, sim.duration_s, sim.distance_m, sim.elapsed_s
    );
    eprintln!("running SLAM ...");
    let outcome = run_dataset(&dataset, &outputs, &config, &RunOptions::default())?;
    let s = &outcome.summary;
    say!();
    say!(
        "demo finished in {:.0} s: {} scans, {} loop closures",
        started.elapsed().as_secs_f64(),
        s.scans_processed,
        s.loop_closures
    );
    say!("dataset:  {}", dataset.display());
    say!("outputs:  {}", outputs.display());
    say!(
        "  trajectory.png  estimate vs ground truth    run.mcap   open in Foxglove (foxglove.dev)"
    );
    say!(
        "  poses.csv / poses_kitti.txt / poses_tum.txt  optimised trajectory; odometry.csv; loop_closures.csv; summary.json"
    );
    if let Some(reason) = &outcome.stop_reason {
        anyhow::bail!("{reason}");
    }
    Ok(())
}
