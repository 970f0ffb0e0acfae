//! A scan service as a stream of scans: what `radar-slam run --scans-from <service>` reads.
//!
//! A [`ScanStream`] connects to the service when its publisher (a radar driver, or
//! `crates/ipc/examples/replay.rs`) has created it, yields every scan in order, counts the
//! scans it never received (gaps in the publisher's sequence numbers) and ends, saying why
//! ([`StreamEnd`]), at the first of:
//! - the publisher's end-of-stream marker ([`ScanPublisher::end_of_stream`](crate::ScanPublisher::end_of_stream));
//! - the publisher has gone and every scan it delivered has been read (also a killed
//!   replayer: while no scan arrives the stream cleans up dead iceoryx2 nodes every
//!   [`DEAD_NODE_CHECK`], after which a dead publisher no longer counts);
//! - no scan for [`ScanStreamConfig::idle_timeout`] (off by default: a live sensor may pause);
//! - the stop condition ([`ScanStream::stop_when`], e.g. Ctrl-C), checked at least every
//!   [`ScanStreamConfig::poll_slice`] while waiting;
//! - no service within [`ScanStreamConfig::connect_timeout`] (off by default).

use std::time::{Duration, Instant};

use radar_io::PolarScan;

use crate::error::{IpcError, Result};
use crate::node::service_name;
use crate::scan::{ScanEvent, ScanSubscriber};

/// How often a waiting [`ScanStream`] looks for publishers whose process died.
pub const DEAD_NODE_CHECK: Duration = Duration::from_secs(1);

/// How a [`ScanStream`] waits and when it gives up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanStreamConfig {
    /// How long to wait for the publisher to create the service; `None` (the default) waits
    /// until stopped.
    pub connect_timeout: Option<Duration>,
    /// End when no scan arrived for this long after connecting; `None` (the default) never
    /// ends on silence (the end-of-stream marker, the publisher leaving or the stop condition
    /// still end the stream).
    pub idle_timeout: Option<Duration>,
    /// Longest single wait between checks of the stop condition and of the publisher.
    /// Default 50 ms.
    pub poll_slice: Duration,
}

impl Default for ScanStreamConfig {
    fn default() -> Self {
        Self {
            connect_timeout: None,
            idle_timeout: None,
            poll_slice: Duration::from_millis(50),
        }
    }
}

/// Why a [`ScanStream`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamEnd {
    /// The publisher sent its end-of-stream marker after this many scans.
    EndOfStream {
        /// Scans the publisher sent in all.
        published: u64,
    },
    /// The publisher disappeared without a marker, after everything it delivered was read.
    PublisherGone,
    /// Nothing arrived for [`ScanStreamConfig::idle_timeout`].
    IdleTimeout,
    /// The stop condition became true.
    Stopped,
    /// The service did not appear within [`ScanStreamConfig::connect_timeout`] (the stream
    /// yielded [`IpcError::NoService`] before ending).
    NeverConnected,
    /// Receiving failed (the stream yielded the error before ending).
    Failed,
}

impl std::fmt::Display for StreamEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::EndOfStream { published } => {
                write!(f, "end of stream ({published} scans published)")
            }
            Self::PublisherGone => f.write_str("the publisher has gone"),
            Self::IdleTimeout => f.write_str("idle timeout"),
            Self::Stopped => f.write_str("stopped"),
            Self::NeverConnected => f.write_str("the service never appeared"),
            Self::Failed => f.write_str("receiving failed"),
        }
    }
}

/// One scan taken from the stream.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedScan {
    /// The publisher's sequence number of the scan (0 first).
    pub sequence: u64,
    /// The scan.
    pub scan: PolarScan,
}

