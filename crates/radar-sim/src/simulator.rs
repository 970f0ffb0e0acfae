//! The streaming simulator: scans with exact ground truth, generated on demand.
//!
//! [`Simulator::scan`] synthesises scan `k` from scratch (random access, deterministic), so
//! scans can be generated in any order or in parallel and tests can run without a disk.

use radar_io::{mid_timestamp, PolarScan, Pose2, RelativePose, TimestampUs};
use rayon::prelude::*;

use crate::config::{DistortionTime, RouteSource, SimConfig};
use crate::error::{Result, SimError};
use crate::noise::{Quantiser, SpeckleBank};
use crate::route::Route;
use crate::sensor::{self, SensorModel};
use crate::timing;
use crate::traffic::Traffic;
use crate::world::World;
use crate::worldgen;

/// One simulated scan with its ground truth.
#[derive(Debug, Clone)]
pub struct SimScan {
    /// Scan index (0-based).
    pub index: usize,
    /// The polar scan exactly as it is written to `radar/<ts>.png`.
    pub scan: PolarScan,
    /// `T_world_scan`: the sensor's world pose at the scan mid-time
    /// `ceil((first + last) / 2)`, the frame the ground truth refers to.
    pub pose: Pose2,
    /// Per-bin labels (rows x bins, row-major) when requested: 0 = noise, 1 = static
    /// return, 2 = moving (traffic) return.
    pub labels: Option<Vec<u8>>,
}

/// A configured simulation: route, world, traffic and sensor model.
pub struct Simulator {
    config: SimConfig,
    route: Route,
    world: World,
    traffic: Traffic,
    model: SensorModel,
    scans: usize,
}

impl Simulator {
    /// Builds the route, world and traffic described by `config`.
    pub fn new(config: SimConfig) -> Result<Self> {
        config.validate()?;
        // the static world and the route come from the world seed, what changes from day
        // to day (traffic, parked cars, noise, timing) from the seed
        let world_seed = config.world_seed();
        let route = match &config.route.source {
            RouteSource::Loop => {
                let one =
                    Route::procedural_loop(&config.route, world_seed, config.start_time_us, 1)?;
                match config.duration_s {
                    Some(d) if d > one.duration_s() => {
                        let laps = (d / one.duration_s()).ceil() as usize;
                        Route::procedural_loop(
                            &config.route,
                            world_seed,
                            config.start_time_us,
                            laps,
                        )?
                    }
                    _ => one,
                }
            }
            RouteSource::GroundTruth(path) => {
                let mut route = Route::from_ground_truth_csv(path)?;
                route.add_crossing_streets(
                    config.route.side_street_spacing_m,
                    config.route.crossing_street_length_m,
                    world_seed,
                );
                route
            }
        };
        let world = worldgen::generate_for_day(
            &config.world,
            &route,
            world_seed,
            config.seed,
            config.traversal.parked_car_churn,
        );
        let t = &config.traversal;
        let route = route.driven(t.reverse, t.start_offset_m)?;
        let duration = config
            .duration_s
            .unwrap_or(f64::INFINITY)
            .min(route.duration_s());
        let traffic = Traffic::generate(&config.traffic, &route, duration, config.seed);
        Self::from_parts(config, route, world, traffic)
    }

