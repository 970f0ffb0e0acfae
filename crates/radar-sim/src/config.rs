//! Simulation configuration: sensor, route, world, traffic and artefacts.
//!
//! Every struct implements [`Default`] with the documented values (a Navtech CTS350-X as
//! mounted on the Oxford Radar RobotCar, driving a procedural urban loop) and
//! `serde` (missing fields take their defaults), so a config can be stored next to a dataset
//! (`sim.json`) and read back.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use crate::error::{Result, SimError};

/// Everything that defines a simulated traversal. Same config (seed included) gives a
/// byte-identical dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Master seed: traffic, timing jitter, speckle and artefacts derive from it, and the
    /// world and route too unless [`TraversalConfig::world_seed`] is set. Default 1.
    pub seed: u64,
    /// How long to drive, seconds; `None` drives the whole route once. Default `None`.
    pub duration_s: Option<f64>,
    /// UNIX time of the first azimuth row of scan 0, microseconds. Default
    /// 1_600_000_000_000_000 (2020-09-13). Ignored for ground-truth routes, which keep the
    /// real traversal's times.
    pub start_time_us: i64,
    /// Where the vehicle drives.
    pub route: RouteConfig,
    /// The radar.
    pub sensor: SensorConfig,
    /// The static surroundings.
    pub world: WorldConfig,
    /// Moving vehicles.
    pub traffic: TrafficConfig,
    /// Sensor artefacts (noise, sidelobes, ghosts, streaks, dropped rows).
    pub artefacts: ArtefactConfig,
    /// Write per-scan static/moving label images under `labels/`. Default false.
    pub write_labels: bool,
    /// How this traversal relates to other traversals of the same world (world seed,
    /// direction, start point, parked cars). Default: the world of `seed`, driven forward
    /// from the start. Left out of `sim.json` when default, so older datasets keep their
    /// bytes.
    #[serde(skip_serializing_if = "TraversalConfig::is_default")]
    pub traversal: TraversalConfig,
}

/// The same world on another day: what stays (the static world and the route, fixed by
/// `world_seed`) and what changes with [`SimConfig::seed`] (traffic, the parked cars that
/// moved, noise, timing), plus which way and from where the route is driven.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TraversalConfig {
    /// Seed of the static world and the route; `None` (default) uses [`SimConfig::seed`],
    /// so a dataset without it is exactly what it was before traversals existed.
    pub world_seed: Option<u64>,
    /// Drive the route backwards (last sample first, heading turned by 180 deg). The world
    /// is built from the forward route, so both directions see the same world. Default false.
    pub reverse: bool,
    /// Start this far along the (possibly reversed) route, metres of driven path. Default 0.
    pub start_offset_m: f64,
    /// Share of the world's parked cars absent on a day whose `seed` differs from the
    /// world seed (each car drawn independently from `seed` and its position), in [0, 1].
    /// Default 0.3. The day whose seed equals the world seed has all of them.
    pub parked_car_churn: f64,
}

impl Default for TraversalConfig {
    fn default() -> Self {
        TraversalConfig {
            world_seed: None,
            reverse: false,
            start_offset_m: 0.0,
            parked_car_churn: 0.3,
        }
    }
}

impl TraversalConfig {
    /// Whether every field has its default (then `sim.json` leaves the section out).
    pub fn is_default(&self) -> bool {
        *self == TraversalConfig::default()
    }

    /// Checks every field; the error names the offending one.
    pub fn validate(&self) -> Result<()> {
        if !(self.start_offset_m.is_finite() && self.start_offset_m >= 0.0) {
            return Err(SimError::Config(format!(
                "traversal.start_offset_m = {}: must be a distance >= 0 m",
                self.start_offset_m
            )));
        }
        if !(0.0..=1.0).contains(&self.parked_car_churn) {
            return Err(SimError::Config(format!(
                "traversal.parked_car_churn = {}: must be in [0, 1]",
                self.parked_car_churn
            )));
        }
        Ok(())
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            duration_s: None,
            start_time_us: 1_600_000_000_000_000,
            route: RouteConfig::default(),
            sensor: SensorConfig::default(),
            world: WorldConfig::default(),
            traffic: TrafficConfig::default(),
            artefacts: ArtefactConfig::default(),
            write_labels: false,
            traversal: TraversalConfig::default(),
        }
    }
}

impl SimConfig {
    /// Checks every field; the error names the offending one.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(SimError::Config(m));
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return bad(format!(
                    "duration_s = {d}: must be a positive number of seconds"
                ));
            }
        }
        self.sensor.validate()?;
        self.route.validate()?;
        self.world.validate()?;
        self.traffic.validate()?;
        self.traversal.validate()?;
        self.artefacts.validate()
    }

    /// The seed of the static world and the route: `traversal.world_seed`, else `seed`.
    pub fn world_seed(&self) -> u64 {
        self.traversal.world_seed.unwrap_or(self.seed)
    }
}

