//! The pose message as it lies in shared memory.

use iceoryx2::prelude::*;
use nalgebra::Matrix3;
use radar_io::se2::{pose_from_xyyaw, pose_to_xyyaw, Pose2, StampedPose};
use radar_io::TimestampUs;

use crate::error::{IpcError, Result};

/// The iceoryx2 type name of [`PoseMessage`]; bump the version whenever the layout changes, so
/// old and new programs refuse each other instead of misreading memory.
pub const POSE_MESSAGE_TYPE: &str = "radar_slam::PoseMessage/v1";

/// Bytes available for the frame id (UTF-8, NUL padded).
pub const FRAME_ID_LEN: usize = 32;

/// Frame id of odometry poses by default: the odometry origin (the first scan's sensor frame).
pub const ODOMETRY_FRAME: &str = "odom";

/// Frame id of optimised poses by default: the map frame of the pose graph.
pub const OPTIMISED_FRAME: &str = "map";

/// Frame id of poses localised against a prior map by default (`run --map`): the prior map's
/// frame, the frame of its first session's first scan.
pub const PRIOR_MAP_FRAME: &str = "prior_map";

/// Which estimate a pose message carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseKind {
    /// Dead-reckoned odometry, `T_odom_k`, published once per scan.
    Odometry,
    /// Pose-graph optimised, `T_map_k`; after a loop closure every corrected pose is
    /// published again with this kind, so consumers can update earlier scans.
    Optimised,
    /// Localised against a prior map (`radar-slam run --map`), `T_priormap_k` in the prior
    /// map's frame, once per scan that has a map pose; [`FLAG_LOCALISED`] says whether it is
    /// anchored to the map (a fix and a recent map closure) or carried by odometry since.
    Localised,
}

impl PoseKind {
    /// The wire code (`PoseMessage::kind`): 0 odometry, 1 optimised, 2 localised.
    pub fn code(self) -> u32 {
        match self {
            Self::Odometry => 0,
            Self::Optimised => 1,
            Self::Localised => 2,
        }
    }

    /// The kind for a wire code.
    ///
    /// # Errors
    /// [`IpcError::Malformed`] for a code other than 0, 1 or 2.
    pub fn from_code(code: u32) -> Result<Self> {
        match code {
            0 => Ok(Self::Odometry),
            1 => Ok(Self::Optimised),
            2 => Ok(Self::Localised),
            other => Err(IpcError::Malformed {
                reason: format!(
                    "pose kind {other} (expected 0 odometry, 1 optimised or 2 localised)"
                ),
            }),
        }
    }

    /// Lower-case name (`odometry`, `optimised`, `localised`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Odometry => "odometry",
            Self::Optimised => "optimised",
            Self::Localised => "localised",
        }
    }

    /// The default frame id for this kind ([`ODOMETRY_FRAME`], [`OPTIMISED_FRAME`] or
    /// [`PRIOR_MAP_FRAME`]).
    pub fn default_frame(self) -> &'static str {
        match self {
            Self::Odometry => ODOMETRY_FRAME,
            Self::Optimised => OPTIMISED_FRAME,
            Self::Localised => PRIOR_MAP_FRAME,
        }
    }
}

/// `flags` bit: the covariance is known.
pub const FLAG_HAS_COVARIANCE: u32 = 1;

/// `flags` bit of a [`PoseKind::Localised`] pose: anchored to the prior map (a fix and a map
/// closure within the localiser's `lost_after_m`); clear = odometry only since.
pub const FLAG_LOCALISED: u32 = 2;

