//! Scan input over shared memory (`radar-slam run --scans-from <service>`): a radar driver
//! or a replay tool publishes [`PolarScan`]s, the pipeline subscribes.
//!
//! Back-pressure: [`ScanPublisher::new`] takes an [`Overflow`] policy. A live sensor uses
//! [`Overflow::DropOldest`] (the sensor never waits; a consumer that falls behind loses its
//! oldest buffered scans, and sees the gap in `sequence`: [`ScanStream::dropped`](crate::ScanStream::dropped)
//! counts them). A replay uses [`Overflow::Block`] (nothing is dropped; the replay waits
//! whenever the consumer's buffer of [`SCAN_BUFFER`] scans is full, so it runs as fast as the
//! consumer, at most at the speed asked).
//!
//! End of stream: [`ScanPublisher::end_of_stream`] sends a message with
//! [`FLAG_END_OF_STREAM`] and no scan; a [`ScanStream`](crate::ScanStream) ends there (or
//! when the publisher has gone and everything it sent was read, or after an idle timeout).

use std::time::Duration;

use iceoryx2::prelude::*;
use radar_io::PolarScan;

use crate::channel::{
    ChannelConfig, ChannelPublisher, ChannelSubscriber, Overflow, ReceiveConfig, ZeroValid,
};
use crate::error::{IpcError, Result};

/// The iceoryx2 type name of [`ScanMessage`] (bump on any layout change; v2 added `flags`).
pub const SCAN_MESSAGE_TYPE: &str = "radar_slam::ScanMessage/v2";

/// [`ScanMessage::flags`] bit: the publisher has no more scans; the message holds none
/// (`rows` = `bins` = 0) and its `sequence` is the number of scans published before it.
pub const FLAG_END_OF_STREAM: u32 = 1;

/// Most azimuth rows a scan message holds (Navtech CTS350-X: 400).
pub const MAX_ROWS: usize = 512;

/// Most range bins per row a scan message holds (Oxford: 3768).
pub const MAX_BINS: usize = 4096;

/// Scans each subscriber buffers by default ([`ScanPublisher::new`]; about 8.4 MB of shared
/// memory per consumer). At 4 Hz that is 1 s of slack for a live consumer, at 10x real time
/// 100 ms; [`ScanPublisher::with_buffer`] sets another depth.
pub const SCAN_BUFFER: usize = 4;

/// One polar scan in shared memory (`#[repr(C)]`, fixed size ~2.1 MB; only `rows` x `bins`
/// of `power` are meaningful, row-major with stride `bins`).
#[repr(C)]
#[derive(Debug, ZeroCopySend)]
#[type_name("radar_slam::ScanMessage/v2")]
pub struct ScanMessage {
    /// Publisher sequence number: 0 first, +1 per scan (a gap means scans were dropped).
    pub sequence: u64,
    /// Azimuth rows in use.
    pub rows: u32,
    /// Range bins per row in use.
    pub bins: u32,
    /// Bit set: [`FLAG_END_OF_STREAM`]; other bits are 0.
    pub flags: u32,
    /// Always 0 (keeps `range_resolution` 8-byte aligned).
    pub reserved: u32,
    /// Range bin size, metres.
    pub range_resolution: f64,
    /// Per-row timestamps, UNIX microseconds.
    pub timestamps: [i64; MAX_ROWS],
    /// Per-row encoder values (azimuth = c / 5600 * 2 pi).
    pub encoders: [u16; MAX_ROWS],
    /// Per-row valid flags (255 = measured, otherwise interpolated).
    pub valid: [u8; MAX_ROWS],
    /// Power, `rows` x `bins` u8, row-major.
    pub power: [u8; MAX_ROWS * MAX_BINS],
}

// SAFETY: only integers, floats and byte arrays.
unsafe impl ZeroValid for ScanMessage {}

impl ScanMessage {
    /// Whether this is the publisher's end-of-stream marker ([`FLAG_END_OF_STREAM`]).
    pub fn is_end_of_stream(&self) -> bool {
        self.flags & FLAG_END_OF_STREAM != 0
    }

    /// Copies the message back into a [`PolarScan`].
    ///
    /// # Errors
    /// [`IpcError::Malformed`] when `rows`/`bins` exceed the fixed capacity.
    pub fn to_scan(&self) -> Result<PolarScan> {
        let (rows, bins) = (self.rows as usize, self.bins as usize);
        if rows > MAX_ROWS || bins > MAX_BINS {
            return Err(IpcError::Malformed {
                reason: format!("scan of {rows} x {bins} exceeds {MAX_ROWS} x {MAX_BINS}"),
            });
        }
        Ok(PolarScan {
            timestamps: self.timestamps[..rows].to_vec(),
            encoders: self.encoders[..rows].to_vec(),
            valid_bytes: self.valid[..rows].to_vec(),
            power: self.power[..rows * bins].to_vec(),
            bins,
            range_resolution: self.range_resolution,
        })
    }
}

