//! Typed errors of the pipeline.

/// Everything that can go wrong building or running the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum SlamError {
    /// The configuration is inconsistent (the message names the key and what is wrong).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A configuration file could not be parsed (unknown key, wrong type...).
    #[error("configuration: {0}")]
    ConfigParse(String),
    /// The odometry front end failed on a scan.
    #[error("odometry: {0}")]
    Odometry(String),
    /// Place recognition or loop-closure registration failed.
    #[error("loop closure: {0}")]
    LoopClosure(String),
    /// Pose-graph optimisation failed.
    #[error("pose graph: {0}")]
    PoseGraph(String),
    /// A scan does not fit the stream (e.g. timestamps going backwards).
    #[error("scan rejected: {0}")]
    BadScan(String),
    /// A background thread stopped unexpectedly (it panicked or its channel closed).
    #[error("background worker stopped: {0}")]
    Worker(String),
    /// `process` was called after `finish`.
    #[error("the pipeline has already finished")]
    Finished,
}

/// Result alias for this crate.
pub type Result<T, E = SlamError> = std::result::Result<T, E>;
