//! Zero-copy shared-memory publishing of SLAM poses over iceoryx2 (issue 8).
//!
//! - [`PosePublisher`]: `radar-slam run --publish <service>` sends every odometry pose and,
//!   after loop closures, the optimised ones ([`PoseKind`]). Publishing never blocks on
//!   subscribers; late joiners get a configurable history.
//! - [`PoseSubscriber`]: what `radar-slam listen <service>` and
//!   `crates/ipc/examples/subscriber.rs` use.
//! - [`PoseMessage`]: the `#[repr(C)]` message, iceoryx2 type name [`POSE_MESSAGE_TYPE`].
//! - [`ScanPublisher`] / [`ScanSubscriber`]: polar scans in ([`ScanMessage`], up to
//!   [`MAX_ROWS`] x [`MAX_BINS`]), for `radar-slam run --scans-from <service>`; a live
//!   source drops the oldest scans of a slow consumer, a replay ([`Overflow::Block`]) waits.
//!   [`ScanStream`] is the consuming side as an iterator that ends on the publisher's
//!   end-of-stream marker ([`StreamEnd`]) and counts dropped scans.
//!   [`replay::replay_dataset`] and `crates/ipc/examples/replay.rs` replay a dataset folder.
//! - `crates/ipc/examples/latency.rs` measures publish -> receive between two processes.
//!
//! Needs a writable `/dev/shm`. iceoryx2's "no config file" warning is silenced (a config file
//! is still honoured); `IOX2_LOG_LEVEL` sets its log level (default: warnings).

mod channel;
mod error;
mod message;
mod node;
mod pose;
pub mod replay;
mod scan;
mod stream;

pub use channel::{ChannelConfig, Overflow, ReceiveConfig};
pub use error::{IpcError, Result};
pub use message::{
    PoseKind, PoseMessage, FLAG_HAS_COVARIANCE, FLAG_LOCALISED, FRAME_ID_LEN, ODOMETRY_FRAME,
    OPTIMISED_FRAME, POSE_MESSAGE_TYPE, PRIOR_MAP_FRAME,
};
pub use node::unique_service_name;
pub use pose::{PosePublisher, PoseSubscriber};
pub use scan::{
    ScanEvent, ScanMessage, ScanPublisher, ScanSubscriber, FLAG_END_OF_STREAM, MAX_BINS, MAX_ROWS,
    SCAN_BUFFER, SCAN_MESSAGE_TYPE,
};
pub use stream::{ReceivedScan, ScanStream, ScanStreamConfig, StreamEnd, DEAD_NODE_CHECK};
