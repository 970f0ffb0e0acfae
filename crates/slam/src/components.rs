//! The two front ends the pipeline drives: frame-to-frame odometry and place recognition.
//!
//! [`crate::Slam::new`] builds them from the configuration; [`crate::Slam::with_components`]
//! accepts any implementation (for instance a vehicle's own odometry).

use nalgebra::Matrix3;
use radar_io::{PolarScan, Pose2, RelativePose};

use crate::Result;

/// Frame-to-frame radar odometry.
pub trait Odometry: Send {
    /// Registers `scan` against the previous one. The first scan returns `Ok(None)`; every
    /// later one `T_{k-1,k}` with covariance in the gt convention (DESIGN.md section 2).
    fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>>;

    /// Keypoints of the last processed scan, in its sensor frame (x forward, y right,
    /// metres), with a weight each; empty when the method has none (dense odometry).
    fn keypoints(&self) -> Vec<([f64; 2], f32)> {
        Vec::new()
    }

    /// Health of the last processed scan's estimate (radar-odom's verdict and reason);
    /// `None` when the method does not judge its estimates (then taken as `ok`).
    fn health(&self) -> Option<radar_odom::FrameHealth> {
        None
    }
}

/// A keyframe's description for loop closure.
pub struct PlaceDescription<P> {
    /// L2-normalised place embedding (compared by cosine similarity).
    pub embedding: Vec<f32>,
    /// What [`PlaceRecognition::register`] needs later (kept for every keyframe: keep it small).
    pub place: P,
}

/// A metric registration between two keyframes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// `T_candidate_query`: the query's pose in the candidate's frame, metres and radians.
    pub pose: Pose2,
    /// Covariance of the pose's (x, y, yaw).
    pub covariance: Matrix3<f64>,
    /// Summed inlier weight.
    pub inlier_weight: f64,
    /// RMS residual over inliers, metres.
    pub residual_m: f64,
}

/// Place recognition and metric registration at any rotation. Runs on the loop-detection
/// thread; calls come in keyframe order.
pub trait PlaceRecognition: Send + 'static {
    /// What is kept per keyframe for registration.
    type Place: Send + 'static;

    /// Describes a keyframe scan; `twist` is the body twist it was swept at, `(vx, vy,
    /// omega)` in m/s, m/s, rad/s, sensor frame (from the odometry; zeros when unknown), so
    /// that a registration can undo each scan's motion distortion.
    fn describe(
        &mut self,
        scan: &PolarScan,
        twist: [f64; 3],
    ) -> Result<PlaceDescription<Self::Place>>;

    /// Registers `query` against an earlier `candidate`, at any relative rotation. `Ok(None)`
    /// when no registration could be found at all.
    fn register(
        &mut self,
        query: &Self::Place,
        candidate: &Self::Place,
    ) -> Result<Option<Registration>>;
}
