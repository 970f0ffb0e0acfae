//! Dense odometry over a stream of scans: mask, convert, match against the previous scan.

use std::path::Path;

use ndarray::Array2;
use radar_io::{PolarScan, Pose2, RelativePose, TimestampUs};
use serde::{Deserialize, Serialize};

use crate::cartesian::PolarToCartesian;
use crate::error::OdomError;
use crate::learned::LearnedMask;
use crate::mask::{apply_polar_mask, ImageMask, MaskConfig};
use crate::matcher::{DenseMatcher, MatchResult, MatcherConfig};

/// Configuration of [`DenseOdometry`] (TOML sections `[matcher]`, `[mask]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DenseOdometryConfig {
    /// Grid, temperatures and mode of the correlative matcher (defaults: 0.4 m/px, +-50 m,
    /// +-pi/12 in steps of pi/360, fast mode).
    pub matcher: MatcherConfig,
    /// Mask applied before matching (default `classical`, 40 strongest bins per azimuth).
    pub mask: MaskConfig,
    /// Returns nearer than this are dropped (vehicle body, antenna near field), metres
    /// (default 2.0).
    pub min_range_m: f64,
    /// Centre the fast mode's yaw window on the previous yaw rate (constant velocity);
    /// default true. Does not bias the estimate.
    pub constant_velocity_prior: bool,
}

impl Default for DenseOdometryConfig {
    fn default() -> Self {
        Self {
            matcher: MatcherConfig::default(),
            mask: MaskConfig::default(),
            min_range_m: 2.0,
            constant_velocity_prior: true,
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
    image_mask: Option<Box<dyn ImageMask>>,
    polar: Vec<f32>,
    image: Array2<f32>,
    previous: Option<Stamp>,
    last_motion: Option<(Pose2, TimestampUs)>,
    last_match: Option<MatchResult>,
}

impl DenseOdometry {
    /// Builds the matcher for `config`; a `learned` mask loads its ONNX model (which must
    /// be a single-input Cartesian model on the matcher's grid).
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
    /// the polar mask of `config.mask` (use `raw` or `learned` there for the model alone).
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
        let w = matcher.width_px();
        Ok(Self {
            config,
            matcher,
            grid: None,
            image_mask,
            polar: Vec::new(),
            image: Array2::zeros((w, w)),
            previous: None,
            last_motion: None,
            last_match: None,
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

    /// The full result of the last match (pose, covariance, peak correlation).
    pub fn last_match(&self) -> Option<&MatchResult> {
        self.last_match.as_ref()
    }

    /// The masked Cartesian image of the last scan processed (`w x w`, SDK layout).
    pub fn last_image(&self) -> &Array2<f32> {
        &self.image
    }

    /// Forgets the previous scan: the next one starts a new sequence.
    pub fn reset(&mut self) {
        self.previous = None;
        self.last_motion = None;
        self.last_match = None;
    }

    /// Masks and converts `scan` into [`Self::last_image`].
    pub fn prepare(&mut self, scan: &PolarScan) -> Result<(), OdomError> {
        scan.validate(Path::new("<scan>"))?;
        let res = self.config.matcher.resolution_m;
        let w = self.matcher.width_px();
        if !self.grid.as_ref().is_some_and(|g| g.fits(scan)) {
            let g = PolarToCartesian::for_scan(scan, res, w)?;
            self.polar = vec![0.0; g.rows() * g.used_bins()];
            self.grid = Some(g);
        }
        let Some(grid) = self.grid.as_mut() else {
            return Err(OdomError::InvalidInput("no Cartesian grid".into()));
        };
        let used = grid.used_bins();
        apply_polar_mask(&self.config.mask, scan, 0, used, &mut self.polar)?;
        let near = ((self.config.min_range_m / scan.range_resolution).ceil() as usize).min(used);
        if near > 0 {
            for row in self.polar.chunks_exact_mut(used) {
                row[..near].fill(0.0);
            }
        }
        grid.convert(&self.polar, &mut self.image)?;
        if let Some(m) = self.image_mask.as_mut() {
            m.apply(&mut self.image)?;
        }
        Ok(())
    }

    /// Processes the next scan (time order). The first scan (or the first after
    /// [`Self::reset`]) gives `Ok(None)`; every later one `T_{k-1,k}` with covariance.
    /// On error the previous scan stays the reference.
    pub fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>, OdomError> {
        self.prepare(scan)?;
        let stamp = Stamp {
            first: scan.first_timestamp(),
            mid: scan.mid_timestamp(),
        };
        let Some(prev) = self.previous else {
            self.matcher.set_reference(&self.image)?;
            self.previous = Some(stamp);
            return Ok(None);
        };
        let dt = stamp.mid - prev.mid;
        let prior = if self.config.constant_velocity_prior {
            self.last_motion.map(|(p, last_dt)| {
                let ratio = if last_dt > 0 && dt > 0 {
                    dt as f64 / last_dt as f64
                } else {
                    1.0
                };
                Pose2::new(p.translation.vector * ratio, p.rotation.angle() * ratio)
            })
        } else {
            None
        };
        let m = self.matcher.match_next(&self.image, prior.as_ref())?;
        self.previous = Some(stamp);
        self.last_motion = Some((m.pose, dt));
        self.last_match = Some(m);
        Ok(Some(RelativePose {
            source_timestamp: stamp.mid,
            destination_timestamp: prev.mid,
            source_radar_timestamp: stamp.first,
            destination_radar_timestamp: prev.first,
            pose: m.pose,
            covariance: Some(m.covariance),
        }))
    }
}
