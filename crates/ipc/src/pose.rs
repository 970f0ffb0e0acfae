//! Pose publishing: what `radar-slam run --publish <service>` sends and `radar-slam listen`
//! prints.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use radar_io::se2::StampedPose;

use crate::channel::{ChannelConfig, ChannelPublisher, ChannelSubscriber, ReceiveConfig};
#[allow(unused_imports)] // IpcError: for the intra-doc links
use crate::error::{IpcError, Result};
use crate::message::{PoseKind, PoseMessage};

/// Publishes poses on one iceoryx2 service. `publish` never blocks: a subscriber that is
/// slow, stalled or killed loses its oldest buffered poses instead of slowing the publisher,
/// and subscribers that join late receive the newest `history` poses. `Send + Sync`.
///
/// ```no_run
/// # fn main() -> Result<(), radar_ipc::IpcError> {
/// use radar_ipc::{PoseKind, PosePublisher};
/// let publisher = PosePublisher::new("radar_slam/poses", 64)?;
/// let pose = radar_io::se2::StampedPose {
///     radar_timestamp: 1_547_131_046_353_776,
///     timestamp: 1_547_131_046_478_776,
///     pose: radar_io::se2::pose_from_xyyaw(1.0, 0.0, 0.01),
///     covariance: None,
/// };
/// let sequence = publisher.publish(PoseKind::Odometry, &pose)?;
/// assert_eq!(sequence, 0);
/// # Ok(()) }
/// ```
pub struct PosePublisher {
    channel: ChannelPublisher<PoseMessage>,
    next_sequence: AtomicU64,
}

impl PosePublisher {
    /// Creates (or opens) `service` keeping `history` poses for late joiners, with the other
    /// [`ChannelConfig`] defaults.
    ///
    /// # Errors
    /// [`IpcError::InvalidServiceName`], [`IpcError::Node`] (no writable `/dev/shm`),
    /// [`IpcError::Service`] (a service of that name with another message type, or another
    /// publisher already on it), [`IpcError::Port`].
    pub fn new(service: &str, history: usize) -> Result<Self> {
        Self::with_config(
            service,
            &ChannelConfig {
                history,
                ..ChannelConfig::default()
            },
        )
    }

    /// Creates (or opens) `service` with every channel setting given.
    ///
    /// # Errors
    /// As [`PosePublisher::new`].
    pub fn with_config(service: &str, config: &ChannelConfig) -> Result<Self> {
        Ok(Self {
            channel: ChannelPublisher::new(service, config)?,
            next_sequence: AtomicU64::new(0),
        })
    }

    /// Publishes `pose` as `kind` in the kind's default frame (`odom` for odometry, `map` for
    /// optimised poses); returns its sequence number.
    ///
    /// # Errors
    /// [`IpcError::Send`] when shared memory is exhausted (never because of a subscriber).
    pub fn publish(&self, kind: PoseKind, pose: &StampedPose) -> Result<u64> {
        self.publish_message(PoseMessage::new(kind, kind.default_frame(), pose)?)
    }

    /// Publishes a pose localised against a prior map ([`PoseKind::Localised`], frame
    /// [`crate::message::PRIOR_MAP_FRAME`]); `localised` sets [`crate::message::FLAG_LOCALISED`]
    /// (false: carried by odometry since the last map closure). Returns its sequence number.
    ///
    /// # Errors
    /// As [`PosePublisher::publish`].
    pub fn publish_localised(&self, pose: &StampedPose, localised: bool) -> Result<u64> {
        let kind = PoseKind::Localised;
        let mut message = PoseMessage::new(kind, kind.default_frame(), pose)?;
        if localised {
            message.flags |= crate::message::FLAG_LOCALISED;
        }
        self.publish_message(message)
    }

    /// Publishes a prepared message (any frame id); its `sequence` is overwritten with the
    /// publisher's next number, which is returned.
    ///
    /// # Errors
    /// As [`PosePublisher::publish`].
    pub fn publish_message(&self, mut message: PoseMessage) -> Result<u64> {
        let sequence = self.next_sequence.fetch_add(1, Ordering::Relaxed);
        message.sequence = sequence;
        self.channel.send(message)?;
        Ok(sequence)
    }

    /// Connects subscribers that joined since the last publish and delivers their history
    /// (publishing does this too).
    ///
    /// # Errors
    /// [`IpcError::Send`] when iceoryx2 fails to update its connections.
    pub fn update_connections(&self) -> Result<()> {
        self.channel.update_connections()
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.channel.subscribers()
    }

    /// The service name.
    pub fn service(&self) -> &str {
        self.channel.name()
    }
}

/// Receives poses from a [`PosePublisher`]'s service.
pub struct PoseSubscriber {
    channel: ChannelSubscriber<PoseMessage>,
}

impl PoseSubscriber {
    /// Connects to `service`, requesting all the history it keeps.
    ///
    /// # Errors
    /// [`IpcError::NoService`] when no publisher has created it yet (retry later);
    /// [`IpcError::Service`] when it carries another message type or version;
    /// [`IpcError::InvalidServiceName`], [`IpcError::Node`], [`IpcError::Port`].
    pub fn new(service: &str) -> Result<Self> {
        Self::with_config(service, &ReceiveConfig::default())
    }

    /// Connects with explicit history request and poll interval.
    ///
    /// # Errors
    /// As [`PoseSubscriber::new`].
    pub fn with_config(service: &str, config: &ReceiveConfig) -> Result<Self> {
        Ok(Self {
            channel: ChannelSubscriber::new(service, config)?,
        })
    }

    /// The next buffered pose, if any; never waits.
    ///
    /// # Errors
    /// [`IpcError::Receive`] when the connection is broken.
    pub fn try_recv(&self) -> Result<Option<PoseMessage>> {
        self.channel.try_recv()
    }

