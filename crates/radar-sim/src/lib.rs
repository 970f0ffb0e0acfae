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
//! elevated point targets; heavier-tailed signs; fewer parked cars; the default before v3)
//! or `v3` (the default): v2's districts with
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
//! - **the real sensor's point response** ([`ResponseConfig`]): bright peaks on the real
//!   scans are 1.3-1.6 rows wide along azimuth and 8.5-9.4 bins along range at -3 dB
//!   (`SIM_PSF=1` with the `structure_spread` example); v3 draws them with a 1.27 deg
//!   two-way beam (the 1.8 deg one-way beam squared; the antenna's sidelobes stay) and a
//!   9-bin range PSF (1.3-1.5 rows, 8-9 bins; v1 / v2: 2.0 rows, 6.3 bins), and point
//!   targets (details, poles, signs: several scatterers per cell) fluctuate as the rest
//!   (`response.point_speckle = false` draws them steady, for the geometry tests);
//! - **facade details hide each other at grazing incidence** (their facade's normal is
//!   known): below 12 deg between the sight line and the facade only `tan psi / tan 12`
//!   of a reveal's corner is lit, and a corner reflector returns as the square of its lit
//!   aperture ([`FacadeConfig::detail_shadow_grazing_deg`]): far down a street the
//!   details fade, across it they stay;
//! - **below the beam**: cars (parked and passing, and their wheels, plates, mirrors) lie
//!   below the roof-mounted sensor's elevation beam nearby and are lit by its skirt
//!   ([`HeightConfig::beam_edge_deg`]); ground clutter is shadowed by the clutter in front
//!   of it, rises to its full level at 64 m, where the beam's lower edge meets the ground,
//!   and the paved street returns a little ([`HeightConfig::road_clutter`]).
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
//! | **v3, tiny route** | 4127, 61 % | 1410, 23 % | 577, 8.7 % | 98, 1.8 % |
//! | **v3, loop** | 3797, 55 % | 1845, 24 % | 816, 11.4 % | 134, 2.5 % |
//! | **v3, full_seq_1 route** | 3484, 52 % | 1398, 23 % | 765, 11.3 % | 119, 1.9 % |
//!
//! | >= 60 | 2-25 m | 25-50 m | 50-100 m | 100-163 m |
//! |---|---|---|---|---|
//! | real | 12912, 79 % | 8886, 50 % | 7959, 32 % | 1730, 9.2 % |
//! | v1, tiny route | 17635, 81 % | 11815, 52 % | 8480, 29 % | 2765, 14 % |
//! | v2, tiny route | 18196, 80 % | 11837, 53 % | 8782, 34 % | 6262, 24 % |
//! | v2, loop | 15840, 77 % | 12204, 52 % | 10420, 32 % | 3999, 18 % |
//! | v2, full_seq_1 route | 14543, 77 % | 10658, 56 % | 9022, 37 % | 5030, 23 % |
//! | **v3, tiny route** | 14149, 77 % | 8214, 46 % | 6201, 28 % | 1835, 11.9 % |
//! | **v3, loop** | 11843, 73 % | 8559, 46 % | 7092, 27 % | 2097, 11.3 % |
//! | **v3, full_seq_1 route** | 11820, 72 % | 8169, 48 % | 7485, 32 % | 1997, 12.2 % |
//!
//! The worst cell of v3 per drive (`structure_spread -- v3 tiny:S,loop:S,full:S` for
//! seeds S = 1, 2, 3; 16 cells each), before -> after issue 18's second v3 step (the
//! point response, detail shadowing, below-beam cars, ground clutter):
//!
//! | seed | tiny route | loop | full_seq_1 route | cells outside +-30 % |
//! |---|---|---|---|---|
//! | 1 | +46 -> -49 % | +65 -> -28 % | +58 -> -32 % | 13 -> 5 of 48 |
//! | 2 | +92 -> -41 % | +56 -> -50 % | +132 -> +81 % | 15 -> 11 of 48 |
//! | 3 | +106 -> +45 % | +111 -> +36 % | +104 -> +53 % | 17 -> 9 of 48 |
//!
//! (v2: +262, +131, +191 % at seed 1.) The loop at seed 1 is within 30 % in every cell.
//! The third step, the measured volume tail (0.1 m, `ResponseConfig::volume_tail_m`; the
//! tables above are after it), mostly lowers medium power inside 25 m (tiny's route 16353
//! -> 14149 bins per scan, real 12912); worst cells after it: seed 1 -49 / -27 / +33 %,
//! seed 2 -41 / -50 / +80 %, seed 3 +43 / +34 / +53 %; 24 of 144 cells outside 30 %. The
//! counts below are before it.
//! Over the 9 drives, medium power (>= 60) beyond 100 m is now within 30 % on 5 (bins,
//! +5 to +81 %; before none, +32 to +132 %) and 6 (azimuths), medium power at 25-50 m on
//! all 9 (before 4), bright (>= 90) bins at 25-50 m on 6 (before 3) and their azimuth
//! share on 7 (+8 to +51 %, before +18 to +63 %), bright bins inside 25 m on 8. Still
//! open (25 of 144 cells, before 45): bright bins at 50-100 m too few (-32 to -50 % on 4
//! drives, within 30 % on 5; before on 7): the real street's bright returns there are
//! longer along range than v3's facade details, which now fade down the street; medium
//! power beyond 100 m on the full_seq_1 route at seeds 2-3 (+81, +53 % bins) and seed 1
//! (+32 % azimuths), tiny's route and the loop at seed 3 (+45, +36 % bins); bright
//! returns at 25-100 m on the full_seq_1 route at seeds 2-3 (+46 to +66 % azimuths, +35
//! and +46 % bins at 25-50 m) and the loop at seed 3 (+32 % bins); bright returns beyond
//! 100 m on tiny's route at seed 1 (-39 % bins, -31 % azimuths), the loop at seed 2
//! (-31 % bins), +31 % azimuths on the full_seq_1 route at seed 2 and the loop at seed 3;
//! tiny's route at seed 2: medium azimuths at 50-100 m -32 %, bright bins inside 25 m
//! +31 %. The worst raw-byte statistic per drive (median, p90, p99, zeros, band means,
//! far background) is -19 to +13 % (before: -31 to +17 %).
//!
//! Where the open cells come from (`SIM_RUNS=1` / `SIM_RUNS=60` with `structure_spread`:
//! per band the run lengths of strong bins along range and their bearing). The bright runs
//! along range are alike (at 50-100 m 54 % of the real bright bins, 50-58 % of v3's, in
//! runs of 10-19 bins); what differs is where they lie. Of the real bins >= 90 within 22.5
//! deg of the street axis (ahead or behind) there are, per scan, 759 / 756 / 979 / 153 in
//! the four bands, v3 174-418 / 573-1134 / 410-525 / 43-128 over the 9 drives; across it
//! 2692 / 698 / 146 / 6, v3 3071-4171 / 666-1239 / 147-614 / 28-93. Bins >= 60 beyond 100
//! m: real 1592 along, 138 across; v3 1174-1935 along, 546-1275 across (tiny's route at
//! seeds 1 and 3, the full_seq_1 route at seed 2). So v3 sees half the real bright structure
//! down the street beyond 50 m and more across it (junctions, turns, gaps and open ground
//! along its routes, where the one real street is closed). By range (`SIM_PROFILE=1`, per
//! scan and 12.5 m the bins >= 90 along the axis): real 350 / 293 / 211 / 124 at 50-100 m, v3
//! 172-242 / 110-191 / 60-98 / 31-62 over the 9 drives, while at 25-50 m v3 has as many
//! as the real scans (285-608 / 278-526, real 320 / 424); across the axis beyond 50 m the
//! real scans have 33 / 49 / 59 / 5, v3 67-249 / 37-155 / 16-144 / 7-77 (inside 25 m along
//! the axis the real scans' 196 / 544 against v3's 5-30 / 186-407 are likely the traffic
//! around the real car; the samples have none). Two physical mechanisms for the
//! first, both off by default because alone they also raise the cells that are already
//! too high (bright bins at 25-50 m, medium power beyond 100 m): facade protrusions, the
//! vertical dihedrals of pilasters, pipes and bays that stay lit at grazing incidence
//! ([`FacadeConfig::protrusion_spacing_m`]: 24 -> 27 of 144 cells), and pavements paved up
//! to the building line ([`HeightConfig::paved_forecourts`]: along-street bright bins at
//! 50-100 m 410-525 -> 490-628 per scan, 24 -> 29 cells). No combination tried (with the
//! details' cross-section, the facade's diffuse exponent, the ground obstruction, the
//! background and skyline) does better than 21-22 of 144 on the 9 drives (a diffuse
//! exponent of 5 alone: 21, but a raw-byte statistic 21 % off), and the two best there give
//! 18 and 21 of 96 on seeds 7-8, where v3 as it is gets 18: none is kept. Traffic (4 or 8 vehicles in
//! range) hides far structure and lowers the far bright bins further (29, 31 cells).
//!
//! Tried in session 13 and not kept (a `v4` world model, not merged): the streets closed
//! and the views down side streets cut together, as the along/across split above asks:
//! centre-district frontage all terraces (0.95 facades, no open plots; v3 0.85 / 0.03),
//! fewer and narrower gaps between buildings (0.04 of 2-4 m; v3 0.1 of 3-8 m), corner
//! buildings up to the side street's kerb, and side streets 40 m long either side of a
//! junction on gt routes (v3 150 m). Cells outside 30 % (`structure_spread -- v3,v4
//! tiny:S,loop:S,full:S`, `out30=` per drive): 24 -> 20 of 144 on seeds 1-3, 18 -> 15 of 96
//! on held-out seeds 7-8, almost all of the gain on the full_seq_1 route (13 -> 5; tiny's
//! route 6 -> 8), bright bins at 50-100 m still -30 to -54 % on 6 of 15 drives; and the worst
//! raw-byte statistic -28 % (p90 on tiny's route at seed 3: 21 against the real 29; v3 -19
//! %): the closed sides also take the weak returns from beyond the first row. Each part
//! alone was worse than v3 (the closure 31 / 18 cells, the short side streets 26 / 17);
//! ground and road clutter, background density, obstruction, diffuse exponent, detail gain
//! and shadowing, kerb poles as line targets, more parked cars and cluttered side streets
//! on top gave 20-48 of 144 with p90 still -25 to -29 %. Generation speed unchanged (25-26
//! scans/s both, 4 vehicles, 2 threads).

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