/// One pose of the sensor (scan k) in frame `frame_id`, as it lies in shared memory
/// (`#[repr(C)]`, 160 bytes, no padding, native endianness; zero-copy).
///
/// Layout, in order (byte offsets): `sequence` u64 (0), `radar_timestamp` i64 (8),
/// `timestamp` i64 (16), `x` f64 (24), `y` f64 (32), `yaw` f64 (40), `covariance` 9 x f64
/// (48), `kind` u32 (120), `flags` u32 (124), `frame_id` 32 x u8 (128). Other languages
/// declare the same struct (see `crates/ipc/examples/listen.py`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("radar_slam::PoseMessage/v1")]
pub struct PoseMessage {
    /// Publisher sequence number: 0 for the first message of a publisher, +1 per message.
    /// A gap means the subscriber's buffer overflowed and messages were dropped for it.
    pub sequence: u64,
    /// First-row timestamp of the scan (its PNG name), UNIX microseconds.
    pub radar_timestamp: TimestampUs,
    /// Scan mid-time, `ceil((first_row + last_row) / 2)`, UNIX microseconds.
    pub timestamp: TimestampUs,
    /// Position of the sensor along the frame's x axis (forward at the origin), metres.
    pub x: f64,
    /// Position along the frame's y axis (right), metres.
    pub y: f64,
    /// Heading, radians; positive turns x towards y (a right turn).
    pub yaw: f64,
    /// Row-major 3x3 covariance of (x, y, yaw) in metres and radians; zeros when unknown
    /// (see `flags`).
    pub covariance: [f64; 9],
    /// [`PoseKind::code`]: 0 odometry, 1 optimised, 2 localised against a prior map.
    pub kind: u32,
    /// Bit set; [`FLAG_HAS_COVARIANCE`] when `covariance` holds a real value,
    /// [`FLAG_LOCALISED`] when a localised pose is anchored to the prior map.
    pub flags: u32,
    /// Frame the pose is expressed in (`odom`, `map`, `prior_map`, ...), UTF-8, NUL padded.
    pub frame_id: [u8; FRAME_ID_LEN],
}

const _: () = assert!(std::mem::size_of::<PoseMessage>() == 160);

impl PoseMessage {
    /// A message for `pose` (scan k in `frame_id`); `sequence` is set by the publisher.
    ///
    /// # Errors
    /// [`IpcError::TooLarge`] when `frame_id` is longer than [`FRAME_ID_LEN`] bytes or
    /// contains NUL.
    pub fn new(kind: PoseKind, frame_id: &str, pose: &StampedPose) -> Result<Self> {
        let [x, y, yaw] = pose_to_xyyaw(&pose.pose);
        let mut covariance = [0.0; 9];
        let mut flags = 0;
        if let Some(c) = &pose.covariance {
            for r in 0..3 {
                for k in 0..3 {
                    covariance[r * 3 + k] = c[(r, k)];
                }
            }
            flags |= FLAG_HAS_COVARIANCE;
        }
        Ok(Self {
            sequence: 0,
            radar_timestamp: pose.radar_timestamp,
            timestamp: pose.timestamp,
            x,
            y,
            yaw,
            covariance,
            kind: kind.code(),
            flags,
            frame_id: encode_frame_id(frame_id)?,
        })
    }

    /// The kind of estimate.
    ///
    /// # Errors
    /// [`IpcError::Malformed`] for an unknown kind code.
    pub fn pose_kind(&self) -> Result<PoseKind> {
        PoseKind::from_code(self.kind)
    }

    /// Whether [`FLAG_LOCALISED`] is set (a [`PoseKind::Localised`] pose anchored to the map).
    pub fn localised(&self) -> bool {
        self.flags & FLAG_LOCALISED != 0
    }

    /// The frame id as text (up to the first NUL; invalid UTF-8 is replaced).
    pub fn frame_id(&self) -> String {
        let end = self
            .frame_id
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(FRAME_ID_LEN);
        String::from_utf8_lossy(&self.frame_id[..end]).into_owned()
    }

    /// The pose as `T_frame_sensor`.
    pub fn pose(&self) -> Pose2 {
        pose_from_xyyaw(self.x, self.y, self.yaw)
    }