/// Publishes polar scans; see the module documentation for the back-pressure policy.
pub struct ScanPublisher {
    channel: ChannelPublisher<ScanMessage>,
    next_sequence: u64,
}

impl ScanPublisher {
    /// Creates `service` for scans with the given full-buffer policy (no history: a late
    /// consumer starts with the next scan).
    ///
    /// # Errors
    /// As [`crate::PosePublisher::new`].
    pub fn new(service: &str, overflow: Overflow) -> Result<Self> {
        Self::with_buffer(service, overflow, SCAN_BUFFER)
    }

    /// As [`ScanPublisher::new`] with `buffer` scans buffered per consumer (at least 1; each
    /// takes ~2.1 MB of shared memory per consumer): under [`Overflow::DropOldest`] a deeper
    /// buffer absorbs longer stalls of the consumer before a scan is lost.
    ///
    /// # Errors
    /// As [`crate::PosePublisher::new`].
    pub fn with_buffer(service: &str, overflow: Overflow, buffer: usize) -> Result<Self> {
        let config = ChannelConfig {
            history: 0,
            subscriber_buffer: buffer.max(1),
            max_subscribers: 2,
            overflow,
        };
        Ok(Self {
            channel: ChannelPublisher::new(service, &config)?,
            next_sequence: 0,
        })
    }

    /// Publishes `scan`; returns its sequence number. With [`Overflow::Block`] this waits while
    /// a subscriber's buffer is full.
    ///
    /// # Errors
    /// [`IpcError::TooLarge`] for a scan beyond [`MAX_ROWS`] x [`MAX_BINS`] or with
    /// inconsistent lengths; [`IpcError::Send`].
    pub fn publish(&mut self, scan: &PolarScan) -> Result<u64> {
        let rows = scan.timestamps.len();
        let bins = scan.bins;
        let consistent = scan.encoders.len() == rows
            && scan.valid_bytes.len() == rows
            && scan.power.len() == rows * bins;
        if rows > MAX_ROWS || bins > MAX_BINS || !consistent {
            return Err(IpcError::TooLarge {
                service: self.channel.name().to_string(),
                reason: format!(
                    "scan of {rows} rows x {bins} bins (power {} bytes); at most {MAX_ROWS} x {MAX_BINS}, lengths consistent",
                    scan.power.len()
                ),
            });
        }
        let sequence = self.next_sequence;
        self.channel.send_with(|m| {
            m.sequence = sequence;
            m.rows = rows as u32;
            m.bins = bins as u32;
            m.range_resolution = scan.range_resolution;
            m.timestamps[..rows].copy_from_slice(&scan.timestamps);
            m.encoders[..rows].copy_from_slice(&scan.encoders);
            m.valid[..rows].copy_from_slice(&scan.valid_bytes);
            m.power[..rows * bins].copy_from_slice(&scan.power);
        })?;
        self.next_sequence += 1;
        Ok(sequence)
    }

    /// Tells consumers that no more scans follow (a message with [`FLAG_END_OF_STREAM`]
    /// carrying the number of scans published as its `sequence`); returns that number. With
    /// [`Overflow::Block`] it waits for room like a scan, so it arrives after every scan.
    ///
    /// # Errors
    /// [`IpcError::Send`].
    pub fn end_of_stream(&mut self) -> Result<u64> {
        let sequence = self.next_sequence;
        self.channel.send_with(|m| {
            m.sequence = sequence;
            m.flags = FLAG_END_OF_STREAM;
        })?;
        Ok(sequence)
    }

    /// Scans published so far.
    pub fn published(&self) -> u64 {
        self.next_sequence
    }

    /// Consumers connected now.
    pub fn subscribers(&self) -> usize {
        self.channel.subscribers()
    }

    /// Connects consumers that joined since the last publish.
    ///
    /// # Errors
    /// [`IpcError::Send`].
    pub fn update_connections(&self) -> Result<()> {
        self.channel.update_connections()
    }
}

/// One message taken from a scan service.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanEvent {
    /// A scan and its sequence number.
    Scan(u64, PolarScan),
    /// The publisher's end-of-stream marker, with the number of scans it published.
    EndOfStream(u64),
}

