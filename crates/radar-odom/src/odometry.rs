//! Dense odometry over a stream of scans: mask, convert, match against a keyframe (or the
//! previous scan) and report each scan's step from the one before.

use std::path::Path;

use ndarray::Array2;
use radar_io::{PolarScan, Pose2, RelativePose, TimestampUs};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cartesian::PolarToCartesian;
use crate::co_moving::{CoMovingConfig, CoMovingMask};
use crate::error::OdomError;
use crate::fourier_mellin::FourierMellin;
use crate::health::{FrameHealth, HealthConfig, HealthReason, ScanCheck, Verdict};
use crate::keyframe::{KeyframeConfig, KeyframeMatch, KeyframeTrack};
use crate::learned::LearnedMask;
use crate::local_map::{LocalMap, LocalMapConfig};
use crate::mask::{apply_polar_mask, kept_bins, ImageMask, MaskConfig};
use crate::matcher::{DenseMatcher, MatchResult, MatcherConfig};
use crate::motion::{MotionCompensatedGrid, MotionCompensationConfig, Velocity};
use crate::reach::ReachConfig;
use crate::window::{fuse, WindowConfig, WindowMeasurement, WindowTrack};

mod recovery;

/// Configuration of [`DenseOdometry`] (TOML sections `[matcher]`, `[mask]`,
/// `[motion_compensation]`, `[keyframe]`, `[health]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DenseOdometryConfig {
    /// Grid, temperatures and mode of the correlative matcher (defaults: 0.4 m/px, +-50 m,
    /// +-pi/12 in steps of pi/360, fast mode).
    pub matcher: MatcherConfig,
    /// Mask applied before matching (default `classical`, 40 strongest bins per azimuth).
    pub mask: MaskConfig,
    /// Returns nearer than this are dropped (vehicle body, antenna near field, and the
    /// vehicles in the next lanes), metres (default 6.0). Why 6 and not 2: a car alongside
    /// or a queue moving with the ego vehicle is the strongest thing within a few metres and
    /// drags the match towards zero motion, while the static world that anchors it is
    /// farther. Measured on 100 s simulated drives (release, drift %, 2 m -> 6 m): at 20
    /// vehicles 5.12 -> 2.64, 6.01 -> 3.77, 4.09 -> 3.13, 1.93 -> 1.22, 2.43 -> 2.03 (one
    /// worse: 9.23 -> 10.38 on a route with a standing queue); on 16 drives never run
    /// before at 20 vehicles 5.68 -> 3.89, 3.05 -> 2.45, 3.82 -> 2.50, 1.30 -> 1.08 and at 10
    /// 0.96 -> 0.72, 2.02 -> 2.04, 2.84 -> 1.96, 0.94 -> 0.49; at 0 and 4 vehicles -0.15 to
    /// +0.05 points on all 24 such drives; the real tiny pairs median / max 0.088 / 0.176 ->
    /// 0.092 / 0.158 m. 4 m changes nothing (the simulator's sensor sees nothing nearer than
    /// 4.5 m), 8 m is no better overall (README "Traffic robustness").
    pub min_range_m: f64,
    /// Height of the reflectors relative to the sensor for the slant-range projection,
    /// metres (default 0: polar ranges are taken as ground ranges, as the SDK's Cartesian
    /// conversion does). A spinning radar measures slant range: a facade, a parked car or a
    /// tree `h` above or below the antenna at ground distance `r` appears at
    /// `sqrt(r^2 + h^2)`, pushed outwards by about `h^2 / 2r` (0.6 m at 5 m for h = 2.5 m),
    /// and a range tail behind each return pushes the same way. Both scans of a match are
    /// pushed alike, but where the structure is lopsided the push reads as a yaw: on a
    /// simulated drive without traffic with one 90 degree sector blanked in every scan
    /// (what a bus alongside does) the yaw bias is -0.021 deg per frame on the left and
    /// +0.021 on the right (1.9 % drift); shifting every range in by 5 / 10 bins takes it to
    /// -0.015 / -0.008, the projection with h = 3.5 m to -0.002 / -0.007 (0.33 / 0.76 %).
    /// With h = 2.5 m dense odometry is better on 25 of 26 simulated drives at 0-20
    /// vehicles and on 14 of 16 never run before (at 20 vehicles e.g. 3.89 -> 2.49 %, README
    /// "Traffic robustness"). The same value goes to the keypoint registration of loop
    /// closure and map localisation (`place_recognition.slant_height_m`, radar-io's
    /// `CartesianConfig::slant_height_m`), so all matchers see one geometry. Not the
    /// default: the simulator renders ground range (its range tail is what the projection
    /// compensates), and where a drive's structure is balanced it costs accuracy: on the
    /// 30 s drive of `crates/map/tests/localise.rs` the yaw bias goes +0.0025 -> +0.0115
    /// deg per frame (0.51 -> 0.79 %), and that test's map-frame yaw error median 0.12 ->
    /// 0.66 deg even with every matcher projected.
    pub slant_height_m: f64,
    /// Centre the fast mode's yaw window on the previous yaw rate (constant velocity);
    /// default true. Does not bias the estimate.
    pub constant_velocity_prior: bool,
    /// Motion compensation (TOML section `[motion_compensation]`): each azimuth row is
    /// moved to the scan's mid-time with the velocity of the previous estimate (constant
    /// velocity), using the row timestamps. Default on (`enabled = false` or no section
    /// with `None` turns it off): on a 100 s simulated drive with traffic it cut drift from
    /// 3.9 % / 1.96 deg/100 m to 2.8 % / 1.12 deg/100 m (`odom_sim_drift` test), the sweep
    /// distortion otherwise reads as a yaw bias (about -0.025 deg per scan when driving
    /// straight at 9 m/s).
    pub motion_compensation: Option<MotionCompensationConfig>,
    /// Frame-to-keyframe matching (TOML section `[keyframe]`, default on: a keyframe 6 m,
    /// 5 deg or 8 scans back; see [`KeyframeConfig`]).
    pub keyframe: KeyframeConfig,
    /// Per-frame health checks and recovery (TOML section `[health]`, default on; see
    /// [`HealthConfig`] and [`crate::health`]).
    pub health: HealthConfig,
    /// Scan-to-local-map matching (TOML section `[local_map]`, default off): scans are
    /// matched against the median of the last keyframes in the newest one's frame (see
    /// [`crate::local_map`]).
    pub local_map: LocalMapConfig,
    /// Sliding-window fusion (TOML section `[window]`, default off): with keyframes on, scan
    /// k is also matched against the previous scan and the keyframe before, and the robust
    /// fusion of the matches is the step (see [`crate::window`]: less noise per step on the
    /// real tiny scans, no gain in traffic on the held-out drives, twice the matching cost).
    pub window: WindowConfig,
    /// Co-moving return mask (TOML section `[co_moving]`, default off): with keyframes on,
    /// returns that kept their place in the sensor frame since the keyframe while the motion
    /// prior moved at least 3 m are dropped before matching (see [`crate::co_moving`]).
    pub co_moving: CoMovingConfig,
    /// The vehicle's reach (TOML section `[reach]`, default on): a match whose pose is
    /// farther from the constant-velocity prediction than the vehicle can accelerate is
    /// read from the volume's cells within reach (see [`crate::reach`]).
    pub reach: ReachConfig,
}