/// The scans of one service, in order; an `Iterator` over `Result<ReceivedScan>`.
///
/// Items are `Err` for a malformed message (the stream goes on with the next one) and for a
/// failure to connect or receive (the stream then ends: [`StreamEnd::NeverConnected`],
/// [`StreamEnd::Failed`]).
///
/// ```no_run
/// # fn main() -> Result<(), radar_ipc::IpcError> {
/// use radar_ipc::{ScanStream, ScanStreamConfig};
/// let mut stream = ScanStream::new("radar_slam/scans", ScanStreamConfig::default())?;
/// for received in stream.by_ref() {
///     let received = received?;
///     println!("scan {} at {}", received.sequence, received.scan.first_timestamp());
/// }
/// println!("{:?}, {} scans missed", stream.end(), stream.dropped());
/// # Ok(()) }
/// ```
pub struct ScanStream {
    service: String,
    config: ScanStreamConfig,
    stop: Option<Box<dyn Fn() -> bool + Send>>,
    subscriber: Option<ScanSubscriber>,
    created: Instant,
    last_message: Instant,
    last_dead_node_check: Instant,
    seen_publisher: bool,
    next_sequence: u64,
    received: u64,
    dropped: u64,
    end: Option<StreamEnd>,
}

impl ScanStream {
    /// A stream of the scans published on `service`; it connects on the first `next`.
    ///
    /// # Errors
    /// [`IpcError::InvalidServiceName`].
    pub fn new(service: &str, config: ScanStreamConfig) -> Result<Self> {
        service_name(service)?;
        let now = Instant::now();
        Ok(Self {
            service: service.to_string(),
            config,
            stop: None,
            subscriber: None,
            created: now,
            last_message: now,
            last_dead_node_check: now,
            seen_publisher: false,
            next_sequence: 0,
            received: 0,
            dropped: 0,
            end: None,
        })
    }

    /// Ends the stream ([`StreamEnd::Stopped`]) as soon as `stop` returns true, also while
    /// waiting for a scan or for the service.
    pub fn stop_when(mut self, stop: impl Fn() -> bool + Send + 'static) -> Self {
        self.stop = Some(Box::new(stop));
        self
    }

    /// Connects now instead of on the first `next`, waiting for the service as `next` would
    /// (so that nothing the publisher sends from now on is missed).
    ///
    /// # Errors
    /// [`IpcError::NoService`] after the connect timeout, other connection errors, and
    /// [`IpcError::Receive`] when the stream has already ended or was stopped.
    pub fn connect_now(&mut self) -> Result<()> {
        if self.subscriber.is_some() {
            return Ok(());
        }
        if self.end.is_none() {
            if let Err(Some(e)) = self.connect() {
                return Err(e);
            }
        }
        match self.end {
            None => Ok(()),
            Some(end) => Err(IpcError::Receive {
                service: self.service.clone(),
                reason: format!("stream ended: {end}"),
            }),
        }
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Why the stream ended; `None` while it has not.
    pub fn end(&self) -> Option<StreamEnd> {
        self.end
    }

    /// Scans received so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Scans published but never received: gaps in the sequence numbers counted from 0
    /// (scans overwritten in a full buffer under [`Overflow::DropOldest`](crate::Overflow),
    /// and for a consumer that connected late, the scans sent before it joined), up to the
    /// end-of-stream marker when there was one. Always 0 under
    /// [`Overflow::Block`](crate::Overflow) for a consumer connected from the first scan.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s())
    }

    fn finish(&mut self, end: StreamEnd) {
        self.end = Some(end);
        // Disconnect now: a blocking publisher waiting on this consumer goes on.
        self.subscriber = None;
    }

    /// Counts the sequence numbers skipped before `sequence`.
    fn account(&mut self, sequence: u64) {
        self.dropped += sequence.saturating_sub(self.next_sequence);
        self.next_sequence = self.next_sequence.max(sequence + 1);
    }

    /// Connects, waiting for the service; `Err` ends the stream.
    fn connect(&mut self) -> std::result::Result<(), Option<IpcError>> {
        loop {
            if self.stopped() {
                self.finish(StreamEnd::Stopped);
                return Err(None);
            }
            match ScanSubscriber::new(&self.service) {
                Ok(s) => {
                    self.subscriber = Some(s);
                    self.last_message = Instant::now();
                    return Ok(());
                }
                Err(e @ IpcError::NoService { .. }) => {
                    if self
                        .config
                        .connect_timeout
                        .is_some_and(|limit| self.created.elapsed() >= limit)
                    {
                        self.finish(StreamEnd::NeverConnected);
                        return Err(Some(e));
                    }
                    std::thread::sleep(self.config.poll_slice.min(Duration::from_millis(10)));
                }
                Err(e) => {
                    self.finish(StreamEnd::Failed);
                    return Err(Some(e));
                }
            }
        }
    }
}

