//! The writers behind the sinks, one per file, the run configuration, and the progress report.

pub mod foxglove;
pub mod loops;
pub mod metrics;
pub mod odometry_csv;
pub mod plot;
pub mod poses;
pub mod progress;
pub mod scan_image;
pub mod settings;
pub mod summary;