    /// The covariance of (x, y, yaw), when known.
    pub fn covariance(&self) -> Option<Matrix3<f64>> {
        (self.flags & FLAG_HAS_COVARIANCE != 0).then(|| Matrix3::from_row_slice(&self.covariance))
    }

    /// Back to the radar-io vocabulary type.
    pub fn stamped_pose(&self) -> StampedPose {
        StampedPose {
            radar_timestamp: self.radar_timestamp,
            timestamp: self.timestamp,
            pose: self.pose(),
            covariance: self.covariance(),
        }
    }
}

/// `frame_id` as a NUL-padded fixed array.
fn encode_frame_id(frame_id: &str) -> Result<[u8; FRAME_ID_LEN]> {
    let bytes = frame_id.as_bytes();
    if bytes.len() > FRAME_ID_LEN || bytes.contains(&0) {
        return Err(IpcError::TooLarge {
            service: String::new(),
            reason: format!(
                "frame id {frame_id:?} must be at most {FRAME_ID_LEN} bytes without NUL"
            ),
        });
    }
    let mut out = [0u8; FRAME_ID_LEN];
    out[..bytes.len()].copy_from_slice(bytes);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamped() -> StampedPose {
        StampedPose {
            radar_timestamp: 1_547_131_046_353_776,
            timestamp: 1_547_131_046_478_776,
            pose: pose_from_xyyaw(1.5, -2.25, 0.3),
            covariance: Some(Matrix3::new(1.0, 0.1, 0.2, 0.1, 2.0, 0.3, 0.2, 0.3, 3.0)),
        }
    }

    #[test]
    fn round_trips_every_field() {
        let message = PoseMessage::new(PoseKind::Optimised, "map", &stamped()).unwrap();
        assert_eq!(message.pose_kind().unwrap(), PoseKind::Optimised);
        assert_eq!(message.frame_id(), "map");
        let back = message.stamped_pose();
        let original = stamped();
        assert_eq!(back.radar_timestamp, original.radar_timestamp);
        assert_eq!(back.timestamp, original.timestamp);
        assert!((back.pose.translation.vector - original.pose.translation.vector).norm() < 1e-12);
        assert!((back.pose.rotation.angle() - 0.3).abs() < 1e-12);
        assert_eq!(back.covariance, original.covariance);
        assert_eq!(message.covariance[1], 0.1); // row-major (0, 1)
        assert_eq!(message.covariance[5], 0.3); // (1, 2)
    }

    #[test]
    fn missing_covariance_is_flagged() {
        let mut pose = stamped();
        pose.covariance = None;
        let message = PoseMessage::new(PoseKind::Odometry, "odom", &pose).unwrap();
        assert_eq!(message.flags & FLAG_HAS_COVARIANCE, 0);
        assert_eq!(message.covariance(), None);
    }

    #[test]
    fn frame_id_limits_and_unknown_kinds_are_errors() {
        let long = "x".repeat(FRAME_ID_LEN + 1);
        assert!(PoseMessage::new(PoseKind::Odometry, &long, &stamped()).is_err());
        let exact = "y".repeat(FRAME_ID_LEN);
        let message = PoseMessage::new(PoseKind::Odometry, &exact, &stamped()).unwrap();
        assert_eq!(message.frame_id(), exact);
        let mut bad = message;
        bad.kind = 7;
        assert!(bad
            .pose_kind()
            .unwrap_err()
            .to_string()
            .contains("pose kind 7"));
    }

    #[test]
    fn layout_is_as_documented() {
        assert_eq!(std::mem::offset_of!(PoseMessage, covariance), 48);
        assert_eq!(std::mem::offset_of!(PoseMessage, kind), 120);
        assert_eq!(std::mem::offset_of!(PoseMessage, frame_id), 128);
        assert_eq!(
            unsafe { <PoseMessage as ZeroCopySend>::type_name() },
            POSE_MESSAGE_TYPE
        );
    }
}