/// The route source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RouteConfig {
    /// Procedural loop or ground-truth CSV. Default [`RouteSource::Loop`].
    pub source: RouteSource,
    /// Cruise speed on straight roads, m/s. Default 9.0 (about 32 km/h).
    pub cruise_speed_mps: f64,
    /// Lateral acceleration limit in turns, m/s^2. Default 2.0.
    pub lateral_accel_mps2: f64,
    /// Longitudinal acceleration/braking limit, m/s^2. Default 1.5.
    pub accel_mps2: f64,
    /// Probability of stopping at each junction (traffic lights). Default 0.3.
    pub stop_probability: f64,
    /// Stop duration range, seconds. Default [2.0, 8.0].
    pub stop_duration_s: [f64; 2],
    /// Procedural loop: block side length range, metres. Default [80.0, 140.0].
    pub block_size_m: [f64; 2],
    /// Ground-truth routes: spacing range of the side streets crossing straight stretches
    /// (junctions for the world and for crossing traffic), metres. Default [120.0, 250.0].
    pub side_street_spacing_m: [f64; 2],
    /// Ground-truth routes: length of crossing streets on either side of a junction,
    /// metres. Default 150.0.
    pub crossing_street_length_m: f64,
    /// Procedural loop: how the platform turns. Default [`Kinematics::Car`] (no pivots).
    pub kinematics: Kinematics,
    /// Procedural loop, [`Kinematics::Car`]: smallest turning radius of the driven path,
    /// metres. Default 5.0 (a car's is about 5 m; the loop's junction arcs are 9-13 m).
    pub min_turn_radius_m: f64,
    /// Procedural loop: yaw-rate limit, rad/s (speed is lowered in turns so that
    /// `speed * curvature` stays below it). Default 0.6 (34 deg/s).
    pub max_yaw_rate_radps: f64,
    /// Procedural loop, [`Kinematics::SkidSteer`]: yaw rate of a pivot on the spot, rad/s.
    /// Default 0.8.
    pub pivot_yaw_rate_radps: f64,
}

/// How a procedural route's platform turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kinematics {
    /// A car: every turn an arc of at least `min_turn_radius_m`, yaw rate and lateral
    /// acceleration bounded, speed changes at most `accel_mps2`; laps are joined without a
    /// U-turn (a detour round the first block).
    #[default]
    Car,
    /// A skid-steer platform that may pivot: where the loop reverses direction (between
    /// laps) it stops and turns on the spot at `pivot_yaw_rate_radps`. Opt-in, for
    /// recovery tests.
    SkidSteer,
}

impl Default for RouteConfig {
    fn default() -> Self {
        RouteConfig {
            source: RouteSource::Loop,
            cruise_speed_mps: 9.0,
            lateral_accel_mps2: 2.0,
            accel_mps2: 1.5,
            stop_probability: 0.3,
            stop_duration_s: [2.0, 8.0],
            block_size_m: [80.0, 140.0],
            side_street_spacing_m: [120.0, 250.0],
            crossing_street_length_m: 150.0,
            kinematics: Kinematics::Car,
            min_turn_radius_m: 5.0,
            max_yaw_rate_radps: 0.6,
            pivot_yaw_rate_radps: 0.8,
        }
    }
}

impl RouteConfig {
    fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "route.{name} = {v}: must be positive"
                )))
            }
        };
        pos("cruise_speed_mps", self.cruise_speed_mps)?;
        pos("lateral_accel_mps2", self.lateral_accel_mps2)?;
        pos("accel_mps2", self.accel_mps2)?;
        if !(0.0..=1.0).contains(&self.stop_probability) {
            return Err(SimError::Config(format!(
                "route.stop_probability = {}: must be in [0, 1]",
                self.stop_probability
            )));
        }
        let [a, b] = self.stop_duration_s;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b) {
            return Err(SimError::Config(format!(
                "route.stop_duration_s = [{a}, {b}]: need 0 <= min <= max"
            )));
        }
        let [a, b] = self.block_size_m;
        if !(a.is_finite() && b.is_finite() && 40.0 <= a && a <= b) {
            return Err(SimError::Config(format!(
                "route.block_size_m = [{a}, {b}]: need 40 <= min <= max"
            )));
        }
        let [a, b] = self.side_street_spacing_m;
        if !(a.is_finite() && b.is_finite() && 40.0 <= a && a <= b) {
            return Err(SimError::Config(format!(
                "route.side_street_spacing_m = [{a}, {b}]: need 40 <= min <= max"
            )));
        }
        pos("crossing_street_length_m", self.crossing_street_length_m)?;
        pos("min_turn_radius_m", self.min_turn_radius_m)?;
        pos("max_yaw_rate_radps", self.max_yaw_rate_radps)?;
        pos("pivot_yaw_rate_radps", self.pivot_yaw_rate_radps)?;
        if self.min_turn_radius_m > 9.0 {
            return Err(SimError::Config(format!(
                "route.min_turn_radius_m = {}: at most 9 (the loop's junction arcs)",
                self.min_turn_radius_m
            )));
        }
        Ok(())
    }
}

/// Where the route comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RouteSource {
    /// A procedural closed urban loop on a jittered street grid, with junctions, stops and
    /// revisits in the same and in the opposite direction (about 2 km).
    Loop,
    /// A ground-truth odometry CSV (`radar_odometry.csv` columns); the vehicle follows the
    /// composed poses, interpolated smoothly, with the real traversal's times.
    GroundTruth(PathBuf),
}

