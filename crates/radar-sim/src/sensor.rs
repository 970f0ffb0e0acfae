//! The radar sensor model: rays, beam pattern, returns, artefacts and the uint8 output.
//!
//! For a scan, every azimuth row (and a margin of rows before and after, at the times the
//! antenna pointed there) casts `rays_per_azimuth` rays from the sensor pose at that row's
//! time, so motion during the sweep distorts the scan as on the real sensor. Each ray
//! collects the surfaces it meets until they are opaque (vegetation, fences and glass let
//! some power through), with power from the material, the incidence angle, the range law
//! and the illuminated area (surfaces fade more slowly than points; grazing walls return
//! over their whole footprint), spread over the range footprint of the ray on the surface,
//! centred on the hit. A row's return is the
//! beam-pattern weighted sum of the rays around it (1.8 deg main lobe plus azimuth
//! sidelobes); point reflectors (poles, signs, trunks) are added with the exact pattern.
//! Strong returns add range sidelobes and multipath ghosts (the mirror path off a wall).
//! Then speckle (fully developed, correlated with the neighbouring rows), receiver noise
//! (averaged over looks, independent per row), the housing band, rare interference streaks
//! and dropped rows are applied and power is quantised to bytes.

use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

use crate::config::{ArtefactConfig, HeightConfig, SensorConfig, WorldConfig, WorldModel};
use crate::noise::{NoiseBank, Quantiser, SpeckleBank};
use crate::rng;
use crate::route::Route;
use crate::traffic::{Traffic, VehicleKind};
use crate::world::{Material, World};

/// What a scan is synthesised from.
pub(crate) struct ScanFrame<'a> {
    pub seed: u64,
    pub scan_index: usize,
    pub route: &'a Route,
    pub world: &'a World,
    pub traffic: &'a Traffic,
    /// Route time of the scan mid-time, seconds.
    pub mid_time_s: f64,
    pub labels: bool,
}

/// The synthesised rows of a scan.
pub(crate) struct ScanOutput {
    pub power: Vec<u8>,
    pub valid: Vec<u8>,
    pub labels: Option<Vec<u8>>,
}

/// One return along a ray.
#[derive(Debug, Clone, Copy)]
struct Hit {
    /// Range, metres.
    range: f32,
    /// Peak power (linear) before beam weighting.
    energy: f32,
    /// Range extent of the footprint, bins (0 = point-like).
    extent: f32,
    /// Fraction of `energy` in the volume tail behind the surface.
    tail: f32,
    moving: bool,
}

/// Precomputed constants of the sensor model.
pub(crate) struct SensorModel {
    sensor: SensorConfig,
    artefacts: ArtefactConfig,
    quant: Quantiser,
    bank: SpeckleBank,
    /// Receiver-noise multipliers (averaged looks).
    noise_bank: NoiseBank,
    /// Housing band power per bin.
    housing: Vec<f32>,
    /// Gaussian range PSF taps for 16 sub-bin phases.
    psf: Vec<Vec<f32>>,
    psf_half: usize,
    /// Integral of the PSF over bins (for footprint spreading).
    psf_area: f32,
    /// Power of a normal-incidence concrete wall at 10 m.
    p_ref: f64,
    /// Azimuth step between rows, radians.
    daz: f64,
    /// Beam FWHM, radians.
    fwhm: f64,
    /// Beam FWHM that scales the azimuth sidelobe envelope, radians (v1 / v2: `fwhm`;
    /// v3: the configured sensor beam, as its main lobe is narrowed by world.response).
    side_fwhm: f64,
    main_half_rows: usize,
    margin_rows: usize,
    side_level: f64,
    side_extent: f64,
    range_side: f32,
    ghost_gain: f64,
    /// Per-bin decay factor of the volume tail (0 = none).
    tail_decay: f32,
    /// Ground clutter power of a typical patch at 10 m relative to a concrete wall.
    ground_clutter: f64,
    /// Range sidelobe envelope `(8 / d)^1.5` for `d` = 8, 9, ... bins.
    range_side_kernel: Vec<f32>,
    /// Receiver gain of the bins inside the minimum range (`(k / k_min)^4`, then 1).
    near_gain: Vec<f32>,
    /// Largest illuminated-area factor of a grazing surface return.
    area_gain_max: f64,
    /// Skyline (world model v2) backscatter relative to street level, linear (0: none).
    skyline_gain: f64,
    /// Range from which skyline surfaces are fully in the elevation beam, metres.
    skyline_full_range: f64,
    /// World model v3: the sight line over the first row hides what is below it.
    heights: Option<HeightConfig>,
    /// Range at which the elevation beam fully meets the ground, metres (v1 / v2: 25).
    clutter_peak_range: f64,
    /// World model v3: Lambert exponent of the static surfaces' diffuse backscatter.
    diffuse_exponent: Option<f64>,
    /// World model v3: range up to which static surfaces' lit height grows, metres (10:
    /// none).
    elevation_fill_range: f64,
    /// World model v3: share of point returns in the multipath tail behind them, and the
    /// tail's per-bin decay factor (share 0: none).
    point_tail: (f32, f32),
    /// World model v3: ground clutter density of the paved street (0: none).
    road_clutter: f64,
    /// World model v3: point targets take the speckle of their bins (facade details, poles
    /// and signs are several scatterers per resolution cell, not ideal points).
    speckled_points: bool,
    /// World model v3: sine of the grazing angle below which facade details hide each other
    /// (0: they never do).
    detail_shadow_sin: f64,
    /// World model v3: range up to which a facade protrusion's lit height grows, metres.
    protrusion_fill_range: f64,
    /// Exponent of the beam-width growth of the illuminated area with range (1: the beam
    /// covers `r dtheta` of a wall, so surfaces fade as `r^(1 - range_exponent)`).
    surface_area_exponent: f64,
}

/// Range at which surface returns are calibrated (`reference_wall_byte`), metres.
const SURFACE_REFERENCE_RANGE_M: f64 = 10.0;

/// Range depth over which a skyline building returns (wall top, parapet, roof), metres.
const SKYLINE_DEPTH_M: f64 = 3.0;

/// First bin offset of the range sidelobes (inside it, the main lobe dominates).
const RANGE_SIDELOBE_START: isize = 8;

const PHASES: usize = 16;

