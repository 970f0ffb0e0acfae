//! Keypoint odometry: each scan becomes a [`Frame`] and is registered into the previous one,
//! giving `T_{k-1,k}` (pose of the later scan in the earlier scan's frame, the gt convention).

use std::path::PathBuf;

use nalgebra::{Matrix3, Vector3};
use radar_io::cartesian::CartesianGrid;
use radar_io::{PolarScan, Pose2, RelativePose, TimestampUs};
use serde::{Deserialize, Serialize};

use crate::classical::{ClassicalConfig, ClassicalFrontEnd};
use crate::error::{KeypointError, Result};
use crate::frame::Frame;
use crate::grid::CartesianGeometry;
use crate::learned::LearnedDetector;
use crate::loop_closure::{LoopCloser, LoopClosureConfig};
use crate::motion::ScanTiming;
use crate::pose::FitQuality;
use crate::register::{register_with_timing, Registration, RegistrationConfig, SweepMotion};

/// Settings of [`KeypointOdometry`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KeypointOdometryConfig {
    /// Cartesian image resolution, metres per pixel (classical front end). Default 0.25.
    pub resolution_m: f64,
    /// Cartesian image width, pixels (classical front end). Default 401 (+-50 m).
    pub width_px: usize,
    /// Reflector height relative to the antenna for the slant-range projection of the
    /// Cartesian images (either front end), metres
    /// (`radar_io::CartesianConfig::slant_height_m`). Default 0.
    pub slant_height_m: f64,
    /// Classical detector and descriptor settings.
    pub classical: ClassicalConfig,
    /// A keypoint ONNX model; when set, the learned front end replaces the classical one and
    /// the model's metadata fixes resolution and width. Default none.
    pub model: Option<PathBuf>,
    /// Keypoints kept per scan by the learned front end (highest score first). Default 400.
    pub learned_max_keypoints: usize,
    /// Matching, outlier rejection and acceptance settings; its `search_radii_m` are used
    /// for the first pair (no motion prior yet). Default: [`RegistrationConfig::default`]
    /// with a softmax temperature of 0.005 instead of 0.01: the broader softmax biased the
    /// yaw towards the turn on simulated drives (100 s, `SimConfig::quick(100, 3, 4)`,
    /// always turning right: yaw error +0.013 deg/frame at 0.01, +0.002 at 0.005, -0.006 at
    /// 0.003; drift 2.62 % / 1.30 deg/100 m at 0.01, 1.89 % / 0.81 at 0.005; seed 5: 1.74 % /
    /// 1.12 and 1.63 % / 0.98).
    pub registration: RegistrationConfig,
    /// Search radii (metres, coarse to fine) once a constant-velocity prior exists.
    /// Default [2.0, 1.0, 0.75, 0.75, 0.75, 0.75] (fine passes are cheap and let the soft
    /// matches converge).
    pub tracking_radii_m: Vec<f64>,
    /// Start each registration from the previous relative pose (constant velocity) instead
    /// of identity. Default true.
    pub constant_velocity_prior: bool,
    /// When a registration fails its quality checks, retry once from identity with this
    /// first search radius (metres). Default 8.0.
    pub retry_radius_m: f64,
    /// Compensate motion distortion with the row timestamps (constant velocity), so poses
    /// refer to the scans' mid-times. Default true.
    pub motion_compensation: bool,
    /// When the local search fails (a retry was needed: a rotation beyond its reach, e.g.
    /// a pivot) or has no motion prior yet (the first pair), also register the pair at any
    /// rotation (the loop-closure registration: Hough
    /// vote over the full yaw range, then the verified fit) before falling back to the
    /// motion prior. Default true (classical front end only).
    pub any_rotation_fallback: bool,
}

impl Default for KeypointOdometryConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.25,
            width_px: 401,
            slant_height_m: 0.0,
            classical: ClassicalConfig::default(),
            model: None,
            learned_max_keypoints: 400,
            registration: RegistrationConfig {
                temperature: 0.005,
                ..RegistrationConfig::default()
            },
            tracking_radii_m: vec![2.0, 1.0, 0.75, 0.75, 0.75, 0.75],
            constant_velocity_prior: true,
            retry_radius_m: 8.0,
            motion_compensation: true,
            any_rotation_fallback: true,
        }
    }
}