/// The radar (defaults: Navtech CTS350-X of the Oxford Radar RobotCar).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SensorConfig {
    /// Azimuth rows per rotation. Default 400.
    pub azimuths: usize,
    /// Encoder counts per turn. Default 5600 (row i has encoder `first_encoder + i * 5600/400`).
    pub encoder_size: u16,
    /// Encoder value of row 0. Default 13 (as the real scans: 13, 27, ..., 5599).
    pub first_encoder: u16,
    /// Rotation period, microseconds. Default 250_000 (4 Hz).
    pub rotation_period_us: i64,
    /// Range bins per row. Default 3768 (162.8 m).
    pub bins: usize,
    /// Range bin size, metres (bin k centred at `(k + 0.5) * res`). Default 0.0432.
    pub range_resolution_m: f64,
    /// Two-way azimuth beam width (power, full width at half maximum), degrees. Default 1.8.
    pub beam_width_deg: f64,
    /// Rays cast per azimuth row, spread over the row's azimuth step. Default 4.
    pub rays_per_azimuth: usize,
    /// Rows per timing packet (rows arrive in bursts). Default 16.
    pub packet_rows: usize,
    /// Offset of row 0 inside its packet (the real scans start with a 14-row packet). Default 2.
    pub packet_phase: usize,
    /// Range-law exponent of the received power after the sensor's range gain. Default 2.0.
    pub range_exponent: f64,
    /// Closest range at which the sensor sees anything (the roof-mounted beam passes over
    /// nearer objects), metres. Default 4.5.
    pub min_range_m: f64,
    /// Power of a normal-incidence concrete wall at 10 m, in output bytes. Default 116
    /// (fitted with the other defaults to the real scans' percentiles and range bands).
    pub reference_wall_byte: f64,
    /// Bytes per decade of power in the logarithmic output (`byte = k log10(power)`).
    /// Default 20.3 (fits the quantisation steps 6, 9, 12, 14, 15, 17... of the real sensor).
    pub bytes_per_decade: f64,
    /// Largest output byte (the real sensor saturates at about 136). Default 136.
    pub max_byte: u8,
    /// Range resolution of the range point-spread function (power FWHM), bins. Default 6.0.
    pub range_psf_fwhm_bins: f64,
    /// Which time each azimuth's pose uses. Default [`DistortionTime::RowTimestamp`].
    pub distortion_time: DistortionTime,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            azimuths: 400,
            encoder_size: 5600,
            first_encoder: 13,
            rotation_period_us: 250_000,
            bins: 3768,
            range_resolution_m: radar_io::DEFAULT_RANGE_RESOLUTION_M,
            beam_width_deg: 1.8,
            rays_per_azimuth: 4,
            packet_rows: 16,
            packet_phase: 2,
            range_exponent: 2.0,
            min_range_m: 4.5,
            reference_wall_byte: 116.0,
            bytes_per_decade: 20.3,
            max_byte: 136,
            range_psf_fwhm_bins: 6.0,
            distortion_time: DistortionTime::RowTimestamp,
        }
    }
}

impl SensorConfig {
    /// Range of the last bin's far edge, metres.
    pub fn max_range_m(&self) -> f64 {
        self.bins as f64 * self.range_resolution_m
    }

    /// Encoder step between rows.
    pub fn encoder_step(&self) -> u16 {
        (self.encoder_size as usize / self.azimuths.max(1)) as u16
    }

    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(SimError::Config(m));
        if self.azimuths < 8 || self.encoder_size as usize % self.azimuths != 0 {
            return bad(format!(
                "sensor.azimuths = {}: need >= 8 and dividing encoder_size {}",
                self.azimuths, self.encoder_size
            ));
        }
        if self.first_encoder as usize >= self.encoder_size as usize / self.azimuths {
            return bad(format!(
                "sensor.first_encoder = {}: must be below the encoder step",
                self.first_encoder
            ));
        }
        if self.bins < 64 || self.bins > 20_000 {
            return bad(format!("sensor.bins = {}: need 64..=20000", self.bins));
        }
        let pos = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "sensor.{name} = {v}: must be positive"
                )))
            }
        };
        pos("range_resolution_m", self.range_resolution_m)?;
        pos("beam_width_deg", self.beam_width_deg)?;
        pos("range_exponent", self.range_exponent)?;
        pos("min_range_m", self.min_range_m)?;
        pos("bytes_per_decade", self.bytes_per_decade)?;
        pos("range_psf_fwhm_bins", self.range_psf_fwhm_bins)?;
        if self.rotation_period_us < 10_000 {
            return bad(format!(
                "sensor.rotation_period_us = {}: need >= 10000",
                self.rotation_period_us
            ));
        }
        if self.rays_per_azimuth == 0 || self.rays_per_azimuth > 32 {
            return bad(format!(
                "sensor.rays_per_azimuth = {}: need 1..=32",
                self.rays_per_azimuth
            ));
        }
        if self.packet_rows == 0 || self.packet_phase >= self.packet_rows {
            return bad(format!(
                "sensor.packet_rows = {}, packet_phase = {}: need packet_phase < packet_rows",
                self.packet_rows, self.packet_phase
            ));
        }
        let row_us = self.rotation_period_us as f64 / self.azimuths as f64;
        if row_us * self.packet_rows as f64 <= 4000.0 {
            return bad(format!(
                "sensor: packets of {} rows last {:.0} us, too short for the bursty timing (need > 4 ms)",
                self.packet_rows,
                row_us * self.packet_rows as f64
            ));
        }
        Ok(())
    }
}

/// Which time the pose of each azimuth row is taken at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistortionTime {
    /// The row's own (bursty) timestamp: motion compensation with the row timestamps is exact.
    RowTimestamp,
    /// A uniform rotation between the scan's first and last rows: like the physical sensor,
    /// whose timestamps are packet arrival times (a few ms of timing error).
    UniformRotation,
}