impl Iterator for ScanStream {
    type Item = Result<ReceivedScan>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.end.is_some() {
            return None;
        }
        if self.subscriber.is_none() {
            if let Err(e) = self.connect() {
                return e.map(Err);
            }
        }
        loop {
            if self.stopped() {
                self.finish(StreamEnd::Stopped);
                return None;
            }
            let subscriber = self.subscriber.as_ref()?;
            // Read before checking the publisher: what it delivered stays readable after it
            // has gone.
            let publisher_now = subscriber.publisher_connected();
            self.seen_publisher |= publisher_now;
            match subscriber.recv_event_timeout(self.config.poll_slice) {
                Ok(Some(ScanEvent::Scan(sequence, scan))) => {
                    self.last_message = Instant::now();
                    self.account(sequence);
                    self.received += 1;
                    return Some(Ok(ReceivedScan { sequence, scan }));
                }
                Ok(Some(ScanEvent::EndOfStream(published))) => {
                    self.dropped += published.saturating_sub(self.next_sequence);
                    self.next_sequence = self.next_sequence.max(published);
                    self.finish(StreamEnd::EndOfStream { published });
                    return None;
                }
                Ok(None) => {
                    if self.seen_publisher && !publisher_now {
                        self.finish(StreamEnd::PublisherGone);
                        return None;
                    }
                    if publisher_now && self.last_dead_node_check.elapsed() >= DEAD_NODE_CHECK {
                        // A killed publisher counts as connected until its node is removed;
                        // the next round then sees it gone (after reading what it sent).
                        subscriber.cleanup_dead_nodes();
                        self.last_dead_node_check = Instant::now();
                    }
                    if self
                        .config
                        .idle_timeout
                        .is_some_and(|limit| self.last_message.elapsed() >= limit)
                    {
                        self.finish(StreamEnd::IdleTimeout);
                        return None;
                    }
                }
                Err(e @ IpcError::Malformed { .. }) => {
                    self.last_message = Instant::now();
                    return Some(Err(e));
                }
                Err(e) => {
                    self.finish(StreamEnd::Failed);
                    return Some(Err(e));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    use super::*;
    use crate::{Overflow, ScanPublisher, SCAN_BUFFER};

    fn scan(k: u64) -> PolarScan {
        let rows = 8;
        let bins = 16;
        PolarScan {
            timestamps: (0..rows)
                .map(|i| 1_547_131_046_000_000 + 250_000 * k as i64 + 625 * i as i64)
                .collect(),
            encoders: (0..rows).map(|i| (i * 700) as u16).collect(),
            valid_bytes: vec![255; rows],
            power: (0..rows * bins).map(|i| (i as u64 + k) as u8).collect(),
            bins,
            range_resolution: 0.0432,
        }
    }

    fn unique(test: &str) -> String {
        crate::unique_service_name(&format!("radar_slam/unit/stream/{test}"))
    }

    fn quick() -> ScanStreamConfig {
        ScanStreamConfig {
            connect_timeout: Some(Duration::from_secs(5)),
            idle_timeout: Some(Duration::from_secs(10)),
            poll_slice: Duration::from_millis(5),
        }
    }

    fn sequences(stream: &mut ScanStream) -> Vec<u64> {
        stream.by_ref().map(|r| r.unwrap().sequence).collect()
    }

    #[test]
    fn drop_oldest_keeps_the_newest_scans_and_counts_the_dropped_ones() {
        let service = unique("drop");
        let mut publisher = ScanPublisher::new(&service, Overflow::DropOldest).unwrap();
        let mut stream = ScanStream::new(&service, quick()).unwrap();
        // Connect before anything is sent, then read nothing while 20 scans go out.
        stream.connect_now().unwrap();
        publisher.publish(&scan(0)).unwrap();
        assert_eq!(stream.next().unwrap().unwrap().sequence, 0);
        for k in 1..=20 {
            publisher.publish(&scan(k)).unwrap();
        }
        assert_eq!(publisher.end_of_stream().unwrap(), 21);
        // The buffer holds the newest SCAN_BUFFER messages; the marker is the last of them.
        let got = sequences(&mut stream);
        let expected: Vec<u64> = (21 - (SCAN_BUFFER as u64 - 1)..21).collect();
        assert_eq!(got, expected);
        assert_eq!(stream.end(), Some(StreamEnd::EndOfStream { published: 21 }));
        assert_eq!(stream.dropped(), 21 - 1 - expected.len() as u64);
        assert_eq!(stream.received(), 1 + expected.len() as u64);
    }

    #[test]
    fn a_deeper_buffer_keeps_more_of_a_stalled_consumers_scans() {
        let service = unique("deeper");
        let mut publisher = ScanPublisher::with_buffer(&service, Overflow::DropOldest, 10).unwrap();
        let mut stream = ScanStream::new(&service, quick()).unwrap();
        stream.connect_now().unwrap();
        for k in 0..20 {
            publisher.publish(&scan(k)).unwrap();
        }
        publisher.end_of_stream().unwrap();
        // 10 buffered: 9 scans and the marker.
        assert_eq!(sequences(&mut stream), (11..20).collect::<Vec<u64>>());
        assert_eq!(stream.dropped(), 11);
    }

    #[test]
    fn block_never_drops_however_slow_the_consumer() {
        let service = unique("block");
        let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
        let mut stream = ScanStream::new(&service, quick()).unwrap();
        let (scans, got) = std::thread::scope(|s| {
            let consumer = s.spawn(move || {
                let mut got = Vec::new();
                for r in stream.by_ref() {
                    let r = r.unwrap();
                    got.push((r.sequence, r.scan));
                    std::thread::sleep(Duration::from_millis(2));
                }
                (stream, got)
            });
            while publisher.subscribers() == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
            let scans: Vec<PolarScan> = (0..30).map(scan).collect();
            for s in &scans {
                publisher.publish(s).unwrap();
            }
            publisher.end_of_stream().unwrap();
            let (stream, got) = consumer.join().unwrap();
            assert_eq!(stream.dropped(), 0);
            assert_eq!(stream.end(), Some(StreamEnd::EndOfStream { published: 30 }));
            (scans, got)
        });
        assert_eq!(got.len(), 30);
        for (k, (sequence, s)) in got.iter().enumerate() {
            assert_eq!(*sequence, k as u64);
            assert_eq!(s, &scans[k]);
        }
    }

    #[test]
    fn scans_sent_before_the_publisher_left_are_still_read() {
        let service = unique("gone");
        let mut stream = ScanStream::new(&service, quick()).unwrap();
        {
            let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
            stream.connect_now().unwrap();
            publisher.publish(&scan(0)).unwrap();
            assert_eq!(stream.next().unwrap().unwrap().sequence, 0);
            publisher.publish(&scan(1)).unwrap();
            publisher.publish(&scan(2)).unwrap();
            // dropped here without an end-of-stream marker (a crashed replayer)
        }
        assert_eq!(sequences(&mut stream), vec![1, 2]);
        assert_eq!(stream.end(), Some(StreamEnd::PublisherGone));
    }

    #[test]
    fn idle_timeout_stop_and_connect_timeout_end_the_stream() {
        let service = unique("idle");
        let _publisher = ScanPublisher::new(&service, Overflow::DropOldest).unwrap();
        let config = ScanStreamConfig {
            idle_timeout: Some(Duration::from_millis(30)),
            ..quick()
        };
        let mut stream = ScanStream::new(&service, config).unwrap();
        assert!(stream.next().is_none());
        assert_eq!(stream.end(), Some(StreamEnd::IdleTimeout));
        assert!(stream.next().is_none(), "an ended stream stays ended");

        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let mut stream = ScanStream::new(&service, ScanStreamConfig::default())
            .unwrap()
            .stop_when(move || flag.load(Ordering::SeqCst));
        let stopper = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            stop.store(true, Ordering::SeqCst);
        });
        assert!(stream.next().is_none());
        assert_eq!(stream.end(), Some(StreamEnd::Stopped));
        stopper.join().unwrap();

        let config = ScanStreamConfig {
            connect_timeout: Some(Duration::from_millis(20)),
            ..quick()
        };
        let mut stream = ScanStream::new(&unique("absent"), config).unwrap();
        let err = stream.next().unwrap().unwrap_err();
        assert!(matches!(err, IpcError::NoService { .. }), "{err}");
        assert!(stream.next().is_none());
        assert_eq!(stream.end(), Some(StreamEnd::NeverConnected));

        assert!(ScanStream::new("", quick()).is_err());
    }
}