/// The front end in use.
#[derive(Debug)]
enum FrontEnd {
    Classical(ClassicalFrontEnd),
    Learned(LearnedDetector),
}

impl FrontEnd {
    fn geometry(&self, config: &KeypointOdometryConfig) -> CartesianGeometry {
        match self {
            FrontEnd::Classical(_) => CartesianGeometry {
                resolution_m: config.resolution_m,
                width_px: config.width_px,
            },
            FrontEnd::Learned(l) => l.geometry(),
        }
    }

    fn process(&self, image: &ndarray::Array2<f32>) -> Result<Frame> {
        match self {
            FrontEnd::Classical(c) => c.process(image),
            FrontEnd::Learned(l) => l.process(image),
        }
    }

    /// Gives a frame that is no longer needed back for reuse of its maps.
    fn recycle(&self, frame: Frame) {
        if let FrontEnd::Classical(c) = self {
            c.recycle(frame);
        }
    }
}

/// Counters of what happened so far.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OdometryStats {
    /// Scans processed.
    pub scans: usize,
    /// Registrations that needed the identity retry.
    pub retries: usize,
    /// Registrations that failed even after the retry: the motion prior was returned, with
    /// a large covariance.
    pub failures: usize,
    /// Registrations whose local search failed and whose pose came from the any-rotation
    /// registration (it failed the retry too, or explained more matches).
    pub recoveries: usize,
}

/// The previous scan, kept as the next registration's destination.
#[derive(Debug)]
struct Previous {
    frame: Frame,
    timing: Option<ScanTiming>,
    timestamp: TimestampUs,
    radar_timestamp: TimestampUs,
}

/// Keypoint odometry over a stream of scans.
#[derive(Debug)]
pub struct KeypointOdometry {
    config: KeypointOdometryConfig,
    front: FrontEnd,
    grid: Option<CartesianGrid>,
    /// The Cartesian image, reused every scan.
    image: ndarray::Array2<f32>,
    previous: Option<Previous>,
    velocity: Pose2,
    last_quality: Option<FitQuality>,
    stats: OdometryStats,
    /// The any-rotation registration (classical front end with the fallback on).
    closer: Option<LoopCloser>,
}