    /// The next pose, waiting up to `timeout` (`Ok(None)` when none came).
    ///
    /// # Errors
    /// As [`PoseSubscriber::try_recv`].
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<PoseMessage>> {
        self.channel.recv_timeout(timeout)
    }

    /// Whether a publisher is still connected to the service.
    pub fn publisher_connected(&self) -> bool {
        self.channel.publishers() > 0
    }

    /// The service name.
    pub fn service(&self) -> &str {
        self.channel.name()
    }
}

impl std::fmt::Debug for PosePublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PosePublisher")
            .field("service", &self.service())
            .finish_non_exhaustive()
    }
}

impl std::fmt::Debug for PoseSubscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseSubscriber")
            .field("service", &self.service())
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_io::se2::pose_from_xyyaw;
    use std::time::Instant;

    fn unique(test: &str) -> String {
        crate::unique_service_name(&format!("radar_slam/unit/{test}"))
    }

    fn pose(k: i64) -> StampedPose {
        StampedPose {
            radar_timestamp: 1_000_000 + 250_000 * k,
            timestamp: 1_125_000 + 250_000 * k,
            pose: pose_from_xyyaw(k as f64, -0.5 * k as f64, 0.001 * k as f64),
            covariance: None,
        }
    }

    #[test]
    fn ports_can_move_between_threads() {
        fn check<T: Send + Sync>() {}
        check::<PosePublisher>();
        check::<PoseSubscriber>();
    }

    #[test]
    fn poses_arrive_in_order_with_their_values() {
        let service = unique("order");
        let publisher = PosePublisher::new(&service, 4).unwrap();
        let subscriber = PoseSubscriber::new(&service).unwrap();
        assert!(subscriber.publisher_connected());
        for k in 0..20 {
            assert_eq!(
                publisher.publish(PoseKind::Odometry, &pose(k)).unwrap(),
                k as u64
            );
        }
        assert_eq!(publisher.subscribers(), 1);
        for k in 0..20 {
            let m = subscriber
                .recv_timeout(Duration::from_secs(1))
                .unwrap()
                .unwrap();
            assert_eq!(m.sequence, k as u64);
            assert_eq!(m.radar_timestamp, pose(k).radar_timestamp);
            assert_eq!((m.x, m.y), (k as f64, -0.5 * k as f64));
            assert_eq!(m.frame_id(), "odom");
        }
        assert_eq!(subscriber.try_recv().unwrap(), None);
    }

    #[test]
    fn localised_poses_carry_the_prior_map_frame_and_the_localised_flag() {
        let service = unique("localised");
        let publisher = PosePublisher::new(&service, 4).unwrap();
        let subscriber = PoseSubscriber::new(&service).unwrap();
        let mut anchored = pose(3);
        anchored.covariance = Some(nalgebra::Matrix3::from_diagonal_element(0.01));
        publisher.publish_localised(&anchored, true).unwrap();
        publisher.publish_localised(&pose(4), false).unwrap();
        let a = subscriber
            .recv_timeout(Duration::from_secs(1))
            .unwrap()
            .unwrap();
        let b = subscriber
            .recv_timeout(Duration::from_secs(1))
            .unwrap()
            .unwrap();
        for m in [&a, &b] {
            assert_eq!(m.pose_kind().unwrap(), PoseKind::Localised);
            assert_eq!(m.frame_id(), crate::message::PRIOR_MAP_FRAME);
        }
        assert!(a.localised() && !b.localised());
        assert_eq!(a.covariance(), anchored.covariance);
        assert_eq!((b.x, b.y), (4.0, -2.0));
        assert_eq!(b.covariance(), None);
    }

    #[test]
    fn late_joiner_gets_the_newest_history() {
        let service = unique("history");
        let publisher = PosePublisher::new(&service, 3).unwrap();
        for k in 0..10 {
            publisher.publish(PoseKind::Optimised, &pose(k)).unwrap();
        }
        let subscriber = PoseSubscriber::new(&service).unwrap();
        publisher.update_connections().unwrap();
        let got: Vec<u64> = std::iter::from_fn(|| subscriber.try_recv().unwrap())
            .map(|m| m.sequence)
            .collect();
        assert_eq!(got, vec![7, 8, 9]);
    }

    #[test]
    fn a_subscriber_that_never_reads_does_not_slow_the_publisher() {
        let service = unique("stalled");
        let config = ChannelConfig {
            history: 0,
            subscriber_buffer: 16,
            max_subscribers: 2,
            ..ChannelConfig::default()
        };
        let publisher = PosePublisher::with_config(&service, &config).unwrap();
        let stalled = PoseSubscriber::new(&service).unwrap();
        let start = Instant::now();
        for k in 0..5000 {
            publisher.publish(PoseKind::Odometry, &pose(k)).unwrap();
        }
        let per_pose = start.elapsed() / 5000;
        assert!(
            per_pose < Duration::from_micros(200),
            "{per_pose:?} per pose"
        );
        // The stalled subscriber kept only the newest 16.
        let first = stalled.try_recv().unwrap().unwrap();
        assert_eq!(first.sequence, 5000 - 16);
    }

    #[test]
    fn subscribing_before_the_publisher_exists_is_a_clear_error() {
        let service = unique("absent");
        let err = PoseSubscriber::new(&service).unwrap_err();
        assert!(matches!(err, IpcError::NoService { .. }), "{err}");
        assert!(err.to_string().contains(&service));
        let bad = PosePublisher::new("", 1).unwrap_err();
        assert!(matches!(bad, IpcError::InvalidServiceName { .. }), "{bad}");
    }
}
