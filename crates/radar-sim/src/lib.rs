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
//!   `radar.timestamps`, `gt/radar_odometry.csv`, `gt/world_poses.csv`, `sim.json`).
//! - [`TraversalConfig`]: the same world on another day. `world_seed` fixes the static
//!   world and the route; [`SimConfig::seed`] varies traffic, which parked cars are there
//!   (`parked_car_churn`), noise and timing; `reverse` and `start_offset_m` drive the route
//!   the other way or from part-way along it. Every dataset's `gt/world_poses.csv`
//!   ([`WorldPose`], format in [`output`]) puts its scans in the world frame, shared by all
//!   traversals of one world seed.
//!
//! ## World models
//!
//! `world.world_model` (stored in `sim.json`, also as its top-level `world_model`) selects
//! the generator: `v1` (one frontage mix everywhere, nothing seen beyond the first row),
//! `v2` (districts along the route: dense centre with long continuous terraces,
//! residential, open space; a skyline of taller buildings seen over the first row;
//! elevated point targets; heavier-tailed signs; fewer parked cars; the default) or `v3`
//! (opt-in, `world.world_model = "v3"`, until the suite's simulated figures are re-measured
//! on it): v2's districts with
//!
//! - **heights** ([`HeightConfig`]): every opaque ground-level surface has a height, and a
//!   skyline wall or elevated target is seen only where it rises above the sight line over
//!   what is in front of it (so tall buildings show over a low first row nearby and far
//!   ones mostly down streets); fewer of the background buildings are tall;
//! - **the low sight line over open ground** is obstructed in proportion to the ground
//!   clutter map it crosses (verges, shrubs, bins, rough ground; roads and pavements are
//!   clear), so ground-level structure across open land fades while a street stays open to
//!   160 m, and that clutter returns a little more;
//! - **facades** ([`FacadeConfig`]): the flat parts of walls return as `cos^3` of incidence
//!   (not v2's `0.3 + 0.7 cos`, which kept a third of the return at grazing incidence and
//!   filled far walls with medium power), their details (window reveals, sills, pipes:
//!   corner reflectors) 20x v2's cross-section, and a wall's lit height grows out to 20 m:
//!   the grazing-incidence streaks are rows of details, not a grey wall.
//!
//! Results of different models must not be mixed; v1 and v2 give exactly their old scans.
//!
//! Structure, real tiny scans (11) vs 22 simulated scans without traffic spread over
//! 20-320 s (tiny's gt route, the default loop) or over the whole 9 km full_seq_1 gt route,
//! seed 1: strong bins per scan and share of azimuths with one, per range band, printed by
//! `cargo run --release -p radar-sim --example structure_spread -- v2,v3 tiny:1,loop:1,full:1`
//! (`sim_realism` prints the same for the default loop with traffic and for tiny's route):
//!
//! | >= 90 | 2-25 m | 25-50 m | 50-100 m | 100-163 m |
//! |---|---|---|---|---|
//! | real | 3451, 52 % | 1454, 19 % | 1125, 9.3 % | 159, 2.6 % |
//! | v1, tiny route | 4755, 66 % | 1187, 25 % | 285, 7.6 % | 18, 0.9 % |
//! | v2, tiny route | 4191, 65 % | 977, 22 % | 460, 9.0 % | 252, 5.9 % |
//! | v2, loop | 4231, 62 % | 1173, 25 % | 533, 10.1 % | 136, 3.5 % |
//! | v2, full_seq_1 route | 3302, 57 % | 862, 22 % | 335, 8.9 % | 182, 3.6 % |
//! | **v3, tiny route** | 3870, 61 % | 1487, 24 % | 676, 9.2 % | 119, 2.2 % |
//! | **v3, loop** | 3939, 57 % | 2026, 25 % | 1108, 12.4 % | 166, 3.2 % |
//! | **v3, full_seq_1 route** | 3172, 53 % | 1435, 24 % | 844, 11.8 % | 128, 2.3 % |
//!
//! | >= 60 | 2-25 m | 25-50 m | 50-100 m | 100-163 m |
//! |---|---|---|---|---|
//! | real | 12912, 79 % | 8886, 50 % | 7959, 32 % | 1730, 9.2 % |
//! | v1, tiny route | 17635, 81 % | 11815, 52 % | 8480, 29 % | 2765, 14 % |
//! | v2, tiny route | 18196, 80 % | 11837, 53 % | 8782, 34 % | 6262, 24 % |
//! | v2, loop | 15840, 77 % | 12204, 52 % | 10420, 32 % | 3999, 18 % |
//! | v2, full_seq_1 route | 14543, 77 % | 10658, 56 % | 9022, 37 % | 5030, 23 % |
//! | **v3, tiny route** | 17041, 81 % | 11640, 53 % | 6881, 32 % | 2281, 13.5 % |
//! | **v3, loop** | 14869, 77 % | 12203, 51 % | 8428, 30 % | 2860, 12.6 % |
//! | **v3, full_seq_1 route** | 14173, 77 % | 12120, 56 % | 8192, 38 % | 2359, 14.6 % |
//!
//! The worst band is off by +46 % (tiny route), +65 % (loop), +58 % (full_seq_1) in v3
//! against +262 %, +131 %, +191 % in v2. v3 is within issue 18's +-30 % in most cells; still
//! open: medium power beyond 100 m (+30 to +65 % bins, +37 to +59 % of azimuths: far
//! facade details and poles, each drawn over more rows than the real sensor's), bright
//! returns at 25-50 m on too many azimuths (+24 to +28 %), and on tiny's route too few
//! bright bins at 50-100 m (-40 %). Over seeds 2 and 3 (tiny's route, the loop) and seed 2
//! (full_seq_1) the worst band ranges +56 to +132 % (v2: +94 to +277 %), always the bins
//! at >= 60 beyond 100 m.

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
    ArtefactConfig, DistortionTime, FacadeConfig, HeightConfig, Kinematics, ResponseConfig,
    RouteConfig, RouteSource, SensorConfig, SimConfig, TrafficConfig, TraversalConfig, WorldConfig,
    WorldModel,
};
pub use error::{Result, SimError};
pub use output::{
    read_world_poses, simulate, write_dataset, write_world_poses, SimSummary, WorldPose,
    WORLD_POSES_FILE,
};
pub use route::{Polyline, Route, RouteKind, TrajectorySample};
pub use simulator::{SimScan, Simulator};
pub use traffic::{Traffic, Vehicle, VehicleKind};
pub use world::{Heights, Material, PointReflector, Shape, Surface, World};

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
