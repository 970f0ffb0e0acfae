//! [`SlamConfig`]: every parameter of the pipeline, with documented defaults, read from one
//! TOML file. Unknown keys are rejected, naming the key.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::keyframes::KeyframeConfig;
use crate::loop_detection::LoopClosureConfig;
use crate::{Result, SlamError};

/// Which frame-to-frame odometry runs on the caller's thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdometryMethod {
    /// Dense Masking-by-Moving correlation (radar-odom). The default.
    Dense,
    /// Keypoint matching with weighted SVD (radar-keypoints).
    Keypoints,
}

/// The odometry front end and its own configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryConfig {
    /// `dense` or `keypoints`. Default `dense`.
    pub method: OdometryMethod,
    /// Dense odometry parameters (used when `method = "dense"`), see
    /// `radar_odom::DenseOdometryConfig` for each key and its default.
    pub dense: radar_odom::DenseOdometryConfig,
    /// Keypoint odometry parameters (used when `method = "keypoints"`), see
    /// `radar_keypoints::odometry::KeypointOdometryConfig`.
    pub keypoints: radar_keypoints::odometry::KeypointOdometryConfig,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        OdometryConfig {
            method: OdometryMethod::Dense,
            dense: Default::default(),
            keypoints: Default::default(),
        }
    }
}

/// Pose-graph parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseGraphConfig {
    /// Covariance eigenvalues are raised to at least this before inverting into information,
    /// m^2 / rad^2. Default 1e-8.
    pub covariance_floor: f64,
    /// Standard deviation of translation used for odometry without a covariance, metres per
    /// scan. Default 0.05.
    pub default_odometry_sigma_m: f64,
    /// Standard deviation of yaw used for odometry without a covariance, degrees per scan.
    /// Default 0.2.
    pub default_odometry_sigma_deg: f64,
    /// The optimiser (`[pose_graph.optimizer]`).
    pub optimizer: OptimizerSettings,
}

impl Default for PoseGraphConfig {
    fn default() -> Self {
        PoseGraphConfig {
            covariance_floor: 1e-8,
            default_odometry_sigma_m: 0.05,
            default_odometry_sigma_deg: 0.2,
            optimizer: Default::default(),
        }
    }
}

/// Robust kernel on loop-closure edges.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopKernel {
    /// Plain least squares.
    None,
    /// Cauchy with scale `kernel_scale` (whitened units).
    Cauchy,
    /// Huber with threshold `kernel_scale` (whitened units).
    Huber,
    /// Dynamic covariance scaling with `phi = kernel_scale` (chi2 units).
    Dcs,
}

/// The pose-graph optimiser's settings (a serialisable subset of
/// `radar_pose_graph::OptimizerConfig`; the rest keep that crate's defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerSettings {
    /// Maximum Levenberg-Marquardt iterations per optimisation. Default 30.
    pub max_iterations: usize,
    /// Stop when an iteration lowers the cost by less than this fraction. Default 1e-6.
    pub relative_tolerance: f64,
    /// Kernel on loop-closure edges: `none`, `cauchy`, `huber` or `dcs`. Default `none`: a
    /// kernel keeps the first closure after a long drift from pulling, and the chi-square check
    /// (`loop_closure.max_chi2`) then rejects it.
    pub loop_kernel: LoopKernel,
    /// Its scale (see [`LoopKernel`]). Default 3.0.
    pub kernel_scale: f64,
}

impl Default for OptimizerSettings {
    fn default() -> Self {
        OptimizerSettings {
            max_iterations: 30,
            relative_tolerance: 1e-6,
            loop_kernel: LoopKernel::None,
            kernel_scale: 3.0,
        }
    }
}

impl OptimizerSettings {
    /// The optimiser configuration these settings describe.
    pub fn to_optimizer_config(&self) -> radar_pose_graph::OptimizerConfig {
        use radar_pose_graph::RobustKernel;
        let s = self.kernel_scale;
        radar_pose_graph::OptimizerConfig {
            max_iterations: self.max_iterations,
            relative_tolerance: self.relative_tolerance,
            loop_closure_kernel: match self.loop_kernel {
                LoopKernel::None => RobustKernel::None,
                LoopKernel::Cauchy => RobustKernel::Cauchy { c: s },
                LoopKernel::Huber => RobustKernel::Huber { delta: s },
                LoopKernel::Dcs => RobustKernel::Dcs { phi: s },
            },
            ..Default::default()
        }
    }
}

