//! The embeddable radar SLAM pipeline.
//!
//! [`Slam`] takes polar scans in time order and returns, for each, the odometry relative pose
//! with its covariance, the current optimised pose and the loop closures applied
//! ([`Update`]). Odometry (dense or keypoint) runs on the caller's thread; loop detection
//! (place embedding, index search excluding the recent past, registration at any rotation,
//! verification) and pose-graph optimisation run on background threads behind channels, so
//! `process` never runs an optimisation itself. [`Slam::finish`] drains the background work
//! and returns the final trajectory ([`SlamResult`]).
//!
//! Conventions (DESIGN.md section 2): x forward, y right, yaw positive turns x towards y;
//! `T_a_b` is the pose of b in a, metres and radians; the map frame is the first scan's frame;
//! covariances are over (x, y, yaw) of the relative pose.
//!
//! ```no_run
//! use radar_slam::{Slam, SlamConfig};
//! # fn scans() -> Vec<radar_io::PolarScan> { Vec::new() }
//! let mut slam = Slam::new(SlamConfig::default())?;
//! for scan in scans() {
//!     let update = slam.process(scan)?;
//!     println!("{} {:?}", update.radar_timestamp, update.pose);
//! }
//! let result = slam.finish()?;
//! println!("{} loop closures", result.loop_closures.len());
//! # Ok::<(), radar_slam::SlamError>(())
//! ```

#![warn(missing_docs)]

mod closure_support;
pub mod components;
pub mod config;
pub mod config_doc;
mod error;
pub mod frontends;
mod graph;
mod keyframes;
mod keypoint_frontend;
mod loop_detection;
mod messages;
mod pipeline;
mod place_index;
mod types;
pub mod uncertainty;

pub use components::{Odometry, PlaceDescription, PlaceRecognition, Registration};
pub use config::{
    LoopKernel, OdometryConfig, OdometryMethod, OptimizerSettings, PoseGraphConfig, SlamConfig,
    ThreadingConfig,
};
pub use config_doc::documented_default_toml;
pub use error::{Result, SlamError};
pub use frontends::{NoPlaceRecognition, PlaceRecognitionConfig, EMBEDDING_SECTORS};
pub use keyframes::KeyframeConfig;
pub use keypoint_frontend::{KeypointPlaces, SweptScan};
pub use loop_detection::LoopClosureConfig;
pub use pipeline::Slam;
pub use types::{LoopClosure, Rejection, SlamResult, SlamStats, Update};
