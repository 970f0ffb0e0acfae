//! Radar maps that outlive a drive (issue 16): save a session's keyframes into a map, localise
//! against it on another day, merge sessions.
//!
//! - [`Map`] ([`store`]): sessions, keyframes (map-frame pose, timestamps, place embedding,
//!   compact polar scan for registration) and pose-graph edges with information, in one
//!   SQLite file with a versioned schema, saved atomically ([`Map::save`], [`Map::load`]).
//! - [`SessionRecorder`] ([`build`]): watches a [`radar_slam::Slam`] run and turns its
//!   keyframes, odometry and loop closures into [`SessionData`] for [`Map::add_session`].
//! - [`Map::merge_session`] ([`build`], [`optimise`]): a localised session merged into the
//!   map (thinning, inter-session edges) and the multi-session pose graph re-optimised.
//! - [`Localiser`] ([`localise`]): from the first scan with no initial guess, place
//!   recognition against the map's embeddings, verification at any rotation, false-fix
//!   guards, then tracking with odometry and map closures: [`MapPose`] per scan.
//! - [`MapSlam`] ([`session`]): the embeddable pipeline built with a prior map (map-frame
//!   pose per scan; optionally merging the drive into the map at the end).
//! - [`export`]: keyframe CSV and the map picture.
//!
//! Conventions (DESIGN.md sections 2 and 2c): x forward, y right, yaw positive = right turn;
//! `T_a_b` is the pose of b in a; the map frame is the frame of the first session's first
//! scan; metres, radians, UNIX microseconds.

#![warn(missing_docs)]

pub mod build;
mod error;
pub mod evaluate;
pub mod export;
pub mod localise;
pub mod optimise;
pub mod session;
pub mod store;

pub use build::{
    InterSessionClosure, MergeConfig, MergeReport, SessionData, SessionMerger, SessionRecorder,
};
pub use error::{MapError, Result};
pub use evaluate::{evaluate, LocalisationMetrics};
pub use localise::{LocalisationConfig, LocalisationStats, Localiser, MapClosure, MapPose};
pub use optimise::{OptimiseConfig, OptimiseReport};
pub use session::{
    backfill, localise_session, map_session, update_map, MapSlam, MapSlamResult, MapUpdate,
    UpdatedMap,
};
pub use store::{
    EdgeKind, Keyframe, KeyframeScan, Map, MapEdge, MapSummary, Session, SCHEMA_VERSION,
};