/// The procedural static world along the roads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WorldConfig {
    /// Fraction of road frontage with building facades (rest: fences, hedges, open). Default 0.5.
    pub facade_fraction: f64,
    /// Fraction of road frontage that is open (parks, wide junctions, car parks). Default 0.1.
    pub open_fraction: f64,
    /// Facade setback from the road centre line, metres. Default [8.0, 14.0].
    pub facade_setback_m: [f64; 2],
    /// Mean spacing of poles and signs along each side, metres. Default 15.0.
    pub pole_spacing_m: f64,
    /// Probability that a stretch of kerb has parked cars. Default 0.6.
    pub parked_car_fraction: f64,
    /// Mean spacing of roadside trees where there are trees, metres. Default 14.0.
    pub tree_spacing_m: f64,
    /// Weak ground clutter scatterers per 100 m^2 near roads. Default 4.0.
    pub clutter_density: f64,
    /// Background buildings (beyond the frontage) per hectare within 200 m of a road. Default 6.0.
    pub background_density: f64,
    /// Distributed ground clutter (verges, lawns, kerbs, rough ground) off the roads:
    /// peak power per bin (at 25 m, where the beam meets the ground) relative to a
    /// concrete wall at 10 m, linear, scaled by the patchy clutter map (0 disables).
    /// Default 0.0005 (more makes open ground glow, unlike the real scans).
    pub ground_clutter: f64,
    /// Side length of the ray-casting grid cells, metres. Default 4.0.
    pub grid_cell_m: f64,
    /// Which world model generates the world. Default [`WorldModel::V3`]; `v1` and `v2`
    /// reproduce the worlds (and scans) of earlier releases with the same seed. Stored in
    /// `sim.json` so results from different world models are never mixed.
    pub world_model: WorldModel,
    /// v2: fraction of background buildings whose upper storeys rise above the first row
    /// (seen over it: the skyline layer of [`crate::World`]). Default 0.25. v3 uses
    /// [`HeightConfig::tall_fraction`] instead.
    pub skyline_fraction: f64,
    /// v2: backscatter of skyline surfaces relative to the same surface at street level
    /// (the elevation beam's upper edge; upper storeys are the flat, window-studded part of a
    /// facade), linear. Default 0.7.
    pub skyline_gain: f64,
    /// v2: range from which skyline surfaces enter the elevation beam, metres (the gain
    /// rises as the square of range up to it). Default 60.0.
    pub skyline_full_range_m: f64,
    /// v2: side of the district cells along a route (dense centre, residential, open
    /// space), metres. Default 350.0.
    pub district_scale_m: f64,
    /// v3: how high structures are and what that hides (skyline over the first row, far
    /// structure down streets). Ignored by v1 and v2.
    pub heights: HeightConfig,
    /// v3: how facades and other surfaces return with incidence angle, and their details.
    /// Ignored by v1 and v2.
    pub facades: FacadeConfig,
    /// v3: the sensor's point response (azimuth beam and range resolution) as measured on
    /// the real scans, in place of [`SensorConfig::beam_width_deg`] and
    /// [`SensorConfig::range_psf_fwhm_bins`]. Ignored by v1 and v2.
    pub response: ResponseConfig,
}

/// World model v3: the point response of the real CTS350-X, measured on the real tiny
/// scans (`SIM_PSF=1 cargo run --release -p radar-sim --example structure_spread`: bright
/// isolated peaks are 1.3-1.6 rows wide at -3 dB and 2.4-3.1 at -10 dB along azimuth, and
/// 8.5-9.4 bins at -3 dB, 15-19 at -10 dB along range, at 10-160 m; v1 / v2's 1.8 deg and
/// 6 bins give 2.0 / 3.7-4.0 rows and 6.3 / 12 bins). A point target lit at byte 60 or 90
/// then covers as many rows and bins as on the real sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResponseConfig {
    /// Two-way azimuth beam width (power FWHM), degrees. Default 1.27: the datasheet's
    /// 1.8 deg is the one-way beam; sending and receiving through it squares the pattern,
    /// narrowing a Gaussian's FWHM by `sqrt(2)`.
    pub beam_width_deg: f64,
    /// Range point-spread function (power FWHM), bins (also the speckle's correlation
    /// length along range). Default 9.0 (0.39 m: the range window's main lobe).
    pub range_psf_fwhm_bins: f64,
    /// Depth over which returns from structure behind a surface decay, metres: v3's value
    /// of `artefacts.volume_tail_m` (which still disables the tail at 0). Default 0.1:
    /// the mean byte excess 16-40 bins beyond a bright peak over as far before it, at
    /// 10-50 m, is +3.9 on the real tiny scans, +14.7 to +18.3 with v2's 0.4 m and +4.5 to
    /// +5.9 with 0.1 m (`SIM_PSF=1` of the `structure_spread` example).
    pub volume_tail_m: f64,
    /// Whether point targets (facade details, poles, signs) fluctuate as the rest of the
    /// scene: several scatterers per resolution cell interfere, so the speckle of their
    /// bins multiplies their range response. Default true. `false` draws them steady (one
    /// scatterer, as in v1 / v2): the geometry tests measure a lone pole's peak to a
    /// fraction of a bin, which the speckle across v3's 9-bin range response moves by
    /// 0.135 m rms, unbiased (`tests/tests/sim_geometry.rs`).
    pub point_speckle: bool,
}

impl Default for ResponseConfig {
    fn default() -> Self {
        ResponseConfig {
            beam_width_deg: 1.27,
            range_psf_fwhm_bins: 9.0,
            volume_tail_m: 0.1,
            point_speckle: true,
        }
    }
}

impl WorldConfig {
    /// The sensor as the world model sees it: v3 with [`ResponseConfig`]'s point
    /// response, v1 / v2 `sensor` unchanged.
    pub fn effective_sensor(&self, sensor: &SensorConfig) -> SensorConfig {
        let mut s = sensor.clone();
        if self.world_model >= WorldModel::V3 {
            s.beam_width_deg = self.response.beam_width_deg;
            s.range_psf_fwhm_bins = self.response.range_psf_fwhm_bins;
        }
        s
    }
}

