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
//! - [`simulate`] / [`quick_dataset`]: write a dataset folder (`radar/<ts>.png`,
//!   `radar.timestamps`, `gt/radar_odometry.csv`, `sim.json`).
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
