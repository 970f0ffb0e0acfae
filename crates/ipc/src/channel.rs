//! A typed, non-blocking publish-subscribe channel over iceoryx2: what pose and scan
//! publishing share. Messages are fixed-size `#[repr(C)]` values copied once into shared
//! memory by the publisher and read in place by subscribers.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{BackpressureStrategy, Node, ZeroCopySend};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;

use crate::error::{IpcError, Result};
use crate::node::{create_node, service_name, Flavour};

/// What happens when a subscriber's buffer is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Overflow {
    /// The subscriber loses its oldest message; the publisher never waits (the default, for
    /// poses and live sensors).
    #[default]
    DropOldest,
    /// The publisher waits until every subscriber has room (for replaying a recording as fast
    /// as the consumer goes: nothing is dropped, the slowest subscriber sets the pace; a
    /// subscriber that stops reading without exiting stalls the publisher).
    Block,
}

/// How a publisher creates its service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelConfig {
    /// Messages kept for subscribers that connect later (late joiners receive up to this
    /// many of the newest). Default 64.
    pub history: usize,
    /// Messages a subscriber buffers before the oldest is overwritten (never blocking the
    /// publisher). At least `history`. Default 256.
    pub subscriber_buffer: usize,
    /// Subscribers that can be connected at once. Default 8.
    pub max_subscribers: usize,
    /// Full-buffer policy. Default [`Overflow::DropOldest`].
    pub overflow: Overflow,
}

impl Default for ChannelConfig {
    fn default() -> Self {
        Self {
            history: 64,
            subscriber_buffer: 256,
            max_subscribers: 8,
            overflow: Overflow::DropOldest,
        }
    }
}

/// Message types whose all-zero bit pattern is a valid value (integers, floats, byte
/// arrays), so a shared-memory sample can be zeroed and then filled in place.
///
/// # Safety
/// Every field must accept all-zero bytes.
pub(crate) unsafe trait ZeroValid {}

/// The sending end. Dropping it removes the service once no subscriber holds it.
pub(crate) struct ChannelPublisher<M: Debug + ZeroCopySend + 'static> {
    // Field order is drop order: the port before its service, the service before its node.
    publisher: Publisher<Flavour, M, ()>,
    service: PortFactory<Flavour, M, ()>,
    _node: Node<Flavour>,
    name: String,
}

impl<M: Debug + ZeroCopySend + 'static> ChannelPublisher<M> {
    /// Opens or creates `service` with `config`. With [`Overflow::DropOldest`] a full
    /// subscriber buffer loses its oldest message, so a slow, stalled or dead subscriber never
    /// blocks `send`; with [`Overflow::Block`] `send` waits for room.
    pub(crate) fn new(service: &str, config: &ChannelConfig) -> Result<Self> {
        let drop_oldest = config.overflow == Overflow::DropOldest;
        let name = service_name(service)?;
        let node = create_node(service)?;
        let failed = |reason: String| IpcError::Service {
            service: service.to_string(),
            reason,
        };
        let factory = node
            .service_builder(&name)
            .publish_subscribe::<M>()
            .enable_safe_overflow(drop_oldest)
            .history_size(config.history)
            .subscriber_max_buffer_size(config.subscriber_buffer.max(config.history).max(1))
            .max_subscribers(config.max_subscribers.max(1))
            .max_publishers(1)
            .open_or_create()
            .map_err(|e| failed(format!("{e:?}")))?;
        let publisher = factory
            .publisher_builder()
            .backpressure_strategy(if drop_oldest {
                BackpressureStrategy::DiscardData
            } else {
                BackpressureStrategy::RetryUntilDelivered
            })
            .create()
            .map_err(|e| IpcError::Port {
                service: service.to_string(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            publisher,
            service: factory,
            _node: node,
            name: service.to_string(),
        })
    }

    /// Copies `message` into shared memory and delivers it to every connected subscriber;
    /// returns how many received it. Never waits for a subscriber.
    pub(crate) fn send(&self, message: M) -> Result<usize>
    where
        M: Copy,
    {
        self.publisher
            .send_copy(message)
            .map_err(|e| IpcError::Send {
                service: self.name.clone(),
                reason: format!("{e:?}"),
            })
    }

    /// Zeroes a sample in shared memory, lets `fill` write it in place (no copy of a large
    /// message through the stack) and delivers it; returns how many subscribers received it.
    pub(crate) fn send_with(&self, fill: impl FnOnce(&mut M)) -> Result<usize>
    where
        M: ZeroValid,
    {
        let failed = |reason: String| IpcError::Send {
            service: self.name.clone(),
            reason,
        };
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| failed(format!("{e:?}")))?;
        let payload = sample.payload_mut().as_mut_ptr();
        // SAFETY: `payload` points to one writable, aligned `M` in shared memory; all-zero
        // bytes are a valid `M` (`ZeroValid`), so after `write_bytes` it is initialised.
        let sample = unsafe {
            std::ptr::write_bytes(payload, 0, 1);
            fill(&mut *payload);
            sample.assume_init()
        };
        sample.send().map_err(|e| failed(format!("{e:?}")))
    }

    /// Connects subscribers that joined since the last send and hands them the history.
    /// `send` does this too; call it when there is nothing to send for a while.
    pub(crate) fn update_connections(&self) -> Result<()> {
        self.publisher
            .update_connections()
            .map_err(|e| IpcError::Send {
                service: self.name.clone(),
                reason: format!("{e:?}"),
            })
    }

    /// Subscribers connected to the service now.
    pub(crate) fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    pub(crate) fn name(&self) -> &str {
        &self.name
    }
}

