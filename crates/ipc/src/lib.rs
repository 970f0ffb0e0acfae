//! Zero-copy shared-memory publishing of SLAM poses over iceoryx2 (issue 8).
//!
//! - [`PosePublisher`]: `radar-slam run --publish <service>` sends every odometry pose and,
//!   after loop closures, the optimised ones ([`PoseKind`]). Publishing never blocks on
//!   subscribers; late joiners get a configurable history.
//! - [`PoseSubscriber`]: what `radar-slam listen <service>` and
//!   `crates/ipc/examples/subscriber.rs` use.
//! - [`PoseMessage`]: the `#[repr(C)]` message, iceoryx2 type name [`POSE_MESSAGE_TYPE`].
//!
//! Needs a writable `/dev/shm`. iceoryx2's "no config file" warning is silenced (a config file
//! is still honoured); `IOX2_LOG_LEVEL` sets its log level (default: warnings).

mod channel;
mod error;
mod message;
mod node;
mod pose;

pub use channel::{ChannelConfig, ReceiveConfig};
pub use error::{IpcError, Result};
pub use message::{
    PoseKind, PoseMessage, FLAG_HAS_COVARIANCE, FRAME_ID_LEN, ODOMETRY_FRAME, OPTIMISED_FRAME,
    POSE_MESSAGE_TYPE,
};
pub use pose::{PosePublisher, PoseSubscriber};