/// World model v3: surface backscatter against incidence angle and the facade details that
/// dominate it at grazing incidence (the long bright streaks along a street of the real
/// sensor are rows of window reveals, sills, pipes and signs, not the flat wall between).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FacadeConfig {
    /// Exponent `n` of the diffuse backscatter `cos^n` of incidence of every static surface
    /// (v1 / v2: `0.3 + 0.7 cos`, which keeps a third of the normal-incidence return at
    /// grazing incidence and fills far walls seen along streets with medium power).
    /// Default 3.0 (steeper than Lambert's `cos^2`: rendered, glazed and brick facades are
    /// smooth enough at this wavelength to send most of a grazing beam on down the street).
    pub diffuse_exponent: f64,
    /// Radar cross-section gain of the facade details (window reveals, sills, ledges,
    /// pipes: corner reflectors that return at any aspect) of buildings over v2's, linear.
    /// Default 20.0.
    pub detail_rcs_gain: f64,
    /// Range up to which the elevation beam covers more of a wall's height the farther
    /// the wall, metres: static surfaces' illuminated area grows by `min(r, this) / 10 m`
    /// beyond the 10 m calibration range (the wall's height over the elevation beam
    /// width; 10: no growth, the whole wall lit from 10 m, as v2). Default 20.0.
    pub elevation_fill_range_m: f64,
    /// Share of a point target's return (poles, signs, facade details, masts) that comes
    /// back late, spread over a tail behind it decaying over `point_tail_m` (multipath
    /// between the target, the ground and the facade behind it, and inside window reveals):
    /// the short bright radial streaks behind the real sensor's point returns. Default 0.0.
    pub point_tail_fraction: f64,
    /// Depth over which the point targets' multipath tails decay, metres. Default 1.0.
    pub point_tail_m: f64,
    /// Grazing angle (between the sight line and the facade), degrees, below which the
    /// facade details are partly hidden: of a window reveal `d` deep and `w` wide, seen
    /// along the facade at grazing angle `psi`, only `w tan(psi) / d` of the far side is
    /// lit (and a sill or pipe protruding `d` every `w` along the facade is as much behind
    /// the one in front), and a corner reflector's cross-section goes as the square of its
    /// lit aperture, so the return falls as `(sin(psi) / sin(this))^2` below it: far down
    /// a street the details fade (the real sensor's far facades are faint, thin lines),
    /// across it all are seen. 0 disables. Default 12.0 (`atan(0.25 m / 1.2 m)`).
    pub detail_shadow_grazing_deg: f64,
    /// Spacing range of the protrusions along urban facades (pilasters, downpipes, bays,
    /// shopfront fascias, signs on brackets), metres, drawn uniformly between them; `[0,
    /// 0]`: none. A protrusion `p` deep forms a vertical dihedral with the facade in front
    /// of it, which retroreflects at any angle in its quadrant, grazing ones included: its
    /// lit aperture is `min(w sin psi, p cos psi)` (psi the grazing angle, `w` the facade run
    /// from the protrusion in front, which hides it below `sin psi = p / w`) and its return
    /// goes as the square of that. So down a street the protrusions stay bright (the real
    /// sensor's long bright lines along the facades ahead and behind) while across it, at
    /// normal incidence, they vanish into the flat facade. Drawn from a stream of their
    /// own, so the rest of the world is the same with or without them.
    ///
    /// Default `[0, 0]` (none): measured alone (`structure_spread -- v3` over the 9 drives,
    /// tiny / loop / full_seq_1 routes x seeds 1-3; 24 of 144 cells outside 30 % without
    /// them) they raise the bright bins at 50-100 m by 5-10 points of the real value, but
    /// as much at 25-50 m and beyond 100 m, where v3 is already too bright on most drives:
    /// `[3, 9]` 27 cells, `[1.5, 4]` and `[1, 2.5]` worse still; with
    /// `protrusion_fill_range_m = 160` and `protrusion_rcs = [0.2, 4]` 25, with
    /// `detail_rcs_gain = 12` and `protrusion_rcs = [4, 80]` 22, but 18 of 96 on held-out
    /// seeds 7-8 as without them. What is off beyond 50 m is less the facades' shape than
    /// where v3 sees bright structure: of the real scans' bins >= 90, 87 % at 50-100 m and
    /// 96 % beyond lie within 22.5 deg of the street axis (ahead or behind), v3's 44-76 %
    /// and 44-81 % on the 9 drives (at 25-50 m 52 %, v3 37-63 %; `SIM_RUNS=1`).
    pub protrusion_spacing_m: [f64; 2],
    /// Depth range of the protrusions, metres (drawn uniformly). Default [0.1, 0.4].
    pub protrusion_depth_m: [f64; 2],
    /// Radar cross-section range of a protrusion's dihedral at full aperture, relative to
    /// 1 m of concrete wall at normal incidence, at 10 m (log-uniform). Default [2.0, 40.0].
    pub protrusion_rcs: [f64; 2],
    /// Range up to which the elevation beam lights more of a protrusion's height, metres:
    /// a protrusion runs up its facade, a vertical line target whose return grows as
    /// `min(r, this) / 10 m` beyond the 10 m calibration range (10: a point target; 160
    /// with a 20x smaller `protrusion_rcs`: the same return at 10 m, 12 bytes more at
    /// 40 m, 24 at 160 m). Default 10.0.
    pub protrusion_fill_range_m: f64,
}

impl Default for FacadeConfig {
    fn default() -> Self {
        FacadeConfig {
            diffuse_exponent: 3.0,
            detail_rcs_gain: 20.0,
            elevation_fill_range_m: 20.0,
            point_tail_fraction: 0.0,
            point_tail_m: 1.0,
            detail_shadow_grazing_deg: 12.0,
            protrusion_spacing_m: [0.0, 0.0],
            protrusion_depth_m: [0.1, 0.4],
            protrusion_rcs: [2.0, 40.0],
            protrusion_fill_range_m: 10.0,
        }
    }
}

