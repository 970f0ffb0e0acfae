//! One radar-slam run as a library type: a [`ScanSource`] feeds the pipeline
//! ([`radar_slam::Slam`]) and every update goes to [`Sink`]s, with progress, interruption
//! and the skip policy of `radar-slam run`, ending in `summary.json`. The CLI's `run` and
//! `demo`, the Python package and the map work use it.
//!
//! ```text
//! FolderSource / (CLI) iceoryx2 stream / your ScanSource
//!     -> Session (Slam, skip policy, progress, stop flag)
//!     -> sinks: odometry.csv, poses*, loop_closures.csv, run.mcap, trajectory.png,
//!               (CLI) pose publisher, your Sink
//!     -> summary.json, RunOutcome
//! ```
//!
//! [`odometry::run_odometry`] is the odometry-only loop of `radar-slam odometry` (one front
//! end, `odometry.csv` written row by row).
//!
//! Add an output by implementing [`Sink`] and passing it to [`SessionBuilder::sink`]; pass a
//! prepared pipeline (e.g. with a prior map) with [`SessionBuilder::slam`].

pub mod error;
pub mod evaluation;
pub mod odometry;
pub mod output;
pub mod session;
pub mod simulate;
pub mod sink;
pub mod sinks;
pub mod source;

pub use error::{Result, SessionError};
pub use odometry::{run_odometry, FrontEnd, OdometryMethod, OdometryReport};
pub use output::settings::{OutputConfig, RunConfig};
pub use output::summary::Summary;
pub use session::{RunOutcome, Session, SessionBuilder, SinkFactory};
pub use sink::{FinishEvent, ScanEvent, Sink, SinkOutcome};
pub use source::{FolderSource, ScanSource, SourceEnd, SourceFailed, SourceItem};