impl KeypointOdometry {
    /// Validates the configuration and loads the model when one is configured.
    pub fn new(config: KeypointOdometryConfig) -> Result<Self> {
        config.registration.validate()?;
        RegistrationConfig {
            search_radii_m: config.tracking_radii_m.clone(),
            ..config.registration.clone()
        }
        .validate()?;
        if !(config.retry_radius_m.is_finite() && config.retry_radius_m > 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "retry_radius_m must be positive, got {}",
                config.retry_radius_m
            )));
        }
        let front = match &config.model {
            Some(path) => FrontEnd::Learned(LearnedDetector::load(
                path,
                Some(config.learned_max_keypoints),
            )?),
            None => FrontEnd::Classical(ClassicalFrontEnd::new(
                CartesianGeometry {
                    resolution_m: config.resolution_m,
                    width_px: config.width_px,
                },
                config.classical.clone(),
            )?),
        };
        let closer = match (&front, config.any_rotation_fallback) {
            (FrontEnd::Classical(_), true) => Some(LoopCloser::new(LoopClosureConfig {
                resolution_m: config.resolution_m,
                width_px: config.width_px,
                slant_height_m: config.slant_height_m,
                classical: config.classical.clone(),
                ..LoopClosureConfig::default()
            })?),
            _ => None,
        };
        Ok(Self {
            closer,
            config,
            front,
            grid: None,
            image: ndarray::Array2::zeros((0, 0)),
            previous: None,
            velocity: Pose2::identity(),
            last_quality: None,
            stats: OdometryStats::default(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &KeypointOdometryConfig {
        &self.config
    }

    /// Quality of the last registration (`None` before the second scan).
    pub fn last_quality(&self) -> Option<FitQuality> {
        self.last_quality
    }

    /// Counters so far.
    pub fn stats(&self) -> OdometryStats {
        self.stats
    }

    /// Prepares a scan: Cartesian image (the sample map is rebuilt when the azimuth layout
    /// changes) and front end.
    pub fn frame(&mut self, scan: &PolarScan) -> Result<Frame> {
        let geometry = self.front.geometry(&self.config);
        if !self.grid.as_ref().is_some_and(|g| g.fits(scan)) {
            self.grid = Some(CartesianGrid::for_scan(
                geometry.cartesian_config(self.config.slant_height_m),
                scan,
            )?);
        }
        let grid = self.grid.as_ref().expect("grid just built");
        grid.convert_into(&scan.power, &mut self.image);
        self.front.process(&self.image)
    }

    /// Processes the next scan: `Ok(None)` for the first, then `T_{k-1,k}` with covariance.
    ///
    /// A registration that fails its quality checks is retried from identity with a wider
    /// search, then at any rotation (`any_rotation_fallback`); if that fails too, the
    /// motion prior is returned with a covariance of 1 m and
    /// 0.3 rad standard deviation (counted in [`stats`](Self::stats)).
    pub fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>> {
        scan.validate(std::path::Path::new("<keypoint odometry input>"))?;
        let frame = self.frame(scan)?;
        self.stats.scans += 1;
        let current = Previous {
            frame,
            timing: ScanTiming::of(scan).filter(|_| self.config.motion_compensation),
            timestamp: scan.mid_timestamp(),
            radar_timestamp: scan.first_timestamp(),
        };
        let Some(previous) = self.previous.replace(current) else {
            return Ok(None);
        };
        let current = self.previous.as_ref().expect("just stored");
        let tracking = self.config.constant_velocity_prior && self.stats.scans > 2;
        let prior = if tracking {
            self.velocity
        } else {
            Pose2::identity()
        };
        let tracking_cfg;
        let cfg = if tracking {
            tracking_cfg = RegistrationConfig {
                search_radii_m: self.config.tracking_radii_m.clone(),
                ..self.config.registration.clone()
            };
            &tracking_cfg
        } else {
            &self.config.registration
        };
        let timing =
            current
                .timing
                .as_ref()
                .zip(previous.timing.as_ref())
                .map(|(source, destination)| SweepMotion::Consecutive {
                    source,
                    destination,
                });
        let mut reg = register_with_timing(&current.frame, &previous.frame, &prior, cfg, timing)?;
        let retried = !reg.accepted;
        if retried {
            self.stats.retries += 1;
            let mut wide = self.config.registration.clone();
            wide.search_radii_m.insert(0, self.config.retry_radius_m);
            let retry = register_with_timing(
                &current.frame,
                &previous.frame,
                &Pose2::identity(),
                &wide,
                timing,
            )?;
            if retry.accepted || retry.quality.inlier_weight > reg.quality.inlier_weight {
                reg = retry;
            }
        }
        // the local search failed (a retry was needed), or had no motion prior to start from
        // (its small rotation is an assumption): the any-rotation registration wins when the
        // local one failed or when it explains more of the matches
        if retried || !tracking {
            if let Some(m) = self
                .closer
                .as_ref()
                .and_then(|c| {
                    c.register_frames(&previous.frame, &current.frame, None)
                        .ok()
                })
                .filter(|m| !reg.accepted || m.inlier_weight > reg.quality.inlier_weight)
            {
                self.stats.recoveries += 1;
                reg = Registration {
                    pose: m.pose,
                    covariance: m.covariance,
                    quality: FitQuality {
                        inliers: m.inliers,
                        inlier_weight: m.inlier_weight,
                        residual_m: m.residual_m,
                        ..reg.quality
                    },
                    accepted: true,
                };
            }
        }
        if !reg.accepted {
            self.stats.failures += 1;
            reg = Registration {
                pose: prior,
                covariance: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.09)),
                quality: reg.quality,
                accepted: false,
            };
        }
        self.last_quality = Some(reg.quality);
        self.velocity = reg.pose;
        self.front.recycle(previous.frame);
        Ok(Some(RelativePose {
            source_timestamp: current.timestamp,
            destination_timestamp: previous.timestamp,
            source_radar_timestamp: current.radar_timestamp,
            destination_radar_timestamp: previous.radar_timestamp,
            pose: reg.pose,
            covariance: Some(reg.covariance),
        }))
    }
}