/// World model v3: heights of structures and the sight line over them. A skyline surface
/// (or an elevated point target) at range `t` with height `h` is seen over the ground-level
/// structure in front only where it rises above the steepest sight line over that structure,
/// `(h - sensor) / t > max_i (h_i - sensor) / t_i` over the opaque surfaces `i` the ray met
/// first; so tall buildings are seen over a low first row nearby, and far ones mostly down
/// streets and across open ground, as on the real sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HeightConfig {
    /// Height of the radar above the ground, metres (the Oxford RobotCar's roof mount).
    /// Default 2.0.
    pub sensor_height_m: f64,
    /// Height range of first-row buildings (urban facades, houses, background blocks),
    /// metres, drawn per surface. Default [6.0, 14.0].
    pub building_height_m: [f64; 2],
    /// Height range of the skyline layer's taller buildings, metres, drawn per building.
    /// Default [14.0, 36.0].
    pub skyline_height_m: [f64; 2],
    /// Height of walls, fences, hedges, cars and other low opaque structure, metres.
    /// Default 1.5 (below the sensor: they never hide the skyline).
    pub low_height_m: f64,
    /// Height of the part of a skyline wall that must clear the sight line for its full
    /// return (top storey, parapet), metres; less clearance returns proportionally less.
    /// Default 3.0.
    pub clearance_m: f64,
    /// One-way extinction of the sight line at sensor height per metre of ground clutter of
    /// unit density (the patchy map of verges, lawns, shrubs, bins and rough ground behind
    /// `ground_clutter`; roads are clear): ground-level returns across open ground fade
    /// with what the line crosses, those down a street do not. 1/m. Default 0.05.
    pub ground_obstruction_per_m: f64,
    /// Half-width of the paved street (road and pavements) on which the clutter map is zero,
    /// metres (v1 / v2: the road corridor, [`crate::worldgen::ROAD_CLEARANCE_M`]).
    /// Default 8.0.
    pub paved_half_width_m: f64,
    /// Backscatter of the ground clutter map relative to `ground_clutter` (what blocks the
    /// low sight line also returns: verges, shrubs, bins), linear. Default 4.0.
    pub clutter_gain: f64,
    /// Range at which the level elevation beam, from `sensor_height_m`, fully meets the
    /// ground, metres: ground clutter rises as `r^3` up to it and falls as `r^-1.5` beyond
    /// (v1 / v2: 25, a wide beam). Default 64.0: the lower edge of a 1.8 deg beam meets
    /// the ground 2 m below at about 64 m (with the clutter shadowed by the clutter in
    /// front of it, this no longer adds medium power beyond 100 m; at 25 m the mean bytes
    /// at 43-86 m were a further 3-9 points below the real scans').
    pub clutter_peak_range_m: f64,
    /// Share of background buildings taller than the first row (the skyline layer; v2's
    /// `skyline_fraction`, which v3 ignores): with heights, the tall ones are seen only
    /// where they rise over what is in front. Default 0.08.
    pub tall_fraction: f64,
    /// Depression of the level elevation beam's lower -3 dB edge, degrees (the same edge
    /// that meets the ground at `clutter_peak_range_m`): parked cars (their roofs
    /// `sensor_height_m - low_height_m` below the sensor) and their wheels are lit by the
    /// beam's Gaussian skirt nearby, fully only farther out. 0 disables. Default 1.8.
    pub beam_edge_deg: f64,
    /// Ground clutter density of the paved street (road and pavements, where the clutter
    /// map is zero), in units of the map's: asphalt, kerbs, drains and markings return a
    /// little and obstruct nothing (the real scans' weak speckle down the street corridor).
    /// Default 0.04 (fitted: the weak returns it adds bring the mean bytes at 43-86 m and
    /// every other raw-byte statistic within 20 % of the real scans on all of
    /// `structure_spread`'s routes and seeds 1-3; 0.1 lifts the median on the full_seq_1
    /// route by a quantisation step, +50 %).
    pub road_clutter: f64,
    /// Whether the ground between an urban facade and its road is paved (clear of the
    /// clutter map, as the road), not only the `paved_half_width_m` of the street: a city
    /// pavement runs up to the building line, so the low sight line down the street to
    /// the facades and their details crosses nothing. Default false: measured alone over
    /// the 9 drives of `structure_spread` (24 of 144 cells outside 30 % without), it lifts
    /// the bright bins at 50-100 m within 22.5 deg of the street axis from 410-525 to
    /// 490-628 per scan (real 979), but the bright bins at 25-50 m and the medium ones
    /// beyond 100 m with them, already too many on most drives: 29 cells (with
    /// `FacadeConfig::protrusion_spacing_m = [3, 9]` 33; with `ground_obstruction_per_m`
    /// 0.1 as well 27, 0.2 31).
    pub paved_forecourts: bool,
}

impl HeightConfig {
    fn validate(&self) -> Result<()> {
        let range = |name: &str, [a, b]: [f64; 2]| -> Result<()> {
            if a.is_finite() && b.is_finite() && 0.0 < a && a <= b {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "world.heights.{name} = [{a}, {b}]: need 0 < min <= max"
                )))
            }
        };
        range("building_height_m", self.building_height_m)?;
        range("skyline_height_m", self.skyline_height_m)?;
        if !(0.0..=1.0).contains(&self.tall_fraction) {
            return Err(SimError::Config(format!(
                "world.heights.tall_fraction = {}: must be in [0, 1]",
                self.tall_fraction
            )));
        }
        if !(self.clutter_gain.is_finite() && self.clutter_gain >= 0.0) {
            return Err(SimError::Config(format!(
                "world.heights.clutter_gain = {}: must be >= 0",
                self.clutter_gain
            )));
        }
        if !(self.ground_obstruction_per_m.is_finite() && self.ground_obstruction_per_m >= 0.0) {
            return Err(SimError::Config(format!(
                "world.heights.ground_obstruction_per_m = {}: must be >= 0",
                self.ground_obstruction_per_m
            )));
        }
        for (name, v) in [
            ("sensor_height_m", self.sensor_height_m),
            ("low_height_m", self.low_height_m),
            ("clearance_m", self.clearance_m),
            ("paved_half_width_m", self.paved_half_width_m),
            ("clutter_peak_range_m", self.clutter_peak_range_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::Config(format!(
                    "world.heights.{name} = {v}: must be positive"
                )));
            }
        }
        Ok(())
    }
}