    /// A simulator over a given route, world and traffic (e.g. a hand-made test scene).
    /// The duration is `config.duration_s` (at most the route's).
    pub fn from_parts(
        config: SimConfig,
        route: Route,
        world: World,
        traffic: Traffic,
    ) -> Result<Self> {
        config.validate()?;
        let duration = config
            .duration_s
            .unwrap_or(f64::INFINITY)
            .min(route.duration_s());
        let period = config.sensor.rotation_period_us as f64;
        // the last scan's rows (and the azimuth margin after them) stay inside the route
        let usable = duration * 1e6 - 0.2 * period;
        let scans = (usable / period).floor().max(0.0) as usize;
        if scans < 2 {
            return Err(SimError::Config(format!(
                "duration {duration:.3} s gives {scans} scans: need at least 2 (>= {:.2} s)",
                2.2 * period * 1e-6
            )));
        }
        let quant = Quantiser::new(config.sensor.bytes_per_decade, config.sensor.max_byte);
        // v3 replaces the point response by the one measured on the real scans (the
        // sensor model applies it itself, keeping the antenna's sidelobes)
        let psf = config
            .world
            .effective_sensor(&config.sensor)
            .range_psf_fwhm_bins;
        let bank = SpeckleBank::new(1 << 20, psf, config.seed);
        let model = SensorModel::new(
            &config.sensor,
            &config.artefacts,
            &config.world,
            quant,
            bank,
        );
        Ok(Simulator {
            config,
            route,
            world,
            traffic,
            model,
            scans,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The route driven.
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// The static world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The moving vehicles.
    pub fn traffic(&self) -> &Traffic {
        &self.traffic
    }

    /// Number of scans.
    pub fn len(&self) -> usize {
        self.scans
    }

    /// Whether there are no scans (never true for a constructed simulator).
    pub fn is_empty(&self) -> bool {
        self.scans == 0
    }

    /// Row timestamps of scan `k` (UNIX us).
    pub fn row_timestamps(&self, k: usize) -> Vec<TimestampUs> {
        timing::row_timestamps(
            &self.config.sensor,
            self.config.seed,
            self.route.start_time_us,
            k,
        )
    }

    /// (first-row, mid) timestamps of scan `k`: the PNG name and the gt time.
    pub fn scan_times(&self, k: usize) -> (TimestampUs, TimestampUs) {
        let ts = self.row_timestamps(k);
        let (first, last) = (ts[0], ts[ts.len() - 1]);
        (first, mid_timestamp(first, last))
    }

    /// `T_world_scan` of scan `k`: the world pose at its mid-time.
    pub fn scan_pose(&self, k: usize) -> Pose2 {
        self.route.pose_at(self.scan_times(k).1)
    }

    /// Ground truth between scans `k - 1` and `k` (`k >= 1`): `T_{k-1,k}` with the Oxford
    /// timestamps (source = the later scan).
    pub fn relative_pose(&self, k: usize) -> RelativePose {
        let (f0, m0) = self.scan_times(k - 1);
        let (f1, m1) = self.scan_times(k);
        let pose = self.route.pose_at(m0).inverse() * self.route.pose_at(m1);
        RelativePose {
            source_timestamp: m1,
            destination_timestamp: m0,
            source_radar_timestamp: f1,
            destination_radar_timestamp: f0,
            pose,
            covariance: None,
        }
    }

    /// The whole ground truth (`len() - 1` relative poses in time order).
    pub fn ground_truth(&self) -> Vec<RelativePose> {
        (1..self.scans).map(|k| self.relative_pose(k)).collect()
    }

    /// Synthesises scan `k` (deterministic; parallel over azimuths).
    pub fn scan(&self, k: usize) -> SimScan {
        let s = &self.config.sensor;
        let ts = self.row_timestamps(k);
        let rows = s.azimuths;
        let (first, last) = (ts[0], ts[rows - 1]);
        let mid = mid_timestamp(first, last);
        let row_us = s.rotation_period_us as f64 / rows as f64;
        let pose_time = |i: isize| -> f64 {
            let t_us = if i < 0 {
                first as f64 + i as f64 * row_us
            } else if i as usize >= rows {
                last as f64 + (i as f64 - (rows - 1) as f64) * row_us
            } else {
                match s.distortion_time {
                    DistortionTime::RowTimestamp => ts[i as usize] as f64,
                    DistortionTime::UniformRotation => {
                        first as f64 + (last - first) as f64 * i as f64 / (rows - 1) as f64
                    }
                }
            };
            (t_us - self.route.start_time_us as f64) * 1e-6
        };
        let frame = sensor::ScanFrame {
            seed: self.config.seed,
            scan_index: k,
            route: &self.route,
            world: &self.world,
            traffic: &self.traffic,
            mid_time_s: (mid - self.route.start_time_us) as f64 * 1e-6,
            labels: self.config.write_labels,
        };
        let out = self.model.synthesise(&frame, &pose_time);
        let encoders: Vec<u16> = (0..rows)
            .map(|i| s.first_encoder + (i as u16) * s.encoder_step())
            .collect();
        let scan = PolarScan {
            timestamps: ts,
            encoders,
            valid_bytes: out.valid,
            power: out.power,
            bins: s.bins,
            range_resolution: s.range_resolution_m,
        };
        SimScan {
            index: k,
            scan,
            pose: self.route.pose_at(mid),
            labels: out.labels,
        }
    }

    /// Scans `0..len()` in order.
    pub fn iter(&self) -> impl Iterator<Item = SimScan> + '_ {
        (0..self.scans).map(move |k| self.scan(k))
    }

    /// Scans `range` synthesised in parallel (one scan per worker), in order.
    pub fn scans_parallel(&self, range: std::ops::Range<usize>) -> Vec<SimScan> {
        range.into_par_iter().map(|k| self.scan(k)).collect()
    }

    /// The scans with the given indices synthesised in parallel, in the given order.
    /// Indices at or beyond [`Simulator::len`] are skipped.
    pub fn scans_parallel_at(&self, indices: &[usize]) -> Vec<SimScan> {
        indices
            .par_iter()
            .filter(|&&k| k < self.scans)
            .map(|&k| self.scan(k))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ArtefactConfig, SensorConfig, TrafficConfig, WorldModel};
    use crate::route::{RouteKind, TrajectorySample};
    use crate::world::{Heights, PointReflector};

    /// Peak byte around (`row`, `bin`) of scan 1 of a standing sensor seeing one facade
    /// detail at 40 m straight to the right, its facade's outward normal `normal`.
    fn detail_peak(model: WorldModel, normal: [f32; 2]) -> u8 {
        point_peak(model, normal, None)
    }

    /// As [`detail_peak`], the detail a facade protrusion with depth-over-run `ratio`
    /// (`Some`) or a recess detail (`None`).
    fn point_peak(model: WorldModel, normal: [f32; 2], ratio: Option<f32>) -> u8 {
        let samples = (0..=100)
            .map(|k| TrajectorySample {
                t: k as f64 * 0.05,
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
                s: 0.0,
            })
            .collect();
        let route = Route::from_samples(0, samples, RouteKind::Samples).unwrap();
        let points = vec![PointReflector {
            position: [0.0, 40.0],
            rcs: 1.0,
            elevated: false,
        }];
        let mut world = World::from_parts(vec![], points, 4.0);
        if model >= WorldModel::V3 {
            world = world
                .with_heights(Heights {
                    surfaces: vec![],
                    skyline: vec![],
                    points: vec![0.0],
                })
                .with_point_facings(vec![normal]);
            if let Some(r) = ratio {
                world = world.with_point_protrusions(vec![r]);
            }
        }
        let mut config = SimConfig {
            duration_s: Some(2.0),
            sensor: SensorConfig {
                bins: 1200,
                ..SensorConfig::default()
            },
            artefacts: ArtefactConfig::clean(),
            traffic: TrafficConfig {
                vehicles_in_range: 0.0,
                ..TrafficConfig::default()
            },
            ..SimConfig::default()
        };
        config.world.world_model = model;
        let sim = Simulator::from_parts(config, route, world, Traffic::default()).unwrap();
        let scan = sim.scan(1).scan;
        // bearing +90 deg (y is to the right): row 100 of 400
        let bin = (40.0 / scan.range_resolution) as usize;
        (95..105)
            .flat_map(|i| scan.row(i)[bin - 20..bin + 20].to_vec())
            .max()
            .unwrap()
    }

    #[test]
    fn v3_facade_details_fade_at_grazing_incidence() {
        // seen along its facade at 6 deg grazing: (sin 6 / sin 12)^2 = 0.253 of the power
        // seen across it, -12 bytes at 20.3 bytes per decade (same rows, same speckle)
        let g = 6f32.to_radians();
        let across = detail_peak(WorldModel::V3, [0.0, -1.0]);
        let along = detail_peak(WorldModel::V3, [g.cos(), -g.sin()]);
        let d = across as i32 - along as i32;
        assert!((10..=14).contains(&d), "across {across}, along {along}");
        // from behind its facade: nothing
        let behind = detail_peak(WorldModel::V3, [0.0, 1.0]);
        assert!(behind < 40, "behind {behind}");
        // v2 has no facings: the same detail returns alike from any side
        assert!(detail_peak(WorldModel::V2, [0.0, 1.0]) > 80);
    }

    #[test]
    fn v3_facade_protrusions_stay_lit_at_grazing_incidence() {
        let g = 6f32.to_radians();
        let along = [g.cos(), -g.sin()];
        // a recess detail fades along its facade, a protrusion's dihedral does not: at 6 deg
        // grazing cos^2 6 = 0.99 of its full aperture (run 4 m, depth 0.2 m: hidden only
        // below sin psi = 0.05, 2.9 deg), 12 bytes above the recess detail's
        let protrusion = point_peak(WorldModel::V3, along, Some(0.05));
        let recess = point_peak(WorldModel::V3, along, None);
        let d = protrusion as i32 - recess as i32;
        assert!(
            (10..=14).contains(&d),
            "protrusion {protrusion}, recess {recess}"
        );
        // across the facade the dihedral's aperture closes (the flat front is the wall's)
        let across = point_peak(WorldModel::V3, [0.0, -1.0], Some(0.05));
        assert!(across < 40, "across {across}");
        // below its hiding angle the protrusion in front covers it: at 1.5 deg,
        // (sin 1.5 / 0.05)^2 = 0.27 of it, -11 to -12 bytes
        let h = 1.5f32.to_radians();
        let hidden = point_peak(WorldModel::V3, [h.cos(), -h.sin()], Some(0.05));
        let d = protrusion as i32 - hidden as i32;
        assert!((9..=14).contains(&d), "lit {protrusion}, hidden {hidden}");
    }
}