impl PoseGraphConfig {
    /// The per-scan odometry covariance used when odometry gives none.
    pub fn default_odometry_covariance(&self) -> Matrix3<f64> {
        crate::pipeline::diagonal_covariance(
            self.default_odometry_sigma_m,
            self.default_odometry_sigma_deg.to_radians(),
        )
    }

    fn validate(&self) -> std::result::Result<(), String> {
        for (key, v) in [
            ("covariance_floor", self.covariance_floor),
            ("default_odometry_sigma_m", self.default_odometry_sigma_m),
            (
                "default_odometry_sigma_deg",
                self.default_odometry_sigma_deg,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("pose_graph.{key} must be > 0, got {v}"));
            }
        }
        let o = &self.optimizer;
        if o.max_iterations == 0 {
            return Err("pose_graph.optimizer.max_iterations must be >= 1".into());
        }
        if !(o.relative_tolerance.is_finite() && o.relative_tolerance >= 0.0) {
            return Err(format!(
                "pose_graph.optimizer.relative_tolerance must be >= 0, got {}",
                o.relative_tolerance
            ));
        }
        if !(o.kernel_scale.is_finite() && o.kernel_scale > 0.0) {
            return Err(format!(
                "pose_graph.optimizer.kernel_scale must be > 0, got {}",
                o.kernel_scale
            ));
        }
        Ok(())
    }
}

/// How background results reach the caller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThreadingConfig {
    /// Apply each keyframe's loop-closure/optimisation result exactly `result_delay_scans`
    /// scans after it, waiting if the background is late, so outputs never depend on thread
    /// timing. `false`: apply results when they arrive and never wait. Default true.
    pub deterministic: bool,
    /// Scans between a keyframe and the application of its result (deterministic mode).
    /// Default 8 (2 s at 4 Hz).
    pub result_delay_scans: usize,
    /// Keyframe scans waiting for loop detection at most; beyond it the caller waits
    /// (deterministic) or the keyframe's query is skipped (real-time). Default 16.
    pub loop_queue_capacity: usize,
}

impl Default for ThreadingConfig {
    fn default() -> Self {
        ThreadingConfig {
            deterministic: true,
            result_delay_scans: 8,
            loop_queue_capacity: 16,
        }
    }
}

/// Every parameter of the pipeline. `SlamConfig::default()` is the documented default; a TOML
/// file needs only the keys it changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SlamConfig {
    /// Frame-to-frame odometry (`[odometry]`, `[odometry.dense]`, `[odometry.keypoints]`).
    pub odometry: OdometryConfig,
    /// Keyframe selection (`[keyframes]`).
    pub keyframes: KeyframeConfig,
    /// Loop-closure detection and verification (`[loop_closure]`).
    pub loop_closure: LoopClosureConfig,
    /// Place recognition used for loop closure (`[place_recognition]`).
    pub place_recognition: crate::frontends::PlaceRecognitionConfig,
    /// Pose graph and optimiser (`[pose_graph]`, `[pose_graph.optimizer]`).
    pub pose_graph: PoseGraphConfig,
    /// Background threads (`[threading]`).
    pub threading: ThreadingConfig,
}

impl SlamConfig {
    /// Parses a TOML document; unknown keys and wrong types are errors naming the key.
    pub fn from_toml(text: &str) -> Result<Self> {
        let config: SlamConfig =
            toml::from_str(text).map_err(|e| SlamError::ConfigParse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML (every key, default or not).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| SlamError::Config(e.to_string()))
    }

    /// Checks value ranges, naming the offending key.
    pub fn validate(&self) -> Result<()> {
        self.keyframes.validate().map_err(SlamError::Config)?;
        self.loop_closure.validate().map_err(SlamError::Config)?;
        self.pose_graph.validate().map_err(SlamError::Config)?;
        self.place_recognition
            .validate()
            .map_err(SlamError::Config)?;
        if self.threading.loop_queue_capacity == 0 {
            return Err(SlamError::Config(
                "threading.loop_queue_capacity must be >= 1".into(),
            ));
        }
        Ok(())
    }
}