/// How a subscriber connects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReceiveConfig {
    /// History to request on connecting; `None` (the default) takes all the service keeps.
    pub history: Option<usize>,
    /// How long [`recv_timeout`](crate::PoseSubscriber::recv_timeout) sleeps between polls.
    /// Default 200 us (latency is up to this plus the shared-memory hop).
    pub poll_interval: Duration,
}

impl Default for ReceiveConfig {
    fn default() -> Self {
        Self {
            history: None,
            poll_interval: Duration::from_micros(200),
        }
    }
}

/// The receiving end.
pub(crate) struct ChannelSubscriber<M: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<Flavour, M, ()>,
    service: PortFactory<Flavour, M, ()>,
    node: Node<Flavour>,
    name: String,
    poll_interval: Duration,
}

impl<M: Debug + ZeroCopySend + 'static> ChannelSubscriber<M> {
    /// Connects to an existing `service` (created by its publisher).
    pub(crate) fn new(service: &str, config: &ReceiveConfig) -> Result<Self> {
        let name = service_name(service)?;
        let node = create_node(service)?;
        let factory = node
            .service_builder(&name)
            .publish_subscribe::<M>()
            .open()
            .map_err(|e| match e {
                PublishSubscribeOpenError::DoesNotExist => IpcError::NoService {
                    service: service.to_string(),
                },
                other => IpcError::Service {
                    service: service.to_string(),
                    reason: format!("{other:?}"),
                },
            })?;
        let mut builder = factory.subscriber_builder();
        if let Some(history) = config.history {
            builder = builder.history_request(history);
        }
        let subscriber = builder.create().map_err(|e| IpcError::Port {
            service: service.to_string(),
            reason: format!("{e:?}"),
        })?;
        Ok(Self {
            subscriber,
            service: factory,
            node,
            name: service.to_string(),
            poll_interval: config.poll_interval,
        })
    }

    /// The next buffered message, if any; never waits.
    pub(crate) fn try_recv(&self) -> Result<Option<M>>
    where
        M: Copy,
    {
        self.try_recv_with(|m| *m)
    }

    /// Reads the next buffered message in place in shared memory, if any; never waits.
    pub(crate) fn try_recv_with<R>(&self, read: impl FnOnce(&M) -> R) -> Result<Option<R>> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(read(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(IpcError::Receive {
                service: self.name.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// The next message, polling until `timeout` has passed (`None` then).
    pub(crate) fn recv_timeout(&self, timeout: Duration) -> Result<Option<M>>
    where
        M: Copy,
    {
        self.recv_timeout_with(timeout, |m| *m)
    }

    /// Reads the next message in place, polling until `timeout` has passed (`None` then).
    pub(crate) fn recv_timeout_with<R>(
        &self,
        timeout: Duration,
        mut read: impl FnMut(&M) -> R,
    ) -> Result<Option<R>> {
        let start = Instant::now();
        loop {
            if let Some(message) = self.try_recv_with(&mut read)? {
                return Ok(Some(message));
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Ok(None);
            }
            std::thread::sleep(self.poll_interval.min(timeout - elapsed));
        }
    }

    /// Publishers connected to the service now (0: the publisher has gone).
    pub(crate) fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Removes the resources of iceoryx2 nodes whose process died without cleaning up (a
    /// killed publisher then no longer counts as connected); returns how many were removed.
    pub(crate) fn cleanup_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    pub(crate) fn name(&self) -> &str {
        &self.name
    }
}
