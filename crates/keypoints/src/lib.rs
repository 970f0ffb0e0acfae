//! Radar keypoints, weighted SVD and place embeddings (Under the Radar, thesis chapter 7).
//!
//! Pipeline: a polar scan becomes a Cartesian image ([`grid`]); a front end
//! ([`classical`] needs no model, [`learned`] post-processes a keypoint network's outputs)
//! turns it into a [`Frame`]: dense L2-normalised descriptors and scores plus ~400 sparse
//! keypoints. Two frames are registered by soft descriptor matching ([`matching`],
//! Algorithm 1) and robust weighted SVD ([`pose`], Algorithm 2 + RANSAC/IRLS) in
//! [`register`]; [`odometry`] chains that into `T_{k-1,k}` relative poses.
//! [`place`] gives one global embedding per scan for loop-closure search, and
//! [`loop_closure::register_any_rotation`] verifies a candidate at any relative rotation.
//!
//! Frames and conventions (DESIGN.md section 2): x forward, y right; yaw positive turns x
//! towards y; `T_a_b` is the pose of b in a; metres and radians.

#![deny(missing_docs)]

pub mod classical;
pub mod error;
pub mod filters;
pub mod frame;
pub mod grid;
pub mod learned;
pub mod loop_closure;
pub mod matching;
pub mod motion;
pub mod odometry;
pub mod place;
pub mod pose;
pub mod register;

pub use classical::{ClassicalConfig, ClassicalFrontEnd};
pub use error::{KeypointError, Result};
pub use frame::{Frame, Keypoints};
pub use grid::CartesianGeometry;
pub use learned::{postprocess, LearnedDetector};
pub use loop_closure::{register_any_rotation, LoopCloser, LoopClosureConfig, Match};
pub use matching::{soft_matches, SearchRegion, SoftMatch};
pub use odometry::{KeypointOdometry, KeypointOdometryConfig, OdometryStats};
pub use place::{max_pooled_embedding, place_embedding, RingSectorConfig, RingSectorDescriptor};
pub use pose::{robust_fit, robust_fit_from, weighted_kabsch, FitQuality, RobustConfig};
pub use register::{register, register_with_timing, Registration, RegistrationConfig, SweepMotion};
