//! Radar maps that outlive a drive (issue 16): save a session's keyframes into a map, localise
//! against it on another day, merge sessions.
//!
//! - [`Map`] ([`store`]): sessions, keyframes (map-frame pose, timestamps, place embedding,
//!   compact polar scan for registration) and pose-graph edges with information, in one
//!   SQLite file with a versioned schema, saved atomically ([`Map::save`], [`Map::load`]).
//! - [`SessionRecorder`] ([`build`]): watches a [`radar_slam::Slam`] run and turns its
//!   keyframes, odometry and loop closures into [`SessionData`] for [`Map::add_session`].
//! - [`Localiser`] ([`localise`]): from the first scan with no initial guess, place
//!   recognition against the map's embeddings, verification at any rotation, false-fix
//!   guards, then tracking with odometry and map closures: [`MapPose`] per scan.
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
pub mod session;
pub mod store;

pub use build::{InterSessionClosure, MergeReport, SessionData, SessionRecorder};
pub use error::{MapError, Result};
pub use evaluate::{evaluate, LocalisationMetrics};
pub use localise::{LocalisationConfig, LocalisationStats, Localiser, MapClosure, MapPose};
pub use session::{backfill, localise_session, map_session};
pub use store::{EdgeKind, Keyframe, Map, MapEdge, MapSummary, Session, SCHEMA_VERSION};