/// Receives polar scans from a [`ScanPublisher`]'s service (for a stream that also handles
/// waiting for the publisher, drops and the end of stream, see [`ScanStream`](crate::ScanStream)).
pub struct ScanSubscriber {
    channel: ChannelSubscriber<ScanMessage>,
}

impl ScanSubscriber {
    /// Connects to `service`.
    ///
    /// # Errors
    /// As [`crate::PoseSubscriber::new`].
    pub fn new(service: &str) -> Result<Self> {
        Ok(Self {
            channel: ChannelSubscriber::new(service, &ReceiveConfig::default())?,
        })
    }

    /// The next scan with its sequence number, waiting up to `timeout` (`None` also for an
    /// end-of-stream marker: use [`ScanSubscriber::recv_event_timeout`] to see it).
    ///
    /// # Errors
    /// [`IpcError::Receive`], or [`IpcError::Malformed`] for an impossible size.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<(u64, PolarScan)>> {
        Ok(match self.recv_event_timeout(timeout)? {
            Some(ScanEvent::Scan(sequence, scan)) => Some((sequence, scan)),
            Some(ScanEvent::EndOfStream(_)) | None => None,
        })
    }

    /// The next scan or end-of-stream marker, waiting up to `timeout`.
    ///
    /// # Errors
    /// [`IpcError::Receive`], or [`IpcError::Malformed`] for an impossible size (the message
    /// is consumed; the next call reads the one after it).
    pub fn recv_event_timeout(&self, timeout: Duration) -> Result<Option<ScanEvent>> {
        self.channel
            .recv_timeout_with(timeout, |m| {
                if m.is_end_of_stream() {
                    Ok(ScanEvent::EndOfStream(m.sequence))
                } else {
                    m.to_scan().map(|scan| ScanEvent::Scan(m.sequence, scan))
                }
            })?
            .transpose()
    }

    /// Whether the publisher is still connected. A publisher whose process was killed still
    /// counts until its node is cleaned up ([`ScanSubscriber::cleanup_dead_nodes`]).
    pub fn publisher_connected(&self) -> bool {
        self.channel.publishers() > 0
    }

    /// Removes the shared-memory resources of iceoryx2 nodes whose process died (for example
    /// a killed replayer), so that they no longer count as connected; returns how many.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        self.channel.cleanup_dead_nodes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(seed: u64, rows: usize, bins: usize) -> PolarScan {
        let byte = |i: usize| ((i as u64 * 2654435761 + seed * 97) >> 7) as u8;
        PolarScan {
            timestamps: (0..rows)
                .map(|i| 1_547_131_046_000_000 + 625 * i as i64 + seed as i64)
                .collect(),
            encoders: (0..rows).map(|i| (i * 14) as u16).collect(),
            valid_bytes: (0..rows).map(|i| if i == 3 { 0 } else { 255 }).collect(),
            power: (0..rows * bins).map(byte).collect(),
            bins,
            range_resolution: 0.0432,
        }
    }

    fn unique(test: &str) -> String {
        crate::unique_service_name(&format!("radar_slam/unit/scan/{test}"))
    }

    #[test]
    fn scans_round_trip_exactly_and_block_instead_of_dropping() {
        let service = unique("roundtrip");
        let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
        let subscriber = ScanSubscriber::new(&service).unwrap();
        let sent: Vec<PolarScan> = (0..10).map(|k| scan(k, 400, 3768)).collect();
        let received = std::thread::scope(|s| {
            let consumer = s.spawn(|| {
                (0..10)
                    .map(|_| {
                        subscriber
                            .recv_timeout(Duration::from_secs(10))
                            .unwrap()
                            .unwrap()
                    })
                    .collect::<Vec<_>>()
            });
            for (k, scan) in sent.iter().enumerate() {
                assert_eq!(publisher.publish(scan).unwrap(), k as u64);
            }
            consumer.join().unwrap()
        });
        for (k, (sequence, got)) in received.iter().enumerate() {
            assert_eq!(*sequence, k as u64, "no scan dropped with Overflow::Block");
            assert_eq!(got, &sent[k]);
        }
    }

    #[test]
    fn oversized_or_inconsistent_scans_are_refused() {
        let service = unique("oversized");
        let mut publisher = ScanPublisher::new(&service, Overflow::DropOldest).unwrap();
        let err = publisher.publish(&scan(0, MAX_ROWS + 1, 8)).unwrap_err();
        assert!(matches!(err, IpcError::TooLarge { .. }), "{err}");
        let mut bad = scan(0, 4, 8);
        bad.power.pop();
        assert!(publisher.publish(&bad).is_err());
        // A small scan of any shape still fits.
        assert_eq!(publisher.publish(&scan(1, 3, 5)).unwrap(), 0);
    }
}