impl Default for DenseOdometryConfig {
    fn default() -> Self {
        Self {
            matcher: MatcherConfig::default(),
            mask: MaskConfig::default(),
            min_range_m: 6.0,
            slant_height_m: 0.0,
            constant_velocity_prior: true,
            motion_compensation: Some(MotionCompensationConfig::default()),
            keyframe: KeyframeConfig::default(),
            health: HealthConfig::default(),
            local_map: LocalMapConfig::default(),
            window: WindowConfig::default(),
            co_moving: CoMovingConfig::default(),
            reach: ReachConfig::default(),
        }
    }
}

impl DenseOdometryConfig {
    /// Parses a TOML document (missing fields take their defaults).
    pub fn from_toml_str(text: &str) -> Result<Self, OdomError> {
        let c: Self = toml::from_str(text).map_err(|e| OdomError::Config(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// This configuration as a TOML document.
    pub fn to_toml_string(&self) -> Result<String, OdomError> {
        toml::to_string_pretty(self).map_err(|e| OdomError::Config(e.to_string()))
    }

    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        self.matcher.validate()?;
        self.keyframe.validate()?;
        self.health.validate()?;
        self.local_map.validate()?;
        self.window.validate()?;
        self.co_moving.validate()?;
        self.reach.validate()?;
        if !(self.slant_height_m.is_finite() && self.slant_height_m.abs() < 20.0) {
            return Err(OdomError::Config(format!(
                "slant_height_m = {} must be within +-20 m",
                self.slant_height_m
            )));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err(OdomError::Config(format!(
                "min_range_m = {} must be >= 0",
                self.min_range_m
            )));
        }
        if let MaskConfig::Classical(c) = &self.mask {
            if let Some(cf) = c.cfar {
                if !(cf.scale.is_finite() && cf.scale > 0.0) || cf.train_bins == 0 {
                    return Err(OdomError::Config(
                        "mask.cfar needs scale > 0 and train_bins > 0".into(),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Timestamps of the previous scan.
#[derive(Debug, Clone, Copy)]
struct Stamp {
    first: TimestampUs,
    mid: TimestampUs,
}

/// Masking-by-Moving dense odometry: feed scans in time order, get `T_{k-1,k}` with
/// covariance for every scan after the first.
pub struct DenseOdometry {
    config: DenseOdometryConfig,
    matcher: DenseMatcher,
    grid: Option<PolarToCartesian>,
    compensated: Option<MotionCompensatedGrid>,
    /// Masked polar power out to the compensated image's reach, range-smoothed
    /// (motion-compensated path only).
    polar_full: Vec<f32>,
    image_mask: Option<Box<dyn ImageMask>>,
    /// The polar mask applied before conversion: `config.mask`, or the classical mask an
    /// image mask gates ([`ImageMask::gates`]).
    polar_mask: MaskConfig,
    /// The power image a gating mask is computed from (empty otherwise).
    gate_input: Array2<f32>,
    polar: Vec<f32>,
    image: Array2<f32>,
    previous: Option<Stamp>,
    last_motion: Option<(Pose2, TimestampUs)>,
    last_match: Option<MatchResult>,
    /// Frame-to-keyframe state, and the previous scan's image for a match that fails the
    /// keyframe gate.
    keyframe: KeyframeTrack,
    previous_image: Array2<f32>,
    last_keyframe_match: Option<KeyframeMatch>,
    /// Dual-input masks only: the previous scan's image before the image mask, and scratch
    /// for the current one (a dual mask sees each scan twice, paired differently).
    pair_previous: Array2<f32>,
    pair_earlier: Array2<f32>,
    pair_pending: Array2<f32>,
    /// Scan-level health checks (keeps the previous scan's fingerprint).
    scan_check: ScanCheck,
    /// Health of the last scan processed.
    health: Option<FrameHealth>,
    /// `T_{u,k-1}`: the previous scan in the frame of the last usable scan `u` (whose
    /// image is the consecutive reference); identity unless unusable scans came between.
    bridge: Pose2,
    /// Any-rotation registration for the wide search, built on first use.
    wide: Option<FourierMellin>,
    /// Scan-to-local-map matching: the last keyframes, and the fused map.
    fused: Array2<f32>,
    local_map: Option<LocalMap>,
    /// Sliding-window fusion: the previous scan's and the older keyframe's spectra.
    window: Option<WindowTrack>,
    /// Co-moving return mask: the keyframe's image.
    co_moving: Option<CoMovingMask>,
    /// Whether the last match was held to the vehicle's reach, and whether its step is the
    /// prediction (no peak within reach).
    held_to_reach: bool,
    predicted_in_reach: bool,
    /// How many scans in a row were the prediction.
    predicted_streak: u32,
}

impl DenseOdometry {
    /// Builds the matcher for `config`; a `learned` mask loads its ONNX model (a single- or
    /// dual-input Cartesian model on the matcher's grid).
    pub fn new(config: DenseOdometryConfig) -> Result<Self, OdomError> {
        if let MaskConfig::Learned { model } = &config.mask {
            config.validate()?;
            let m = &config.matcher;
            let mask = LearnedMask::load(model, m.resolution_m, m.width_px())?;
            return Self::build(config, Some(Box::new(mask)));
        }
        Self::build(config, None)
    }

    /// Builds the odometry with a Cartesian-domain mask (e.g. a learned model), applied after
    /// the polar mask of `config.mask` (use `raw` or `learned` there for the model alone), or
    /// the image mask gates the classical image it asks for ([`ImageMask::gates`]).
    pub fn with_image_mask(
        config: DenseOdometryConfig,
        mask: Box<dyn ImageMask>,
    ) -> Result<Self, OdomError> {
        Self::build(config, Some(mask))
    }

    fn build(
        config: DenseOdometryConfig,
        image_mask: Option<Box<dyn ImageMask>>,
    ) -> Result<Self, OdomError> {
        config.validate()?;
        let matcher = DenseMatcher::new(config.matcher)?;
        let compensated = match config.motion_compensation {
            Some(mc) if mc.enabled => Some(
                MotionCompensatedGrid::new(
                    radar_io::cartesian::CartesianConfig {
                        resolution_m: config.matcher.resolution_m,
                        width_px: matcher.width_px(),
                        interpolate_crossover: true,
                        slant_height_m: config.slant_height_m,
                    },
                    mc,
                )
                .map_err(|e| OdomError::Config(e.to_string()))?,
            ),
            _ => None,
        };
        let w = matcher.width_px();
        let gated = image_mask.as_ref().and_then(|m| m.gates());
        if gated.is_some() && image_mask.as_ref().is_some_and(|m| m.inputs() != 1) {
            return Err(OdomError::Config(
                "a mask that gates the classical image must be single-input".into(),
            ));
        }
        let gate_input = Array2::zeros(if gated.is_some() { (w, w) } else { (0, 0) });
        let polar_mask = match gated {
            Some(c) => MaskConfig::Classical(c),
            None => config.mask.clone(),
        };
        let pair = if image_mask.as_ref().is_some_and(|m| m.inputs() == 2) {
            (w, w)
        } else {
            (0, 0)
        };
        Ok(Self {
            matcher,
            grid: None,
            compensated,
            polar_full: Vec::new(),
            image_mask,
            polar_mask,
            gate_input,
            polar: Vec::new(),
            image: Array2::zeros((w, w)),
            previous: None,
            last_motion: None,
            last_match: None,
            keyframe: KeyframeTrack::default(),
            previous_image: Array2::zeros((w, w)),
            last_keyframe_match: None,
            pair_previous: Array2::zeros(pair),
            pair_earlier: Array2::zeros(pair),
            pair_pending: Array2::zeros(pair),
            scan_check: ScanCheck::default(),
            health: None,
            bridge: Pose2::identity(),
            wide: None,
            fused: Array2::zeros((w, w)),
            local_map: config
                .local_map
                .enabled
                .then(|| LocalMap::new(config.local_map, config.matcher.resolution_m)),
            window: config.window.enabled.then(WindowTrack::default),
            co_moving: config
                .co_moving
                .enabled
                .then(|| CoMovingMask::new(config.co_moving, config.matcher.resolution_m)),
            held_to_reach: false,
            predicted_in_reach: false,
            predicted_streak: 0,
            config,
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &DenseOdometryConfig {
        &self.config
    }

    /// The matcher (its last correlation volume, for calibration).
    pub fn matcher(&self) -> &DenseMatcher {
        &self.matcher
    }

    /// The full result of the last match (pose and covariance of `T_{k-1,k}`, peak
    /// correlation; with keyframes the volume in [`Self::matcher`] is the keyframe match's).
    pub fn last_match(&self) -> Option<&MatchResult> {
        self.last_match.as_ref()
    }

    /// The masked Cartesian image of the last scan processed (`w x w`, SDK layout); with a
    /// dual-input mask, as the later image of its match (the first scan: before the image
    /// mask).
    pub fn last_image(&self) -> &Array2<f32> {
        &self.image
    }

    /// Forgets the previous scan: the next one starts a new sequence.
    pub fn reset(&mut self) {
        self.previous = None;
        self.last_motion = None;
        self.predicted_streak = 0;
        self.last_match = None;
        self.keyframe.restart();
        self.last_keyframe_match = None;
        self.scan_check.reset();
        self.health = None;
        self.bridge = Pose2::identity();
        if let Some(m) = self.local_map.as_mut() {
            m.clear();
        }
        if let Some(w) = self.window.as_mut() {
            w.clear();
        }
    }

    /// Health of the last scan processed (`None` before the first): `ok`, or why its
    /// estimate is doubtful or failed (see [`crate::health`]).
    pub fn last_health(&self) -> Option<FrameHealth> {
        self.health
    }

    /// The last match's keyframe geometry (`None` when scans are matched consecutively):
    /// what [`Self::matcher`]'s volume is the volume of.
    pub fn last_keyframe_match(&self) -> Option<&KeyframeMatch> {
        self.last_keyframe_match.as_ref()
    }

    /// Whether the image mask looks at scan pairs (a dual-input model).
    fn dual(&self) -> bool {
        self.image_mask.as_ref().is_some_and(|m| m.inputs() == 2)
    }

    /// Masks and converts `scan` into [`Self::last_image`] (motion-compensated with the
    /// previous estimate's velocity when configured). A dual-input image mask is applied
    /// later, to the pair, by [`Self::process`].
    pub fn prepare(&mut self, scan: &PolarScan) -> Result<(), OdomError> {
        scan.validate(Path::new("<scan>"))?;
        let res = self.config.matcher.resolution_m;
        let w = self.matcher.width_px();
        if !self.grid.as_ref().is_some_and(|g| g.fits(scan)) {
            let g = PolarToCartesian::for_scan(scan, res, w, self.config.slant_height_m)?;
            self.polar = vec![0.0; g.rows() * g.used_bins()];
            self.grid = Some(g);
        }
        if self
            .image_mask
            .as_ref()
            .is_some_and(|m| m.gates().is_some())
        {
            // a gate is computed from the power image and multiplies the classical one; both
            // motion-compensated alike, so that the mask lies on the returns it gates (the
            // training code's images are not compensated; an uncompensated input measured
            // worse in traffic: h901 / h902 at 20 vehicles 1.33 / 1.74 -> 1.62 / 2.55 %)
            self.convert(scan, &MaskConfig::Raw)?;
            std::mem::swap(&mut self.image, &mut self.gate_input);
            self.convert_polar_mask(scan)?;
            if let Some(m) = self.image_mask.as_mut() {
                m.apply_gate(&self.gate_input, &mut self.image)?;
            }
            return Ok(());
        }
        self.convert_polar_mask(scan)?;
        if let Some(m) = self.image_mask.as_mut().filter(|m| m.inputs() == 1) {
            m.apply(&mut self.image)?;
        }
        Ok(())
    }

    /// [`Self::convert`] with the odometry's polar mask (moved out and back: no clone per scan).
    fn convert_polar_mask(&mut self, scan: &PolarScan) -> Result<(), OdomError> {
        let mask = std::mem::replace(&mut self.polar_mask, MaskConfig::Raw);
        let converted = self.convert(scan, &mask);
        self.polar_mask = mask;
        converted
    }

    /// Masks `scan` in polar with `mask` and converts it into [`Self::last_image`]
    /// (motion-compensated with the previous estimate's velocity when configured).
    fn convert(&mut self, scan: &PolarScan, mask: &MaskConfig) -> Result<(), OdomError> {
        let res = self.config.matcher.resolution_m;
        let Some(grid) = self.grid.as_mut() else {
            return Err(OdomError::InvalidInput("no Cartesian grid".into()));
        };
        let near = (self.config.min_range_m / scan.range_resolution).ceil() as usize;
        if let Some(mc) = &self.compensated {
            // the same masked bins as the plain path (so both see the same returns),
            // box-averaged along range over one pixel (the compensated conversion samples
            // bins bilinearly)
            // an implausible velocity (a failed match) compensates nothing rather than
            // folding the image or refusing the scan
            let velocity = match self.last_motion {
                Some((p, dt)) if dt > 0 => Velocity::from_relative_pose(&p, dt as f64 * 1e-6),
                _ => Velocity::zero(),
            };
            let limits = self.config.motion_compensation.unwrap_or_default();
            let velocity = if velocity.is_plausible(&limits) {
                velocity
            } else {
                Velocity::zero()
            };
            let bins = grid.used_bins().min(scan.bins);
            self.polar_full.resize(scan.rows() * bins, 0.0);
            let pool = ((res / scan.range_resolution).round() as usize).max(1);
            // the mask keeps a few dozen bins per azimuth: smooth those alone
            self.polar_full
                .par_chunks_exact_mut(bins)
                .enumerate()
                .for_each_init(
                    || (Vec::new(), Vec::new()),
                    |(kept, scratch), (i, row)| {
                        kept_bins(mask, &scan.row(i)[..bins], kept, scratch);
                        let first = kept.partition_point(|&(b, _)| b < near);
                        box_average_sparse(&kept[first..], pool, row);
                    },
                );
            mc.convert_into(
                scan,
                &self.polar_full,
                &velocity,
                scan.mid_timestamp(),
                &mut self.image,
            )
            .map_err(|e| OdomError::InvalidInput(e.to_string()))?;
            disk_mask(&mut self.image);
        } else {
            let used = grid.used_bins();
            apply_polar_mask(mask, scan, 0, used, &mut self.polar)?;
            let near = near.min(used);
            if near > 0 {
                for row in self.polar.chunks_exact_mut(used) {
                    row[..near].fill(0.0);
                }
            }
            grid.convert(&self.polar, &mut self.image)?;
        }
        Ok(())
    }

    /// Processes the next scan (time order). The first scan (or the first after
    /// [`Self::reset`]) gives `Ok(None)`; every later one `T_{k-1,k}` with covariance, and
    /// [`Self::last_health`] says how far to trust it. An unusable scan (blank, saturated,
    /// frozen, too few returns) gets the constant-velocity prediction with the covariance of
    /// [`HealthConfig::predicted_covariance`] and never becomes the reference; a doubtful
    /// match is redone with the wide search (see [`crate::health`]).
    /// On error the previous scan stays the reference.
    pub fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>, OdomError> {
        // the scan checks read every power byte once: beside the Cartesian conversion,
        // not before it (they cost 5 % of a frame on one core)
        let mut scan_check = std::mem::take(&mut self.scan_check);
        let health_config = self.config.health;
        let (scan_health, prepared) = rayon::join(
            || scan_check.check(&health_config, scan),
            || self.prepare(scan),
        );
        self.scan_check = scan_check;
        prepared?;
        // an unusable scan is never held: no stale flag may count towards the streak
        self.held_to_reach = false;
        self.predicted_in_reach = false;
        let scan_health = scan_health.or_else(|| self.returns_check());
        let stamp = Stamp {
            first: scan.first_timestamp(),
            mid: scan.mid_timestamp(),
        };
        let Some(prev) = self.previous else {
            // the first scan is the reference even when unusable (there is nothing else)
            if self.dual() {
                self.pair_previous.assign(&self.image);
            } else {
                self.matcher.set_reference(&self.image)?;
                self.previous_image.assign(&self.image);
                self.keyframe.restart();
                self.co_moving_keyframe();
                if let Some(m) = self.local_map.as_mut() {
                    m.push(&self.image, None);
                }
            }
            self.bridge = Pose2::identity();
            self.previous = Some(stamp);
            self.health = Some(scan_health.unwrap_or(FrameHealth::OK));
            return Ok(None);
        };
        let dt = stamp.mid - prev.mid;
        // a scan timed before the previous one: the sensor's clock jumped back (a restart).
        // No time step is known: no motion prior, and plausibility is judged over the last
        // step's time
        let clock_jump = dt <= 0;
        let dt = if clock_jump {
            self.last_motion.map_or(250_000, |(_, last_dt)| last_dt)
        } else {
            dt
        };
        let prior = if clock_jump {
            None
        } else {
            self.predicted_step(dt)
        };
        self.last_keyframe_match = None;
        let (pose, covariance, health) = match scan_health.filter(|h| h.reason.unusable_scan()) {
            Some(h) => {
                let (pose, covariance) = self.skip_unusable(prior);
                self.last_match = None;
                (pose, covariance, h)
            }
            None => {
                let m = self.match_usable(prior.as_ref(), dt)?;
                let (m, health) = self.assess(m, prior, dt)?;
                let health = match self.held_to_reach {
                    true => FrameHealth::doubtful(HealthReason::HeldToReach).worst(health),
                    false => health,
                };
                // scan k is the consecutive reference of the next match
                self.previous_image.assign(&self.image);
                self.bridge = Pose2::identity();
                let health = health.worst(scan_health.unwrap_or(FrameHealth::OK));
                let health = match clock_jump {
                    true => FrameHealth::doubtful(HealthReason::ClockJump).worst(health),
                    false => health,
                };
                let (pose, covariance) = (m.pose, m.covariance);
                self.last_match = Some(m);
                (pose, covariance, health)
            }
        };
        self.previous = Some(stamp);
        // the motion prior and compensation only ever carry a plausible velocity (and none
        // across a clock jump, whose time step is unknown)
        // a step that is the prediction (no peak within reach) keeps the velocity it was
        // predicted with
        self.predicted_streak = match self.predicted_in_reach {
            true => self.predicted_streak + 1,
            false => 0,
        };
        if !(self.predicted_in_reach && self.last_motion.is_some() && !clock_jump) {
            self.last_motion = (!clock_jump && self.plausible(&pose, dt)).then_some((pose, dt));
        }
        self.health = Some(health);
        Ok(Some(RelativePose {
            source_timestamp: stamp.mid,
            destination_timestamp: prev.mid,
            source_radar_timestamp: stamp.first,
            destination_radar_timestamp: prev.first,
            pose,
            // exactly symmetric: what a CSV (upper triangle) round trip gives back
            covariance: Some(0.5 * (covariance + covariance.transpose())),
        }))
    }

    /// Matches the usable scan k (in [`Self::last_image`]) against its reference, giving
    /// `T_{k-1,k}`; `step` is the predicted `T_{k-1,k}`.
    fn match_usable(&mut self, step: Option<&Pose2>, dt_us: i64) -> Result<MatchResult, OdomError> {
        let bridged = self.bridged(step);
        let m = match self.image_mask.as_mut().filter(|m| m.inputs() == 2) {
            Some(mask) => {
                // mask the pair together, then match it; the unmasked image is kept for
                // the next pair only once the match succeeded
                self.pair_earlier.assign(&self.pair_previous);
                self.pair_pending.assign(&self.image);
                mask.apply_pair(&mut self.pair_earlier, &mut self.image)?;
                let m =
                    self.matcher
                        .match_images(&self.pair_earlier, &self.image, bridged.as_ref())?;
                std::mem::swap(&mut self.pair_previous, &mut self.pair_pending);
                self.unbridge(m)
            }
            None if self.config.keyframe.enabled => return self.match_keyframe(step, dt_us),
            None => {
                let m = self
                    .matcher
                    .match_to_reference(&self.image, bridged.as_ref())?;
                let m = self.within_reach(m, bridged.as_ref(), dt_us);
                self.matcher.promote_later();
                self.unbridge(m)
            }
        };
        Ok(m)
    }

    /// Matches [`Self::last_image`] against the keyframe and returns `T_{k-1,k}` with its
    /// covariance; a match outside the gate of the `step` prediction is redone against the
    /// previous (usable) scan. Scan k becomes the keyframe when it is far enough from it.
    fn match_keyframe(
        &mut self,
        step: Option<&Pose2>,
        dt_us: i64,
    ) -> Result<MatchResult, OdomError> {
        let cfg = self.config.keyframe;
        let prior = self.keyframe.prior(step);
        if let (Some(mask), Some(p)) = (self.co_moving.as_ref(), prior.as_ref()) {
            mask.apply(&mut self.image, p);
        }
        let previous_in_keyframe = self.keyframe.previous_in_keyframe();
        // the window's extra matches first: the volume stays the keyframe match's
        let extra = match self.window.as_mut() {
            Some(w) => w.measure(
                &self.config.window,
                &mut self.matcher,
                &self.image,
                &previous_in_keyframe,
                self.keyframe.at_previous(),
                self.bridge == Pose2::identity(),
                step,
            )?,
            None => Vec::new(),
        };
        let m = self
            .matcher
            .match_to_reference(&self.image, prior.as_ref())?;
        let increment = self.keyframe.increment(&m.pose);
        let result = if self.keyframe.passes_gate(&cfg, &increment, step) {
            // a gross failure fails the gate (and the consecutive match below decides); one
            // that passes it may still be beyond the vehicle's reach
            // (the keyframe's prior exists without a motion prior too: standing still)
            let m = self.within_reach(m, step.and(prior.as_ref()), dt_us);
            self.last_keyframe_match = Some(KeyframeMatch {
                in_keyframe: m.pose,
                previous_in_keyframe,
            });
            let (in_keyframe, keyframe_covariance) =
                self.fuse_window(&m.pose, &m.covariance, &extra, step);
            let covariance = self.keyframe.increment_covariance(&keyframe_covariance);
            let increment = self.keyframe.increment(&in_keyframe);
            let promoted = self.keyframe.advance(&cfg, &in_keyframe);
            // the keyframe (or map) scan k replaces becomes the window's older keyframe
            let replaced = promoted
                .then(|| {
                    self.window
                        .as_ref()
                        .and_then(|_| self.matcher.reference_spectrum())
                })
                .flatten();
            if promoted {
                self.promote_keyframe(Some(&in_keyframe))?;
            }
            if let Some(w) = self.window.as_mut() {
                w.record(
                    &self.matcher,
                    replaced,
                    promoted,
                    &in_keyframe,
                    &keyframe_covariance,
                );
            }
            MatchResult {
                pose: increment,
                covariance,
                ..m
            }
        } else {
            // a failed keyframe match: the consecutive match (against the last usable
            // scan), and scan k is the keyframe
            self.keyframe.restart();
            if let Some(w) = self.window.as_mut() {
                w.clear();
            }
            let bridged = self.bridged(step);
            self.matcher.set_reference(&self.previous_image)?;
            let m = self
                .matcher
                .match_to_reference(&self.image, bridged.as_ref())?;
            let m = self.within_reach(m, bridged.as_ref(), dt_us);
            self.promote_keyframe(None)?;
            self.last_keyframe_match = Some(KeyframeMatch {
                in_keyframe: m.pose,
                previous_in_keyframe: self.bridge,
            });
            self.unbridge(m)
        };
        Ok(result)
    }

    /// `m`, or, when its pose is beyond the vehicle's reach of `prior` (its prediction in
    /// the match's frame), the matcher's estimate within reach ([`crate::reach`]). Only
    /// when the prior spans one step (no unusable scans bridged) of `dt_us` and comes from
    /// a match: after a lost track, a wide-search recovery or a clock jump the prediction
    /// is a guess, and the scans decide.
    fn within_reach(&mut self, m: MatchResult, prior: Option<&Pose2>, dt_us: i64) -> MatchResult {
        let guessed = self.health.is_some_and(|h| {
            h.verdict == Verdict::Failed
                || matches!(h.reason, HealthReason::Recovered | HealthReason::ClockJump)
        });
        if self.bridge != Pose2::identity() || guessed {
            return m;
        }
        let reach = &self.config.reach;
        let Some(w) = prior.and_then(|p| reach.window(p, dt_us as f64 * 1e-6)) else {
            return m;
        };
        let pose = nalgebra::Vector3::new(
            m.pose.translation.x,
            m.pose.translation.y,
            m.pose.rotation.angle(),
        );
        if w.contains(&pose) {
            // within reach: fused with the prediction only when less certain than it
            return match prior.and_then(|p| reach.fuse_uncertain(&m.pose, &m.covariance, p)) {
                Some((pose, covariance)) => MatchResult {
                    pose,
                    covariance,
                    ..m
                },
                None => m,
            };
        }
        let held = self.matcher.estimate_within(&w, reach.mode_radius_m);
        if held.is_none() && self.predicted_streak >= reach.max_predicted_scans {
            return m;
        }
        self.held_to_reach = true;
        // no peak within reach (only the flank of the traffic's): the predicted translation
        // with the match's own yaw (vehicles moving with us pull the translation; the
        // prediction's yaw would repeat the last step's error), with the covariance of a
        // prediction
        self.predicted_in_reach = held.is_none();
        held.unwrap_or_else(|| MatchResult {
            pose: Pose2::new(
                prior.map_or(m.pose.translation.vector, |p| p.translation.vector),
                m.pose.rotation.angle(),
            ),
            covariance: self.prediction_covariance(true),
            ..m
        })
    }

    /// The keyframe match `T_{kf,k}` (`in_keyframe`, with its `covariance`) fused with the
    /// window's `extra` matches and the prediction of the `step`; unchanged without the
    /// window or extra matches.
    fn fuse_window(
        &self,
        in_keyframe: &Pose2,
        covariance: &nalgebra::Matrix3<f64>,
        extra: &[WindowMeasurement],
        step: Option<&Pose2>,
    ) -> (Pose2, nalgebra::Matrix3<f64>) {
        let unfused = (*in_keyframe, *covariance);
        let Some(w) = self.window.as_ref().filter(|_| !extra.is_empty()) else {
            return unfused;
        };
        let mut all = vec![WindowMeasurement {
            pose: *in_keyframe,
            covariance: *covariance,
        }];
        all.extend_from_slice(extra);
        let cfg = &self.config.window;
        let prediction = w.prediction(cfg, &self.keyframe.previous_in_keyframe(), step);
        fuse(&all, prediction.as_ref(), cfg).map_or(unfused, |f| (f.pose, f.covariance))
    }

    /// Makes scan k the keyframe: the matcher's reference becomes its image, or, with the
    /// local map on, its image fused with the earlier keyframes (`T_{kf,k}` = `in_keyframe`;
    /// `None` after a failed keyframe match restarts the map).
    /// Scan k's image is the new keyframe of the co-moving mask.
    fn co_moving_keyframe(&mut self) {
        if let Some(mask) = self.co_moving.as_mut() {
            mask.set_keyframe(&self.image);
        }
    }

    fn promote_keyframe(&mut self, in_keyframe: Option<&Pose2>) -> Result<(), OdomError> {
        self.co_moving_keyframe();
        match self.local_map.as_mut() {
            None => {
                self.matcher.promote_later();
                Ok(())
            }
            Some(map) => {
                map.push(&self.image, in_keyframe);
                map.fuse_into(&mut self.fused);
                self.matcher.set_reference(&self.fused)
            }
        }
    }
}

/// Replaces `row` by its centred moving average over `width` bins (`scratch` as long as
/// `row`): at bin `k` the mean of bins `k - width / 2 .. k + width - width / 2` (clipped to
/// the row) as a running sum, each bin added when the window reaches it and subtracted when
/// the window leaves it. (The reference for [`box_average_sparse`].)
#[cfg(test)]
fn box_average(row: &mut [f32], width: usize, scratch: &mut [f32]) {
    if width <= 1 {
        return;
    }
    let n = row.len();
    let half = width / 2;
    let mut acc = 0.0f32;
    let (mut lo, mut hi) = (0usize, 0usize);
    for (k, out) in scratch.iter_mut().enumerate().take(n) {
        let (a, b) = (k.saturating_sub(half), (k + width - half).min(n));
        while hi < b {
            acc += row[hi];
            hi += 1;
        }
        while lo < a {
            acc -= row[lo];
            lo += 1;
        }
        *out = acc / width as f32;
    }
    row.copy_from_slice(&scratch[..n]);
}

/// [`box_average`] of a row that is zero except at `kept` (`(bin, value)`, bins strictly
/// increasing and inside `out`), written into `out` (the whole row), bit for bit: adding or
/// subtracting a zero leaves the running sum as it is, so the sum only changes where a kept
/// bin enters or leaves the window, and in between every output is the same (the rounding
/// left over after a bin leaves included).
fn box_average_sparse(kept: &[(usize, f32)], width: usize, out: &mut [f32]) {
    let n = out.len();
    if width <= 1 {
        out.fill(0.0);
        for &(b, v) in kept {
            out[b] = v;
        }
        return;
    }
    let half = width / 2;
    let lead = width - half;
    // bin b enters the window at output k = b + 1 - lead (from 0) and leaves at b + half + 1
    let enters = |b: usize| (b + 1).saturating_sub(lead);
    let leaves = |b: usize| b + half + 1;
    let scale = width as f32;
    let (mut next_in, mut next_out) = (0usize, 0usize);
    let mut acc = 0.0f32;
    let mut k = 0usize;
    while k < n {
        let event = kept
            .get(next_in)
            .map_or(n, |&(b, _)| enters(b))
            .min(kept.get(next_out).map_or(n, |&(b, _)| leaves(b)))
            .min(n);
        out[k..event].fill(acc / scale);
        if event == n {
            break;
        }
        k = event;
        while next_in < kept.len() && enters(kept[next_in].0) == k {
            acc += kept[next_in].1;
            next_in += 1;
        }
        while next_out < next_in && leaves(kept[next_out].0) == k {
            acc -= kept[next_out].1;
            next_out += 1;
        }
        out[k] = acc / scale;
        k += 1;
    }
}

/// Zeroes the pixels outside the disk of radius `w / 2` about the centre.
fn disk_mask(image: &mut Array2<f32>) {
    let w = image.dim().0;
    let c = (w / 2) as f64;
    for (i, mut row) in image.rows_mut().into_iter().enumerate() {
        let di = i as f64 - c;
        let rem = c * c - di * di;
        // columns j with (j - c)^2 <= rem stay
        let (lo, hi) = if rem < 0.0 {
            (w, 0)
        } else {
            let half = rem.sqrt();
            (
                (c - half).ceil() as usize,
                ((c + half).floor() as usize).min(w - 1),
            )
        };
        let row = row
            .as_slice_mut()
            .expect("rows of a standard-layout image are contiguous");
        if lo > hi {
            row.fill(0.0);
        } else {
            row[..lo].fill(0.0);
            row[hi + 1..].fill(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn sparse_box_average_is_bit_identical_to_the_running_sum() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        for case in 0..400 {
            let n = rng.gen_range(1..300);
            let width = rng.gen_range(1..14);
            // a few kept bins (some at the very ends, some adjacent), values as the mask's
            let mut dense = vec![0.0f32; n];
            for _ in 0..rng.gen_range(0..=n.min(40)) {
                let b = match rng.gen_range(0..6) {
                    0 => 0,
                    1 => n - 1,
                    _ => rng.gen_range(0..n),
                };
                dense[b] = rng.gen_range(1..=255u8) as f32 / 255.0;
            }
            let kept: Vec<(usize, f32)> = dense
                .iter()
                .enumerate()
                .filter(|(_, &v)| v != 0.0)
                .map(|(b, &v)| (b, v))
                .collect();
            let mut expected = dense.clone();
            let mut scratch = vec![0.0f32; n];
            box_average(&mut expected, width, &mut scratch);
            let mut got = vec![f32::NAN; n];
            box_average_sparse(&kept, width, &mut got);
            let same = expected
                .iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "case {case}: n {n} width {width}\n{expected:?}\n{got:?}"
            );
        }
    }

    #[test]
    fn disk_mask_keeps_exactly_the_disk() {
        for w in [1usize, 2, 7, 8, 51] {
            let mut image = Array2::from_elem((w, w), 1.0f32);
            disk_mask(&mut image);
            let c = (w / 2) as f64;
            for ((i, j), &v) in image.indexed_iter() {
                let (di, dj) = (i as f64 - c, j as f64 - c);
                let inside = di * di + dj * dj <= c * c;
                assert_eq!(v, if inside { 1.0 } else { 0.0 }, "w {w} pixel ({i}, {j})");
            }
        }
    }
}
