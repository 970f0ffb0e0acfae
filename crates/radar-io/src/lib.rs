//! Oxford Radar RobotCar formats (and readers of the Boreas and MulRan layouts) and the
//! vocabulary every other crate uses.
//!
//! - [`PolarScan`]: one radar sweep decoded from (and encodable back to) the Oxford polar PNG.
//! - [`cartesian`]: polar -> Cartesian conversion with the official SDK's conventions.
//! - [`raster`]: `.npy` (float32) and 16-bit PNG files of Cartesian images.
//! - [`assembler`]: live input, scans assembled from the radar's azimuth packets one at a time.
//! - [`dataset`]: a dataset folder, scans in time order, streaming reads.
//! - [`formats`]: the Oxford, Boreas and MulRan layouts, their conventions and sources.
//! - [`layout`]: converts an Oxford-layout dataset into the Boreas or MulRan layout.
//! - [`gt`]: the `radar_odometry.csv` format (ground truth and our own odometry output).
//! - [`se2`]: SE(2) poses, relative poses with covariance, timestamps.
//!
//! Conventions (DESIGN.md section 2): sensor frame x forward, y right, z down; yaw positive
//! turns x towards y (a right turn); `T_a_b` is the pose of frame b in frame a; time is UNIX
//! microseconds as `i64`.

#![warn(missing_docs)]

pub mod assembler;
pub mod cartesian;
pub mod dataset;
pub mod error;
pub mod formats;
pub mod gt;
pub mod layout;
pub mod polar;
pub mod raster;
pub mod se2;
pub mod test_data;

pub use assembler::{packets, AssemblerConfig, AssemblyError, AzimuthPacket, ScanAssembler};
pub use cartesian::{CartesianConfig, CartesianGrid, PolarSample};
pub use dataset::{Dataset, Problem, ScanEntry, ScanStream, Severity, StreamOptions};
pub use error::{IoError, Result};
pub use formats::DatasetFormat;
pub use layout::{write_layout, LayoutOptions, LayoutSummary};
pub use polar::{PolarScan, DEFAULT_RANGE_RESOLUTION_M, ENCODER_SIZE, METADATA_COLUMNS};
pub use se2::{
    compose, mid_timestamp, path_length, pose_from_xyyaw, pose_to_xyyaw, Pose2, RelativePose,
    StampedPose, TimestampUs,
};
