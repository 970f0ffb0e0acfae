//! Realistic synthetic Navtech CTS350-X radar traversals in the Oxford Radar RobotCar layout,
//! with exact ground truth: the project's embedded default dataset and everyone's test data.
//!
//! - [`SimConfig`]: every parameter (sensor, route, world, traffic, artefacts) with
//!   documented defaults; serde, stored in `sim.json`.
//! - [`Route`]: a procedural closed urban loop (junctions, stops, revisits in the same and
//!   the opposite direction) or a ground-truth odometry CSV (with junctions and crossing
//!   streets added at its turns and along its straights), interpolated smoothly per azimuth.
//! - [`World`]: facades, walls, fences, poles, signs, parked cars, trees, clutter and open
//!   areas, deterministic in the seed and the same on every revisit ([`worldgen`]).
//! - [`Traffic`]: cars, vans and buses along the route both ways and on crossing roads.
//! - [`Simulator`]: random-access, streaming synthesis of [`SimScan`]s (a `PolarScan` plus
//!   its world pose and optional per-bin static/moving labels) with
//!   [`Simulator::ground_truth`].
//! - [`realism`]: raw-byte statistics and the real-vs-simulated table; the defaults match
//!   the real Oxford scans within 20% on every listed statistic (`tests/sim_realism.rs`).
//! - [`realism::StructureStatistics`] (issue 18): where the strong returns are (bins and
//!   azimuth share at bytes 60 / 90 per range band, bright runs, isolated point returns,
//!   near/far ratio), printed against real scans by `radar-slam simulate --compare
//!   ../shared/data/oxford/tiny` and by `cargo test -p radar-tests --test sim_realism --
//!   --nocapture` (which guards it, see its `STRUCTURE_TOLERANCE`).
//! - [`simulate`] / [`quick_dataset`]: write a dataset folder (`radar/<ts>.png`,
//!   `radar.timestamps`, `gt/radar_odometry.csv`, `sim.json`).
//!
//! ## World models
//!
//! `world.world_model` (stored in `sim.json`, also as its top-level `world_model`) selects
//! the generator: `v1` (one frontage mix everywhere, nothing seen beyond the first row) or
//! `v2`, the default: districts along the route (dense centre with long continuous
//! terraces, residential, open space), a skyline layer of taller buildings seen over the
//! first row (returning over their roof depth), elevated point targets (chimneys, masts,
//! rooftop plant) and heavier-tailed signs, fewer parked cars. Results of the two models
//! must not be mixed.
//!
//! Structure, real tiny scans (11) vs 22 simulated scans spread over 20-320 s on the tiny
//! traversal's route (seed 1, no traffic): strong bins per scan and share of azimuths
//! with one, per range band (`sim_realism` prints it, and the same for the default loop):
//!
//! | >= 90 | 2-25 m | 25-50 m | 50-100 m | 100-163 m |
//! |---|---|---|---|---|
//! | real | 3451, 52 % | 1454, 19 % | 1125, 9.3 % | 159, 2.6 % |
//! | sim v1 | 4755, 66 % | 1187, 25 % | 285, 7.6 % | 18, 0.9 % |
//! | sim v2 | 4191, 65 % | 977, 22 % | 460, 9.0 % | 252, 5.9 % |
//!
//! | >= 60 | 2-25 m | 25-50 m | 50-100 m | 100-163 m |
//! |---|---|---|---|---|
//! | real | 12912, 79 % | 8886, 50 % | 7959, 32 % | 1730, 9.2 % |
//! | sim v1 | 17635, 81 % | 11815, 52 % | 8480, 29 % | 2765, 14 % |
//! | sim v2 | 18196, 80 % | 11837, 53 % | 8782, 34 % | 6262, 24 % |
//!
//! v2 brings the far bright returns up (50-163 m at byte 90: 4x and 14x v1's) but is not
//! yet within issue 18's 30 %: too many strong bins within 25 m, too few bright ones at
//! 25-100 m, and far too much medium power beyond 100 m (the skyline's far walls).
//!
//! Conventions (DESIGN.md section 2): sensor frame x forward, y right; yaw positive turns x
//! towards y (a right turn); the scan frame is the sensor pose at the scan mid-time
//! `ceil((first_row + last_row) / 2)`; gt rows are `T_{k-1,k}`. Each azimuth row is measured
//! from the sensor pose at its own timestamp ([`DistortionTime::RowTimestamp`]), so motion
//! distorts the scan like the real sensor and row-timestamp motion compensation is exact.

pub mod clutter;
pub mod config;
pub mod error;
mod grid;
pub mod noise;
pub mod output;
pub mod realism;
mod rng;
pub mod route;
mod sensor;
pub mod simulator;
pub mod timing;
pub mod traffic;
pub mod world;
pub mod worldgen;

pub use config::{
    ArtefactConfig, DistortionTime, Kinematics, RouteConfig, RouteSource, SensorConfig, SimConfig,
    TrafficConfig, WorldConfig, WorldModel,
};
pub use error::{Result, SimError};
pub use output::{simulate, write_dataset, SimSummary};
pub use route::{Polyline, Route, RouteKind, TrajectorySample};
pub use simulator::{SimScan, Simulator};
pub use traffic::{Traffic, Vehicle, VehicleKind};
pub use world::{Material, PointReflector, Shape, Surface, World};

use std::path::Path;

impl SimConfig {
    /// The default urban loop driven for `seconds` with `seed` and `traffic` vehicles in
    /// range on average: the config behind [`quick_dataset`].
    pub fn quick(seconds: f64, seed: u64, traffic: f64) -> Self {
        SimConfig {
            seed,
            duration_s: Some(seconds),
            traffic: TrafficConfig {
                vehicles_in_range: traffic,
                ..TrafficConfig::default()
            },
            ..SimConfig::default()
        }
    }
}

/// Writes a short realistic drive (the default urban loop, full-size CTS350-X scans) of
/// `seconds` into `dir`, for other crates' tests: about 4 scans per second of driving,
/// generated at tens of scans per second. Same arguments, same bytes.
pub fn quick_dataset(dir: &Path, seconds: f64, seed: u64, traffic: f64) -> Result<SimSummary> {
    simulate(&SimConfig::quick(seconds, seed, traffic), dir)
}