impl Default for HeightConfig {
    fn default() -> Self {
        HeightConfig {
            sensor_height_m: 2.0,
            building_height_m: [6.0, 14.0],
            skyline_height_m: [14.0, 36.0],
            low_height_m: 1.5,
            clearance_m: 3.0,
            ground_obstruction_per_m: 0.05,
            paved_half_width_m: 8.0,
            clutter_gain: 4.0,
            clutter_peak_range_m: 64.0,
            tall_fraction: 0.08,
            beam_edge_deg: 1.8,
            road_clutter: 0.04,
            paved_forecourts: false,
        }
    }
}

/// The world generator's model (stored in `sim.json` as `world.world_model` and as the
/// top-level `world_model`). Ordered: a later model includes the earlier ones' structure.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum WorldModel {
    /// The first model: one mix of frontage everywhere, buildings near the road, nothing
    /// seen over the first row.
    V1,
    /// Issue 18: districts along the route (dense centre with long continuous facades,
    /// residential, open space), a skyline of taller buildings seen over the first row,
    /// point targets (signs, lamp posts, masts) by range. The default before v3.
    V2,
    /// Issue 18 continued: v2's districts with heights ([`HeightConfig`]: the skyline and
    /// elevated targets are seen only above the sight line over what is in front; the low
    /// sight line is obstructed across open ground) and facades whose flat parts fade at
    /// grazing incidence while their details return ([`FacadeConfig`]). The default: closer
    /// to the real scans' structure.
    #[default]
    V3,
}

impl WorldModel {
    /// The name stored in `sim.json` (`"v1"`, `"v2"`, `"v3"`).
    pub fn name(self) -> &'static str {
        match self {
            WorldModel::V1 => "v1",
            WorldModel::V2 => "v2",
            WorldModel::V3 => "v3",
        }
    }
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            facade_fraction: 0.5,
            open_fraction: 0.1,
            facade_setback_m: [8.0, 14.0],
            pole_spacing_m: 15.0,
            parked_car_fraction: 0.6,
            tree_spacing_m: 14.0,
            clutter_density: 4.0,
            background_density: 6.0,
            ground_clutter: 0.0005,
            grid_cell_m: 4.0,
            world_model: WorldModel::V3,
            skyline_fraction: 0.25,
            skyline_gain: 0.7,
            skyline_full_range_m: 60.0,
            district_scale_m: 350.0,
            heights: HeightConfig::default(),
            facades: FacadeConfig::default(),
            response: ResponseConfig::default(),
        }
    }
}

impl WorldConfig {
    fn validate(&self) -> Result<()> {
        let frac = |name: &str, v: f64| -> Result<()> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "world.{name} = {v}: must be in [0, 1]"
                )))
            }
        };
        frac("facade_fraction", self.facade_fraction)?;
        frac("open_fraction", self.open_fraction)?;
        frac("parked_car_fraction", self.parked_car_fraction)?;
        frac("skyline_fraction", self.skyline_fraction)?;
        if self.facade_fraction + self.open_fraction > 1.0 {
            return Err(SimError::Config(
                "world.facade_fraction + world.open_fraction must not exceed 1".into(),
            ));
        }
        let [a, b] = self.facade_setback_m;
        if !(a.is_finite() && b.is_finite() && 5.5 <= a && a <= b) {
            return Err(SimError::Config(format!(
                "world.facade_setback_m = [{a}, {b}]: need 5.5 <= min <= max"
            )));
        }
        let pos = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "world.{name} = {v}: must be positive"
                )))
            }
        };
        pos("pole_spacing_m", self.pole_spacing_m)?;
        pos("tree_spacing_m", self.tree_spacing_m)?;
        pos("grid_cell_m", self.grid_cell_m)?;
        pos("skyline_full_range_m", self.skyline_full_range_m)?;
        pos("district_scale_m", self.district_scale_m)?;
        let nonneg = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "world.{name} = {v}: must be >= 0"
                )))
            }
        };
        nonneg("clutter_density", self.clutter_density)?;
        nonneg("background_density", self.background_density)?;
        nonneg("ground_clutter", self.ground_clutter)?;
        nonneg("facades.diffuse_exponent", self.facades.diffuse_exponent)?;
        nonneg("facades.detail_rcs_gain", self.facades.detail_rcs_gain)?;
        frac(
            "facades.point_tail_fraction",
            self.facades.point_tail_fraction,
        )?;
        pos("facades.point_tail_m", self.facades.point_tail_m)?;
        pos(
            "facades.protrusion_fill_range_m",
            self.facades.protrusion_fill_range_m,
        )?;
        pos("response.beam_width_deg", self.response.beam_width_deg)?;
        pos(
            "response.range_psf_fwhm_bins",
            self.response.range_psf_fwhm_bins,
        )?;
        nonneg("response.volume_tail_m", self.response.volume_tail_m)?;
        let g = self.facades.detail_shadow_grazing_deg;
        if !(g.is_finite() && (0.0..=90.0).contains(&g)) {
            return Err(SimError::Config(format!(
                "world.facades.detail_shadow_grazing_deg = {g}: must be in [0, 90]"
            )));
        }
        let f = &self.facades;
        for (name, [a, b]) in [
            ("protrusion_spacing_m", f.protrusion_spacing_m),
            ("protrusion_depth_m", f.protrusion_depth_m),
            ("protrusion_rcs", f.protrusion_rcs),
        ] {
            let none = name == "protrusion_spacing_m" && a == 0.0 && b == 0.0;
            let range = a.is_finite() && b.is_finite() && 0.0 < a && a <= b;
            if !(none || range) {
                return Err(SimError::Config(format!(
                    "world.facades.{name} = [{a}, {b}]: need 0 < min <= max"
                )));
            }
        }
        self.heights.validate()
    }
}

/// Moving vehicles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrafficConfig {
    /// Mean number of moving vehicles within sensor range at any time (`--traffic N`).
    /// Default 4.
    pub vehicles_in_range: f64,
    /// Fraction of vehicles that are buses (12 x 2.5 m, strongly occluding). Default 0.2.
    pub bus_fraction: f64,
    /// Fraction of vehicles crossing the route at junctions (the rest drive along it, half
    /// of them oncoming). Default 0.25.
    pub crossing_fraction: f64,
    /// Vehicle speed range, m/s. Default [5.0, 12.0].
    pub speed_mps: [f64; 2],
}