impl SensorModel {
    pub(crate) fn new(
        sensor: &SensorConfig,
        artefacts: &ArtefactConfig,
        world: &WorldConfig,
        quant: Quantiser,
        bank: SpeckleBank,
    ) -> Self {
        // the azimuth sidelobes are the antenna's (v3 measures the point response anew,
        // world.response, which narrows the main lobe only)
        let side_fwhm = sensor.beam_width_deg.to_radians();
        let sensor = &world.effective_sensor(sensor);
        let daz = std::f64::consts::TAU / sensor.azimuths as f64;
        let fwhm = sensor.beam_width_deg.to_radians();
        let main_half_rows = ((1.6 * fwhm) / daz).ceil() as usize;
        let side_extent = artefacts.azimuth_sidelobe_extent_deg.to_radians();
        let side_level = if artefacts.azimuth_sidelobe_db > 0.0 {
            10f64.powf(-artefacts.azimuth_sidelobe_db / 10.0)
        } else {
            0.0
        };
        let margin_rows = if side_level > 0.0 {
            main_half_rows.max((side_extent / daz).ceil() as usize)
        } else {
            main_half_rows
        };
        let sigma = sensor.range_psf_fwhm_bins / (2.0 * (2.0f64 * 2.0f64.ln()).sqrt());
        let psf_half = (3.0 * sigma).ceil() as usize;
        let psf = (0..=PHASES)
            .map(|ph| {
                let frac = ph as f64 / PHASES as f64;
                (0..=2 * psf_half)
                    .map(|k| {
                        let d = k as f64 - psf_half as f64 - frac;
                        (-d * d / (2.0 * sigma * sigma)).exp() as f32
                    })
                    .collect()
            })
            .collect();
        let psf_area = (sigma * (std::f64::consts::TAU).sqrt()) as f32;
        let peak = artefacts.housing_peak_byte / 47.0;
        let housing = (0..sensor.bins)
            .map(|k| {
                let b = housing_byte(k as f64) * peak;
                if b > 1.0 {
                    quant.power_of_byte(b) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let p_ref = quant.power_of_byte(sensor.reference_wall_byte);
        let range_side = if artefacts.range_sidelobe_db > 0.0 {
            10f32.powf(-(artefacts.range_sidelobe_db as f32) / 10.0)
        } else {
            0.0
        };
        let ghost_gain = if artefacts.ghost_loss_db > 0.0 {
            10f64.powf(-artefacts.ghost_loss_db / 10.0)
        } else {
            0.0
        };
        let volume_tail_m = if world.world_model >= WorldModel::V3 {
            world.response.volume_tail_m
        } else {
            artefacts.volume_tail_m
        };
        let tail_decay = if artefacts.volume_tail_m > 0.0 && volume_tail_m > 0.0 {
            (-sensor.range_resolution_m / volume_tail_m).exp() as f32
        } else {
            0.0
        };
        let range_side_kernel = (RANGE_SIDELOBE_START..400)
            .map(|d| (RANGE_SIDELOBE_START as f32 / d as f32).powf(1.5))
            .collect();
        let k_min = sensor.min_range_m / sensor.range_resolution_m;
        let near_gain = (0..(k_min.ceil() as usize).min(sensor.bins))
            .map(|k| ((k as f64 + 0.5) / k_min).min(1.0).powi(4) as f32)
            .collect();
        SensorModel {
            heights: (world.world_model >= WorldModel::V3).then(|| world.heights.clone()),
            diffuse_exponent: (world.world_model >= WorldModel::V3)
                .then_some(world.facades.diffuse_exponent),
            point_tail: if world.world_model >= WorldModel::V3 {
                (
                    world.facades.point_tail_fraction as f32,
                    (-sensor.range_resolution_m / world.facades.point_tail_m).exp() as f32,
                )
            } else {
                (0.0, 0.0)
            },
            elevation_fill_range: if world.world_model >= WorldModel::V3 {
                world.facades.elevation_fill_range_m
            } else {
                SURFACE_REFERENCE_RANGE_M
            },
            protrusion_fill_range: world.facades.protrusion_fill_range_m,
            speckled_points: world.world_model >= WorldModel::V3 && world.response.point_speckle,
            road_clutter: if world.world_model >= WorldModel::V3 {
                world.heights.road_clutter
            } else {
                0.0
            },
            detail_shadow_sin: if world.world_model >= WorldModel::V3 {
                world.facades.detail_shadow_grazing_deg.to_radians().sin()
            } else {
                0.0
            },
            skyline_gain: world.skyline_gain,
            skyline_full_range: world.skyline_full_range_m,
            clutter_peak_range: if world.world_model >= WorldModel::V3 {
                world.heights.clutter_peak_range_m
            } else {
                25.0
            },
            ground_clutter: if world.world_model >= WorldModel::V3 {
                world.ground_clutter * world.heights.clutter_gain
            } else {
                world.ground_clutter
            },
            near_gain,
            area_gain_max: 16.0,
            surface_area_exponent: 1.0,
            tail_decay,
            range_side_kernel,
            sensor: sensor.clone(),
            artefacts: artefacts.clone(),
            quant,
            noise_bank: bank.noise_bank(artefacts.noise_looks),
            bank,
            housing,
            psf,
            psf_half,
            psf_area,
            p_ref,
            daz,
            fwhm,
            side_fwhm,
            main_half_rows,
            margin_rows,
            side_level,
            side_extent,
            range_side,
            ghost_gain,
        }
    }

    /// Backscatter gain of a static surface of material `m` at incidence cosine `cos`: the
    /// world model's law ([`Material::incidence_gain`], v3
    /// [`Material::incidence_gain_lambert`]).
    fn incidence_gain(&self, m: Material, cos: f64) -> f64 {
        match self.diffuse_exponent {
            Some(n) => m.incidence_gain_lambert(cos, n),
            None => m.incidence_gain(cos),
        }
    }

    /// Growth of a static surface's lit height with range beyond the calibration range
    /// (v3 [`crate::config::FacadeConfig::elevation_fill_range_m`]; 1 without).
    fn elevation_fill(&self, r: f64) -> f64 {
        r.clamp(
            SURFACE_REFERENCE_RANGE_M,
            self.elevation_fill_range.max(SURFACE_REFERENCE_RANGE_M),
        ) / SURFACE_REFERENCE_RANGE_M
    }

    /// World model v3: growth of a facade protrusion's return with range, as the elevation
    /// beam lights more of its height (a vertical line target; 1 at the 10 m calibration
    /// range, growing as `r` up to [`crate::FacadeConfig::protrusion_fill_range_m`]).
    fn protrusion_fill(&self, r: f64) -> f64 {
        r.clamp(
            SURFACE_REFERENCE_RANGE_M,
            self.protrusion_fill_range.max(SURFACE_REFERENCE_RANGE_M),
        ) / SURFACE_REFERENCE_RANGE_M
    }

    /// World model v3: elevation-pattern gain of a target whose top is `drop` metres below
    /// the sensor at range `r`: the level beam's lower half is Gaussian with its -3 dB edge
    /// [`HeightConfig::beam_edge_deg`] below the horizon, so low objects close by are seen
    /// only with the beam's skirt (1 for `drop <= 0`).
    fn below_beam_gain(&self, r: f64, drop: f64) -> f64 {
        match &self.heights {
            Some(hc) if drop > 0.0 && hc.beam_edge_deg > 0.0 => {
                let x = (drop / r.max(0.1)).atan() / hc.beam_edge_deg.to_radians();
                (-std::f64::consts::LN_2 * x * x).exp()
            }
            _ => 1.0,
        }
    }

    /// Azimuth (sensor frame, radians) of row `i` (any integer: margins extend the pattern).
    fn azimuth(&self, i: isize) -> f64 {
        let s = &self.sensor;
        (s.first_encoder as f64 + i as f64 * s.encoder_step() as f64) / s.encoder_size as f64
            * std::f64::consts::TAU
    }

    /// Two-way beam power pattern at angle `d` (radians) off boresight: Gaussian main
    /// lobe plus a sidelobe envelope falling as `(side_fwhm / d)^3`, `max` of the two; 1
    /// at boresight.
    fn pattern(&self, d: f64) -> f64 {
        let x = d / self.fwhm;
        let main = (-4.0 * std::f64::consts::LN_2 * x * x).exp();
        if self.side_level > 0.0 && d.abs() <= self.side_extent && d.abs() >= self.fwhm {
            let xs = d / self.side_fwhm;
            main.max(self.side_level / (xs * xs * xs))
        } else {
            main
        }
    }

    /// Power of a return at `range` metres with relative reflectivity `gain`.
    fn range_power(&self, range: f64, gain: f64) -> f64 {
        self.p_ref * gain * (10.0 / range.max(0.5)).powf(self.sensor.range_exponent)
    }

    pub(crate) fn synthesise(
        &self,
        f: &ScanFrame<'_>,
        pose_time: &(dyn Fn(isize) -> f64 + Sync),
    ) -> ScanOutput {
        let s = &self.sensor;
        let rows = s.azimuths;
        let m = self.margin_rows as isize;
        let k_rays = s.rays_per_azimuth;
        let n_virtual = rows + 2 * self.margin_rows;
        // sensor poses of the (virtual) rows
        let poses: Vec<([f64; 3], f64)> = (0..n_virtual)
            .map(|j| {
                let t = pose_time(j as isize - m);
                (f.route.state_at(t), t)
            })
            .collect();
        let max_range = s.max_range_m();
        let mid = f.route.state_at(f.mid_time_s);
        let vehicles = f
            .traffic
            .near(f.route, f.mid_time_s, [mid[0], mid[1]], max_range + 20.0);
        let rays: Vec<(Vec<Hit>, f32)> = (0..n_virtual * k_rays)
            .into_par_iter()
            .map(|r| {
                let (j, q) = (r / k_rays, r % k_rays);
                let (p, t) = poses[j];
                let angle = self.azimuth(j as isize - m) + self.ray_offset(q);
                self.cast_ray(f, &vehicles, [p[0], p[1]], p[2] + angle, t)
            })
            .collect();
        let points = self.point_returns(f, &poses, &vehicles);
        let row_out: Vec<(Vec<u8>, Option<Vec<u8>>, bool)> = (0..rows)
            .into_par_iter()
            .map(|i| self.row(f, i, &rays, &points[i], &poses))
            .collect();
        let bins = s.bins;
        let mut power = Vec::with_capacity(rows * bins);
        let mut valid = Vec::with_capacity(rows);
        let mut labels = f.labels.then(|| Vec::with_capacity(rows * bins));
        let mut dropped = Vec::new();
        for (i, (p, l, drop)) in row_out.into_iter().enumerate() {
            power.extend_from_slice(&p);
            valid.push(if drop { 0 } else { 255 });
            if drop {
                dropped.push(i);
            }
            if let (Some(all), Some(l)) = (labels.as_mut(), l) {
                all.extend_from_slice(&l);
            }
        }
        // dropped rows: interpolated from the neighbours, as the driver does
        for &i in &dropped {
            let (a, b) = ((i + rows - 1) % rows, (i + 1) % rows);
            for k in 0..bins {
                let v = (power[a * bins + k] as u16 + power[b * bins + k] as u16).div_ceil(2);
                power[i * bins + k] = v as u8;
            }
        }
        ScanOutput {
            power,
            valid,
            labels,
        }
    }

    /// Offset of ray `q` from its row's azimuth, radians (rays tile the azimuth step).
    fn ray_offset(&self, q: usize) -> f64 {
        let k = self.sensor.rays_per_azimuth as f64;
        ((q as f64 + 0.5) / k - 0.5) * self.daz
    }

    fn cast_ray(
        &self,
        f: &ScanFrame<'_>,
        vehicles: &[usize],
        o: [f64; 2],
        heading: f64,
        t: f64,
    ) -> (Vec<Hit>, f32) {
        let s = &self.sensor;
        let d = [heading.cos(), heading.sin()];
        let max_range = s.max_range_m();
        // nearest vehicle along the ray: (t, |cos|, remaining side length, transmission,
        // kind)
        let mut vehicle: Option<(f64, f64, f64, f64, VehicleKind)> = None;
        for &vi in vehicles {
            let v = &f.traffic.vehicles[vi];
            if let Some(c) = v.outline_at(f.route, t) {
                for e in 0..4 {
                    if let Some((tt, cos, rem)) = ray_segment(o, d, c[e], c[(e + 1) % 4]) {
                        if tt >= s.min_range_m && vehicle.is_none_or(|(vt, ..)| tt < vt) {
                            vehicle = Some((tt, cos, rem, v.kind.transmission(), v.kind));
                        }
                    }
                }
            }
        }
        let mut hits = Vec::new();
        let mut ghost_done = self.ghost_gain <= 0.0;
        let t_vehicle = vehicle.map_or(max_range, |(vt, ..)| vt.min(max_range));
        let mut end = max_range;
        let mut tr = self.static_hits(
            f,
            o,
            d,
            s.min_range_m,
            t_vehicle,
            1.0,
            &mut ghost_done,
            &mut hits,
            &mut end,
        );
        if let Some((vt, cos, rem, through, kind)) = vehicle {
            if tr > 1e-4 && vt < max_range {
                let m = Material::Metal;
                let (extent, area) = self.footprint(vt, cos, rem);
                // v3: a car (not a van or bus) is below the beam nearby, as parked ones
                let low = match (&self.heights, kind) {
                    (Some(hc), VehicleKind::Car) => {
                        self.below_beam_gain(vt, hc.sensor_height_m - hc.low_height_m)
                    }
                    _ => 1.0,
                };
                let e = tr
                    * low
                    * area
                    * self.range_power(vt, m.props().reflectivity * m.incidence_gain(cos));
                hits.push(Hit {
                    range: vt as f32,
                    energy: e as f32,
                    extent,
                    tail: m.props().volume as f32,
                    moving: true,
                });
                tr *= through * through;
                if tr < 0.1 {
                    end = end.min(vt);
                }
                if tr > 1e-4 {
                    self.static_hits(
                        f,
                        o,
                        d,
                        vt,
                        max_range,
                        tr,
                        &mut ghost_done,
                        &mut hits,
                        &mut end,
                    );
                }
            }
        }
        if let Some(depth) = self.ground_optical_depth(f, o, d, end) {
            // v3: what stands on the ground fades with the open ground the sight line
            // crosses (roads are clear); the skyline is above it
            for h in &mut hits {
                h.energy *= ground_transmission(&depth, h.range as f64) as f32;
            }
        }
        self.skyline_hits(f, o, d, &mut hits);
        (hits, end as f32)
    }

    /// World model v3: cumulative one-way optical depth of the sight line at sensor height
    /// over the ground clutter map along the ray from `o` (direction `d`), per metre of
    /// range up to `t_max` ([`HeightConfig::ground_obstruction_per_m`] times the map's
    /// density); `None` without it.
    fn ground_optical_depth(
        &self,
        f: &ScanFrame<'_>,
        o: [f64; 2],
        d: [f64; 2],
        t_max: f64,
    ) -> Option<Vec<f32>> {
        let k = self.heights.as_ref()?.ground_obstruction_per_m as f32;
        let map = f.world.clutter()?;
        if k <= 0.0 {
            return None;
        }
        let n = t_max.max(1.0).ceil() as usize + 1;
        let mut depth = Vec::with_capacity(n);
        let mut acc = 0f32;
        depth.push(0.0);
        for i in 1..n {
            let r = i as f64 - 0.5;
            acc += k * map.at([o[0] + r * d[0], o[1] + r * d[1]]);
            depth.push(acc);
        }
        Some(depth)
    }

    /// Returns of the skyline layer (upper storeys seen over the first row), from a third
    /// of the full-beam range on, their power scaled by the skyline gain and, inside the
    /// full-beam range, by `(r / full)^2`. v2: the first skyline surface along the ray.
    /// v3 (heights): every skyline surface that rises above the sight line over the ground
    /// structure and the nearer skyline in front of it, by the part of its clearance it
    /// shows ([`HeightConfig::clearance_m`]).
    fn skyline_hits(&self, f: &ScanFrame<'_>, o: [f64; 2], d: [f64; 2], hits: &mut Vec<Hit>) {
        if self.skyline_gain <= 0.0 || f.world.skyline().is_empty() {
            return;
        }
        let s = &self.sensor;
        let start = s.min_range_m.max(self.skyline_full_range / 3.0);
        let heights = self.heights.as_ref().zip(f.world.heights());
        let mut line = Vec::new();
        if let Some((hc, _)) = heights {
            let top = hc.skyline_height_m[1] - hc.sensor_height_m;
            // the ground structure only: stop where nothing taller could rise above it
            f.world.sight_line(
                o,
                d,
                s.min_range_m,
                s.max_range_m(),
                hc.sensor_height_m,
                top,
                &mut line,
            );
        }
        let mut next = 0usize;
        let mut horizon = f64::NEG_INFINITY;
        f.world
            .cast_skyline(o, d, start, s.max_range_m(), |h, surf| {
                let props = surf.material.props();
                let mut shown = 1.0;
                if let Some((hc, wh)) = heights {
                    while next < line.len() && line[next].0 < h.t - 0.5 {
                        horizon = horizon.max(line[next].1);
                        next += 1;
                    }
                    let rise = wh.skyline[h.surface as usize] as f64 - hc.sensor_height_m;
                    let clear = rise - horizon * h.t;
                    // a hidden building still hides what is behind it
                    let opaque = props.transmission <= 0.5;
                    if opaque {
                        horizon = horizon.max(rise / h.t);
                    }
                    if clear <= 0.0 {
                        return horizon * h.t < hc.skyline_height_m[1] - hc.sensor_height_m;
                    }
                    shown = (clear / hc.clearance_m).min(1.0);
                }
                let (extent, area) = self.footprint(h.t, h.cos_incidence, h.remaining_m);
                let lift = (h.t / self.skyline_full_range).min(1.0).powi(2);
                let peak = shown
                    * self.skyline_gain
                    * lift
                    * area
                    * self.elevation_fill(h.t)
                    * self.range_power(
                        h.t,
                        props.reflectivity * self.incidence_gain(surf.material, h.cos_incidence),
                    );
                // seen from above the first row, a building returns from its wall top,
                // parapet and roof over SKYLINE_DEPTH_M of range, each bin at about the
                // peak power of the wall alone
                let depth = (SKYLINE_DEPTH_M / s.range_resolution_m) as f32;
                let extent = extent.max(depth);
                let e = peak as f32 * extent / self.psf_area;
                hits.push(Hit {
                    range: h.t as f32 + 0.5 * (extent - depth) * s.range_resolution_m as f32,
                    energy: e,
                    extent,
                    tail: props.volume as f32,
                    moving: false,
                });
                if let Some((hc, _)) = heights {
                    // v3: on, while something taller could still show over the sight line
                    horizon * h.t < hc.skyline_height_m[1] - hc.sensor_height_m
                } else {
                    props.transmission > 0.5
                }
            });
    }

    /// Range extent (bins) of a ray's footprint on a surface, and its illuminated-area
    /// factor. The footprint is the surface length the ray covers (`r dtheta / cos`, at
    /// most what is left of the surface) projected on the ray; the return from a rough
    /// surface grows with the illuminated area, so its energy is scaled by that length
    /// relative to the normal-incidence footprint `r dtheta` (1 at normal incidence; up to
    /// `1 / cos` along a long wall at grazing incidence, as the corridor of a street).
    fn footprint(&self, r: f64, cos: f64, remaining: f64) -> (f32, f64) {
        let dtheta = self.daz / self.sensor.rays_per_azimuth as f64;
        let c = cos.clamp(0.02, 1.0);
        let normal = r * dtheta;
        let along = (normal / c).min(remaining);
        let extent =
            ((along * (1.0 - c * c).sqrt()) / self.sensor.range_resolution_m).min(600.0) as f32;
        let grazing = (along / normal.max(1e-9)).clamp(1.0, self.area_gain_max);
        (
            extent,
            grazing * (r / SURFACE_REFERENCE_RANGE_M).powf(self.surface_area_exponent),
        )
    }

    /// Static returns along the ray for `t` in `[t0, t1]`, starting with two-way
    /// transmission `tr`; appends to `hits`, lowers `end` to where the ray is blocked
    /// (transmission below 0.1) and returns the transmission left.
    #[allow(clippy::too_many_arguments)]
    fn static_hits(
        &self,
        f: &ScanFrame<'_>,
        o: [f64; 2],
        d: [f64; 2],
        t0: f64,
        t1: f64,
        mut tr: f64,
        ghost_done: &mut bool,
        hits: &mut Vec<Hit>,
        end: &mut f64,
    ) -> f64 {
        let s = &self.sensor;
        let max_range = s.max_range_m();
        let noise = self.artefacts.noise_power;
        f.world.cast(o, d, t0, t1, |h, surf| {
            let props = surf.material.props();
            let (extent, area) = self.footprint(h.t, h.cos_incidence, h.remaining_m);
            let low = match (&self.heights, surf.material) {
                // v3: a parked car's body lies below the roof-mounted sensor's beam nearby
                (Some(hc), Material::Car) => {
                    self.below_beam_gain(h.t, hc.sensor_height_m - hc.low_height_m)
                }
                _ => 1.0,
            };
            let e = tr
                * low
                * area
                * self.elevation_fill(h.t)
                * self.range_power(
                    h.t,
                    props.reflectivity * self.incidence_gain(surf.material, h.cos_incidence),
                );
            hits.push(Hit {
                range: h.t as f32,
                energy: e as f32,
                extent,
                tail: props.volume as f32,
                moving: false,
            });
            if !*ghost_done && props.specular >= 0.3 && e * self.ghost_gain > 20.0 * noise {
                *ghost_done = true;
                // multipath: off the surface (mirror direction) to another one and back
                let dn = d[0] * h.normal[0] + d[1] * h.normal[1];
                let md = [d[0] - 2.0 * dn * h.normal[0], d[1] - 2.0 * dn * h.normal[1]];
                let hp = [o[0] + h.t * d[0], o[1] + h.t * d[1]];
                let mut first: Option<(f64, f64, Material)> = None;
                f.world.cast(hp, md, 0.05, max_range - h.t, |h2, s2| {
                    if h2.surface != h.surface {
                        first = Some((h2.t, h2.cos_incidence, s2.material));
                        false
                    } else {
                        true
                    }
                });
                if let Some((d2, c2, m2)) = first {
                    let r = h.t + d2;
                    let eg = e
                        * self.ghost_gain
                        * m2.props().reflectivity
                        * self.incidence_gain(m2, c2)
                        * (h.t / r).powf(s.range_exponent);
                    if r < max_range && eg > 0.3 * noise {
                        hits.push(Hit {
                            range: r as f32,
                            energy: eg as f32,
                            extent: 1.0,
                            tail: 0.0,
                            moving: false,
                        });
                    }
                }
            }
            tr *= props.transmission * props.transmission;
            if tr < 0.1 && h.t < *end {
                *end = h.t;
            }
            tr > 1e-4
        });
        tr
    }

    /// Point-reflector returns per row: (range m, power after beam pattern).
    fn point_returns(
        &self,
        f: &ScanFrame<'_>,
        poses: &[([f64; 3], f64)],
        vehicles: &[usize],
    ) -> Vec<Vec<(f32, f32)>> {
        let s = &self.sensor;
        let rows = s.azimuths;
        let m = self.margin_rows as isize;
        let max_range = s.max_range_m();
        let mid = f.route.state_at(f.mid_time_s);
        let noise = self.artefacts.noise_power;
        let main_rows = ((1.6 * self.fwhm) / self.daz).ceil() as isize + 2;
        let side_rows = (self.side_extent.max(1.6 * self.fwhm) / self.daz).ceil() as isize + 2;
        let contributions: Vec<(usize, f32, f32)> = f
            .world
            .points()
            .par_iter()
            .enumerate()
            .flat_map_iter(|(pi, pt)| {
                let mut out = Vec::new();
                let dx = pt.position[0] - mid[0];
                let dy = pt.position[1] - mid[1];
                let dist = dx.hypot(dy);
                if dist > max_range + 5.0 || dist < s.min_range_m {
                    return out;
                }
                let peak = self.range_power(dist, pt.rcs);
                if peak < 0.2 * noise {
                    return out;
                }
                let dir = [dx / dist, dy / dist];
                let o = [mid[0], mid[1]];
                let tr = if pt.elevated {
                    let lift = (dist / self.skyline_full_range).min(1.0).powi(2);
                    match (&self.heights, f.world.heights()) {
                        (Some(hc), Some(wh)) => {
                            // v3: seen only above the sight line over the ground structure
                            let rise = wh.points[pi] as f64 - hc.sensor_height_m;
                            let horizon = f.world.horizon_slope(
                                o,
                                dir,
                                s.min_range_m,
                                dist - 0.3,
                                hc.sensor_height_m,
                            );
                            let clear = rise - horizon * dist;
                            lift * (clear / hc.clearance_m).clamp(0.0, 1.0)
                        }
                        _ => lift,
                    }
                } else {
                    let through = f.world.transmission(o, dir, s.min_range_m, dist - 0.3);
                    let through = match self.ground_optical_depth(f, o, dir, dist) {
                        Some(depth) if through > 0.0 => through * ground_transmission(&depth, dist),
                        _ => through,
                    };
                    // v3: low targets (a parked car's details) below the beam nearby
                    match (&self.heights, f.world.heights()) {
                        (Some(hc), Some(wh)) if wh.points[pi] > 0.0 => {
                            let drop = hc.sensor_height_m - wh.points[pi] as f64;
                            through * self.below_beam_gain(dist, drop)
                        }
                        _ => through,
                    }
                };
                let blocked = !pt.elevated
                    && vehicles.iter().any(|&vi| {
                        f.traffic.vehicles[vi]
                            .outline_at(f.route, f.mid_time_s)
                            .is_some_and(|c| {
                                (0..4).any(|e| {
                                    ray_segment(o, dir, c[e], c[(e + 1) % 4])
                                        .is_some_and(|(t, _, _)| t < dist)
                                })
                            })
                    });
                let protrusion = f.world.point_protrusion(pi);
                let tr = match (self.detail_shadow_sin > 0.0, f.world.point_facing(pi)) {
                    (_, Some(n)) if protrusion.is_some() => {
                        // v3: a protrusion's dihedral with its facade, seen at grazing angle
                        // psi, shows min(w sin psi, p cos psi) of its p-deep aperture past
                        // the protrusion in front (w ahead), and returns as its square
                        let facing = -(dir[0] * n[0] + dir[1] * n[1]);
                        let ratio = protrusion.unwrap_or(1.0);
                        let lit =
                            (facing.max(0.0) / ratio).min((1.0 - facing * facing).max(0.0).sqrt());
                        tr * lit * lit * self.protrusion_fill(dist)
                    }
                    (true, Some(n)) => {
                        // v3: a facade detail seen at grazing angle psi along its facade
                        // shows sin(psi) / sin(psi_0) of its aperture past the facade and
                        // the details in front; a corner reflector's cross-section goes
                        // as the square of its aperture
                        let facing = -(dir[0] * n[0] + dir[1] * n[1]);
                        let seen = (facing.max(0.0) / self.detail_shadow_sin).min(1.0);
                        tr * seen * seen
                    }
                    _ => tr,
                };
                if tr <= 0.0 || blocked {
                    return out;
                }
                // sidelobe rows only for points strong enough to show them
                let half = if tr * peak * self.side_level > 0.2 * noise {
                    side_rows
                } else {
                    main_rows
                };
                let bearing = dy.atan2(dx) - mid[2];
                let centre = ((bearing - self.azimuth(0)) / self.daz).round() as isize;
                for di in -half..=half {
                    let i = (centre + di).rem_euclid(rows as isize) as usize;
                    let (p, _) = poses[i + m as usize];
                    let (ex, ey) = (pt.position[0] - p[0], pt.position[1] - p[1]);
                    let r = ex.hypot(ey);
                    if r > max_range || r < s.min_range_m {
                        continue;
                    }
                    let b = ey.atan2(ex) - p[2];
                    let mut delta = b - self.azimuth(i as isize);
                    delta -= std::f64::consts::TAU * (delta / std::f64::consts::TAU).round();
                    let g = self.pattern(delta);
                    let e = tr * self.range_power(r, pt.rcs) * g;
                    if e > 0.2 * noise {
                        out.push((i, r as f32, e as f32));
                    }
                }
                out
            })
            .collect();
        let mut out = vec![Vec::new(); rows];
        for (i, r, e) in contributions {
            out[i].push((r, e));
        }
        out
    }

    fn row(
        &self,
        f: &ScanFrame<'_>,
        i: usize,
        rays: &[(Vec<Hit>, f32)],
        points: &[(f32, f32)],
        poses: &[([f64; 3], f64)],
    ) -> (Vec<u8>, Option<Vec<u8>>, bool) {
        let s = &self.sensor;
        let a = &self.artefacts;
        let bins = s.bins;
        let res = s.range_resolution_m as f32;
        let k_rays = s.rays_per_azimuth;
        let m = self.margin_rows;
        let mut ext = vec![0f32; bins];
        let mut pt = vec![0f32; bins];
        let mut boxes = vec![0f32; bins + 1];
        let mut mv = f.labels.then(|| vec![0f32; bins]);
        let mut mv_boxes = f.labels.then(|| vec![0f32; bins + 1]);
        // strong returns for the range sidelobes: (bin, power, moving)
        let mut strong: Vec<(f32, f32, bool)> = Vec::new();
        let mut tail = vec![0f32; if self.tail_decay > 0.0 { bins } else { 0 }];
        // the part of the volume tails behind moving vehicles (labels)
        let mut mv_tail = (f.labels && !tail.is_empty()).then(|| vec![0f32; bins]);
        let az = self.azimuth(i as isize);
        let norm = (self.daz / k_rays as f64) / (self.fwhm * 1.0645);
        let noise = a.noise_power as f32;
        let strong_level = self.quant.power_of_byte(92.0) as f32;
        let j_centre = i + m;
        for j in (j_centre - m)..=(j_centre + m) {
            let main = j.abs_diff(j_centre) <= self.main_half_rows;
            for q in 0..k_rays {
                let delta = self.azimuth(j as isize - m as isize) + self.ray_offset(q) - az;
                let w = (self.pattern(delta) * norm) as f32;
                if w <= 0.0 {
                    continue;
                }
                for h in &rays[j * k_rays + q].0 {
                    let e = h.energy * w;
                    if !main && e < 0.3 * noise {
                        continue;
                    }
                    let pos = h.range / res - 0.5;
                    if h.tail > 0.0 && !tail.is_empty() {
                        let k = pos.round().max(0.0) as usize;
                        if k < bins {
                            // tail integral = tail fraction of the return's integral
                            let v = e * h.tail * self.psf_area * (1.0 - self.tail_decay);
                            tail[k] += v;
                            if let (true, Some(mt)) = (h.moving, mv_tail.as_mut()) {
                                mt[k] += v;
                            }
                        }
                    }
                    if h.extent > 3.0 {
                        // the ray stands for the middle of its azimuth slice: its footprint
                        // on the surface is centred on the hit
                        let height = e * self.psf_area / h.extent;
                        let start = pos - 0.5 * h.extent;
                        deposit_box(&mut boxes, start, h.extent, height);
                        if let (true, Some(mb)) = (h.moving, mv_boxes.as_mut()) {
                            deposit_box(mb, start, h.extent, height);
                        }
                    } else {
                        self.deposit(&mut ext, pos, e);
                        if let (true, Some(mvb)) = (h.moving, mv.as_mut()) {
                            self.deposit(mvb, pos, e);
                        }
                    }
                    if e > strong_level {
                        strong.push((pos, e, h.moving));
                    }
                }
            }
        }
        let (pt_share, pt_decay) = self.point_tail;
        let mut pt_tail = vec![0f32; if pt_share > 0.0 { bins } else { 0 }];
        for &(r, e) in points {
            let pos = r / res - 0.5;
            if pt_share > 0.0 {
                // the tail starts behind the target's range response
                let k = (pos + self.psf_half as f32).round().max(0.0) as usize;
                if k < bins {
                    pt_tail[k] += e * pt_share * self.psf_area * (1.0 - pt_decay);
                }
            }
            self.deposit(&mut pt, pos, e);
            if e > strong_level {
                strong.push((pos, e, false));
            }
        }
        if !pt_tail.is_empty() {
            let floor = 1e-4 * a.noise_power.max(1e-3) as f32;
            add_decaying(&mut ext, &pt_tail, pt_decay, floor);
        }
        integrate_boxes(&boxes, &mut ext);
        if let (Some(map), true) = (f.world.clutter(), self.ground_clutter > 0.0) {
            // ground clutter along the boresight up to the first opaque surface
            let (p, _) = poses[j_centre];
            let heading = p[2] + az;
            let dir = [heading.cos(), heading.sin()];
            let end = rays[j_centre * k_rays + k_rays / 2].1 as f64;
            let step = 0.5;
            let scale = self.ground_clutter * self.p_ref;
            // v3: the ground behind what obstructs the low sight line is in its shadow too
            // (two-way transmission over the clutter crossed, as for what stands on it)
            let shadow = self
                .heights
                .as_ref()
                .map_or(0.0, |h| h.ground_obstruction_per_m);
            let mut depth = 0.0f64;
            let mut r = s.min_range_m;
            while r < end {
                let rm = r + 0.5 * step;
                let c = map.at([p[0] + rm * dir[0], p[1] + rm * dir[1]]) as f64;
                // v3: the paved street (clear of the map's clutter) still returns a little
                // (asphalt, kerbs, drains, markings), without obstructing the sight line
                let (c, paved) = if c > 0.0 {
                    (c, false)
                } else {
                    (self.road_clutter, true)
                };
                if c > 0.0 {
                    let mut pw = scale * c * ground_range_gain(rm, self.clutter_peak_range);
                    if shadow > 0.0 && !paved {
                        // the patch's own half step, then what lies in front of it
                        pw *= (-2.0 * (depth + 0.5 * step * shadow * c)).exp();
                        depth += step * shadow * c;
                    }
                    let pw = pw as f32;
                    let k0 = ((r / s.range_resolution_m) as usize).min(bins);
                    let k1 = (((r + step).min(end) / s.range_resolution_m) as usize).min(bins);
                    for v in &mut ext[k0..k1] {
                        *v += pw;
                    }
                }
                r += step;
            }
        }
        if !tail.is_empty() {
            // one-pole decay along range: exp(-d / depth) behind each surface
            let floor = 1e-4 * a.noise_power.max(1e-3) as f32;
            add_decaying(&mut ext, &tail, self.tail_decay, floor);
            if let (Some(mt), Some(mvb)) = (mv_tail.as_ref(), mv.as_mut()) {
                add_decaying(mvb, mt, self.tail_decay, floor);
            }
        }
        if let (Some(mb), Some(mvb)) = (mv_boxes.as_ref(), mv.as_mut()) {
            integrate_boxes(mb, mvb);
        }
        // range sidelobes of the strongest returns
        if self.range_side > 0.0 && !strong.is_empty() {
            strong.sort_by(|x, y| y.1.total_cmp(&x.1));
            strong.truncate(6);
            for &(pos, e, moving) in &strong {
                let level = e * self.range_side;
                let c = pos.round() as isize;
                for (d, &w) in self.range_side_kernel.iter().enumerate() {
                    let v = level * w;
                    if v < 0.05 * noise {
                        break;
                    }
                    let d = d as isize + RANGE_SIDELOBE_START;
                    for k in [c - d, c + d] {
                        if k >= 0 && (k as usize) < bins {
                            ext[k as usize] += v;
                            if let (true, Some(mvb)) = (moving, mv.as_mut()) {
                                mvb[k as usize] += v;
                            }
                        }
                    }
                }
            }
        }
        // the receiver's high-pass range gain suppresses everything inside the minimum
        // range (sidelobes and PSF tails of the nearest returns included)
        for (v, &g) in ext.iter_mut().zip(&self.near_gain) {
            *v *= g;
        }
        if let Some(mvb) = mv.as_mut() {
            for (v, &g) in mvb.iter_mut().zip(&self.near_gain) {
                *v *= g;
            }
        }
        // per-row randomness
        let mut rng = rng::stream(
            f.seed,
            rng::tag::ROW,
            (f.scan_index * s.azimuths + i) as u64,
        );
        let g: f64 = rng.sample(StandardNormal);
        let sig = a.noise_row_sigma;
        let n_row = (a.noise_power * (sig * g - 0.5 * sig * sig).exp()) as f32;
        // speckle correlated with the neighbouring rows (they share part of the beam)
        let row_key = |j: isize| -> u64 {
            rng::mix(f.seed ^ rng::mix((f.scan_index as u64) << 20 ^ (j + 8) as u64))
        };
        let ii = i as isize;
        let (wn, wc) = (0.4082f32, 0.8165f32); // (1, 2, 1) / sqrt(6)
        let mut speckle = vec![0f32; bins];
        self.bank.speckle_into(
            &[
                (row_key(ii - 1), wn),
                (row_key(ii), wc),
                (row_key(ii + 1), wn),
            ],
            &mut speckle,
        );
        // receiver noise: independent per row, averaged over looks
        let mut noise_mult = vec![0f32; bins];
        self.noise_bank
            .fill(rng::mix(row_key(ii) ^ 0x9e37_79b9), &mut noise_mult);
        let saturated = rng.gen::<f64>() < a.saturated_row_probability;
        let dropped = rng.gen::<f64>() < a.dropped_row_probability;
        let (b0, b1) = (rng.gen_range(70.0..92.0f64), rng.gen_range(25.0..45.0f64));
        let mut out = vec![0u8; bins];
        for (k, &x) in speckle.iter().enumerate() {
            // v3: point targets fluctuate as the rest of the scene (several scatterers per
            // resolution cell); v1 / v2: steady
            let (e, steady) = if self.speckled_points {
                (ext[k] + pt[k], 0.0)
            } else {
                (ext[k], pt[k])
            };
            let mut p = e * x + n_row * noise_mult[k] + steady + self.housing[k] * (0.6 + 0.4 * x);
            if saturated {
                let b = b0 + (b1 - b0) * k as f64 / bins as f64;
                p += self.quant.power_of_byte(b) as f32 * x;
            }
            out[k] = self.quant.byte(p);
        }
        let labels = mv.map(|mvb| {
            (0..bins)
                .map(|k| {
                    let sig = ext[k] + pt[k];
                    if sig < n_row {
                        0
                    } else if mvb[k] > 0.5 * sig {
                        2
                    } else {
                        1
                    }
                })
                .collect()
        });
        (out, labels, dropped)
    }

    /// Adds a Gaussian range response of peak `e` centred at fractional bin `pos`.
    fn deposit(&self, buf: &mut [f32], pos: f32, e: f32) {
        let k0 = pos.floor();
        let frac = pos - k0;
        let phase = ((frac * PHASES as f32).round() as usize).min(PHASES);
        let taps = &self.psf[phase];
        let start = k0 as isize - self.psf_half as isize;
        for (t, &w) in taps.iter().enumerate() {
            let k = start + t as isize;
            if k >= 0 && (k as usize) < buf.len() {
                buf[k as usize] += e * w;
            }
        }
    }
}

/// Two-way transmission at range `t` metres through the cumulative one-way optical depth
/// `depth` (per metre, from [`SensorModel::ground_optical_depth`]).
fn ground_transmission(depth: &[f32], t: f64) -> f64 {
    let i = (t.max(0.0) as usize).min(depth.len() - 1);
    (-2.0 * depth[i] as f64).exp()
}

/// Range dependence of ground clutter: the narrow, horizontal elevation beam of the
/// roof-mounted sensor only grazes the ground from about 0.4 `peak` and fully from `peak`
/// metres (v1 / v2: 25; rising as `r^3`), beyond which the return falls as `r^-1.5`; 1 at
/// `peak`.
fn ground_range_gain(r: f64, peak: f64) -> f64 {
    let x = r / peak;
    if x < 1.0 {
        x * x * x
    } else {
        x.powf(-1.5)
    }
}

/// Adds the one-pole decay of `impulses` along range (factor `decay` per bin) to `out`;
/// values below `floor` are flushed to zero (a decaying f32 would otherwise become
/// subnormal, which made this loop and everything downstream many times slower).
fn add_decaying(out: &mut [f32], impulses: &[f32], decay: f32, floor: f32) {
    let mut acc = 0f32;
    for (o, &v) in out.iter_mut().zip(impulses) {
        if acc == 0.0 && v == 0.0 {
            continue;
        }
        acc = acc * decay + v;
        if acc < floor {
            acc = 0.0;
        }
        *o += acc;
    }
}

/// Adds a box of `height` over `[pos, pos + len]` bins to a difference array.
fn deposit_box(diff: &mut [f32], pos: f32, len: f32, height: f32) {
    let n = diff.len() - 1;
    let a = pos.round().max(0.0) as usize;
    let b = ((pos + len).round().max(0.0) as usize).min(n);
    if a < b {
        diff[a] += height;
        diff[b] -= height;
    }
}

fn integrate_boxes(diff: &[f32], out: &mut [f32]) {
    let mut acc = 0f32;
    for (k, o) in out.iter_mut().enumerate() {
        acc += diff[k];
        *o += acc.max(0.0);
    }
}

/// Ray (unit `d`) / segment intersection: (t, |cos incidence|, segment length beyond the
/// hit away from the origin).
fn ray_segment(o: [f64; 2], d: [f64; 2], a: [f64; 2], b: [f64; 2]) -> Option<(f64, f64, f64)> {
    let e = [b[0] - a[0], b[1] - a[1]];
    let denom = d[0] * e[1] - d[1] * e[0];
    if denom.abs() < 1e-12 {
        return None;
    }
    let w = [a[0] - o[0], a[1] - o[1]];
    let t = (w[0] * e[1] - w[1] * e[0]) / denom;
    let u = (w[0] * d[1] - w[1] * d[0]) / denom;
    if t <= 0.0 || !(0.0..=1.0).contains(&u) {
        return None;
    }
    let len = e[0].hypot(e[1]);
    let away = if e[0] * d[0] + e[1] * d[1] > 0.0 {
        1.0 - u
    } else {
        u
    };
    Some((t, (denom / len).abs(), away * len))
}

/// Brightness (bytes) of the near-range housing band at bin `k`, for a 47-byte peak:
/// a piecewise-linear profile of the sensor's own reflections (bins 0 to 64).
fn housing_byte(k: f64) -> f64 {
    const PROFILE: [(f64, f64); 13] = [
        (0.0, 30.0),
        (5.0, 31.0),
        (10.0, 40.0),
        (16.0, 47.0),
        (24.0, 43.0),
        (29.0, 38.0),
        (34.0, 22.0),
        (40.0, 19.0),
        (50.0, 20.0),
        (54.0, 15.0),
        (58.0, 10.0),
        (62.0, 4.0),
        (64.0, 0.0),
    ];
    if k >= PROFILE[PROFILE.len() - 1].0 {
        return 0.0;
    }
    for w in PROFILE.windows(2) {
        let ((k0, b0), (k1, b1)) = (w[0], w[1]);
        if k >= k0 && k < k1 {
            return b0 + (b1 - b0) * (k - k0) / (k1 - k0);
        }
    }
    0.0
}