impl Default for TrafficConfig {
    fn default() -> Self {
        TrafficConfig {
            vehicles_in_range: 4.0,
            bus_fraction: 0.2,
            crossing_fraction: 0.25,
            speed_mps: [5.0, 12.0],
        }
    }
}

impl TrafficConfig {
    fn validate(&self) -> Result<()> {
        if !(self.vehicles_in_range.is_finite() && (0.0..=100.0).contains(&self.vehicles_in_range))
        {
            return Err(SimError::Config(format!(
                "traffic.vehicles_in_range = {}: need 0..=100",
                self.vehicles_in_range
            )));
        }
        for (name, v) in [
            ("bus_fraction", self.bus_fraction),
            ("crossing_fraction", self.crossing_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(SimError::Config(format!(
                    "traffic.{name} = {v}: must be in [0, 1]"
                )));
            }
        }
        let [a, b] = self.speed_mps;
        if !(a.is_finite() && b.is_finite() && 0.5 <= a && a <= b) {
            return Err(SimError::Config(format!(
                "traffic.speed_mps = [{a}, {b}]: need 0.5 <= min <= max"
            )));
        }
        Ok(())
    }
}

/// Sensor artefacts. Levels in dB are relative to the target that causes them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ArtefactConfig {
    /// Mean noise power (linear units where `byte = k log10(power)`; below 2 the output is
    /// an exact zero). Default 2.5 (about 50% zeros in empty range, as the real sensor).
    pub noise_power: f64,
    /// Standard deviation of the per-row log noise level (natural log). Default 0.08 (the
    /// real rows' far-range means vary little).
    pub noise_row_sigma: f64,
    /// Independent looks averaged in the receiver noise (its power is Gamma distributed
    /// with this shape; returns from the scene keep fully developed speckle). Default 2
    /// (fits the real sensor's far-range histogram: 51% zeros, 20% sixes, 12% nines).
    pub noise_looks: usize,
    /// Depth over which returns from structure behind a surface decay (window recesses,
    /// interiors, foliage: walls look thick, as on the real sensor), metres.
    /// Default 0.4 (0 disables).
    pub volume_tail_m: f64,
    /// Near-range housing band: peak brightness in bytes (bins 0 to ~70). Default 46.
    pub housing_peak_byte: f64,
    /// Range sidelobe level, dB below the target (0 disables). Default 40.
    pub range_sidelobe_db: f64,
    /// Azimuth sidelobe level near the main lobe, dB below the target (0 disables). Default 32.
    pub azimuth_sidelobe_db: f64,
    /// Azimuth sidelobe half-width, degrees. Default 7.
    pub azimuth_sidelobe_extent_deg: f64,
    /// Multipath ghost level: extra loss of the mirror path, dB (0 disables). Default 14.
    pub ghost_loss_db: f64,
    /// Probability that an azimuth row is a bright interference streak. Default 0.0015.
    pub saturated_row_probability: f64,
    /// Probability that an azimuth row is dropped (valid byte 0, interpolated). Default 0.001.
    pub dropped_row_probability: f64,
}

impl Default for ArtefactConfig {
    fn default() -> Self {
        ArtefactConfig {
            noise_power: 2.5,
            noise_row_sigma: 0.08,
            noise_looks: 2,
            volume_tail_m: 0.4,
            housing_peak_byte: 46.0,
            range_sidelobe_db: 40.0,
            azimuth_sidelobe_db: 32.0,
            azimuth_sidelobe_extent_deg: 7.0,
            ghost_loss_db: 14.0,
            saturated_row_probability: 0.0015,
            dropped_row_probability: 0.001,
        }
    }
}

impl ArtefactConfig {
    /// A clean sensor: no noise variation, sidelobes, ghosts, streaks or dropped rows (the
    /// noise floor and housing band remain). Useful for geometry tests.
    pub fn clean() -> Self {
        ArtefactConfig {
            noise_row_sigma: 0.0,
            range_sidelobe_db: 0.0,
            azimuth_sidelobe_db: 0.0,
            ghost_loss_db: 0.0,
            saturated_row_probability: 0.0,
            dropped_row_probability: 0.0,
            ..ArtefactConfig::default()
        }
    }

    fn validate(&self) -> Result<()> {
        let nonneg = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(SimError::Config(format!(
                    "artefacts.{name} = {v}: must be >= 0"
                )))
            }
        };
        nonneg("noise_power", self.noise_power)?;
        if !(1..=16).contains(&self.noise_looks) {
            return Err(SimError::Config(format!(
                "artefacts.noise_looks = {}: need 1..=16",
                self.noise_looks
            )));
        }
        nonneg("noise_row_sigma", self.noise_row_sigma)?;
        nonneg("housing_peak_byte", self.housing_peak_byte)?;
        nonneg("volume_tail_m", self.volume_tail_m)?;
        nonneg("range_sidelobe_db", self.range_sidelobe_db)?;
        nonneg("azimuth_sidelobe_db", self.azimuth_sidelobe_db)?;
        nonneg(
            "azimuth_sidelobe_extent_deg",
            self.azimuth_sidelobe_extent_deg,
        )?;
        nonneg("ghost_loss_db", self.ghost_loss_db)?;
        for (name, v) in [
            ("saturated_row_probability", self.saturated_row_probability),
            ("dropped_row_probability", self.dropped_row_probability),
        ] {
            if !(0.0..=0.5).contains(&v) {
                return Err(SimError::Config(format!(
                    "artefacts.{name} = {v}: need 0..=0.5"
                )));
            }
        }
        Ok(())
    }
}
