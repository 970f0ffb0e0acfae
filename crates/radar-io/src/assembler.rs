//! Live input: assembling [`PolarScan`]s from the radar's azimuth messages, one at a time.
//!
//! A Navtech CTS350-X streams one message per azimuth: a timestamp (UNIX us), an encoder
//! counter (`0..5600` per turn, see [`PolarScan::encoder_to_azimuth`]), a valid flag and one
//! power byte per range bin. [`ScanAssembler::push`] takes these as [`AzimuthPacket`]s and
//! returns a [`PolarScan`] each time the encoder wraps to the next rotation, so vehicle
//! software can feed a driver's output straight into the SLAM pipeline. [`packets`] goes the
//! other way (a scan -> its packets) for replays and tests; assembling the packets of real
//! scans gives the same scans byte for byte.
//!
//! Rows of a rotation: the rotation is split into [`AssemblerConfig::azimuths_per_rotation`]
//! equal azimuth slots; a packet with encoder `c` fills slot `c * azimuths / encoder_size`
//! (Oxford: encoders 13, 27, ..., 5599 fill slots 0..399). Slots are the rows of the scan.
//!
//! Missing azimuths are filled as the Oxford driver fills the rows it lost (the SDK's `valid`:
//! "interpolated from adjacent azimuths"; radar-sim marks its dropped rows the same way):
//! - power: linear interpolation, bin by bin, between the nearest received rows before and
//!   after the gap, going round the rotation (a lost first row blends the last and the second
//!   row), rounded half up; a single lost row is `ceil((before + after) / 2)`, exactly as
//!   radar-sim fills its dropped rows;
//! - valid byte: [`FILLED_VALID_BYTE`] (0): [`PolarScan::is_valid`] is false and
//!   [`PolarScan::interpolated_rows`] counts the row;
//! - timestamp: linear in the slot between the received rows around the gap; before the
//!   first or after the last received row, extrapolated with the rotation's mean row period;
//! - encoder: the nearest received row's encoder plus the slot offset times
//!   `encoder_size / azimuths_per_rotation` (Oxford: 14 ticks), so it is the encoder the
//!   sensor would have sent.
//!
//! A rotation missing more than [`AssemblerConfig::max_missing_azimuths`] is dropped and
//! reported ([`AssemblyError::IncompleteRotation`]). The rotation in progress when the
//! assembler starts, or after a silence longer than [`AssemblerConfig::max_azimuth_gap_us`],
//! is discarded unless its first packet is the rotation's first slot: rows before it were
//! never seen. A bad packet is rejected with an error saying what is wrong and changes
//! nothing; the next good packet carries on.
//!
//! ```
//! use radar_io::assembler::{packets, AssemblerConfig, ScanAssembler};
//! # use radar_io::PolarScan;
//! # let rows = 8;
//! # let scan = PolarScan { timestamps: (0..rows as i64).map(|i| 1_000 + 100 * i).collect(),
//! #     encoders: (0..rows as u16).map(|i| 13 + 700 * i).collect(), valid_bytes: vec![255; rows],
//! #     power: vec![7; rows * 4], bins: 4, range_resolution: 0.0432 };
//! let config = AssemblerConfig::matching(&scan); // or AssemblerConfig::default() for a CTS350-X
//! let mut assembler = ScanAssembler::new(config)?;
//! let mut scans = Vec::new();
//! for packet in packets(&scan) {
//!     // a vehicle builds each AzimuthPacket from its driver's message
//!     if let Some(done) = assembler.push(packet)? {
//!         scans.push(done);
//!     }
//! }
//! scans.extend(assembler.flush()?); // the rotation in progress at the end of the stream
//! assert_eq!(scans, vec![scan]);
//! # Ok::<(), radar_io::assembler::AssemblyError>(())
//! ```

use crate::polar::{PolarScan, DEFAULT_RANGE_RESOLUTION_M, ENCODER_SIZE, VALID_BYTE};
use crate::se2::TimestampUs;

/// The valid byte written into rows the assembler filled in (not received): 0, as radar-sim
/// writes for its dropped rows; anything but [`VALID_BYTE`] (255) reads as interpolated.
pub const FILLED_VALID_BYTE: u8 = 0;

/// Largest scan the assembler builds, bytes of power (`azimuths x bins`; a CTS350-X scan is
/// 1.5 MB).
pub const MAX_SCAN_BYTES: usize = 1 << 28;

/// How the sensor's rotations are laid out and what the assembler tolerates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssemblerConfig {
    /// Azimuths per full rotation: the rows of every emitted scan. Default 400 (CTS350-X).
    pub azimuths_per_rotation: usize,
    /// Range bins per azimuth; every packet must have exactly this many. Default 3768.
    pub bins: usize,
    /// Metres per range bin of the emitted scans (bin k centred at `(k + 0.5) * res`).
    /// Default 0.0432 ([`DEFAULT_RANGE_RESOLUTION_M`], the SDK's value).
    pub range_resolution: f64,
    /// Encoder ticks per full turn; encoders must be below it. Default 5600 ([`ENCODER_SIZE`]).
    pub encoder_size: u16,
    /// Most azimuths a rotation may miss and still be emitted (missing rows are filled, see
    /// the module docs); a rotation missing more is dropped and reported. 0 drops every
    /// rotation with a gap. Default 20 (5 % of 400: about 12 ms of lost data).
    pub max_missing_azimuths: usize,
    /// Longest silence between consecutive packets, us, before the rotation in progress is
    /// closed (emitted if complete enough) and the stream counts as restarted. The real
    /// sensor's packets are at most ~8 ms apart; a rotation takes 250 ms. Default 50 000.
    pub max_azimuth_gap_us: i64,
}

impl Default for AssemblerConfig {
    fn default() -> Self {
        AssemblerConfig {
            azimuths_per_rotation: 400,
            bins: 3768,
            range_resolution: DEFAULT_RANGE_RESOLUTION_M,
            encoder_size: ENCODER_SIZE,
            max_missing_azimuths: 20,
            max_azimuth_gap_us: 50_000,
        }
    }
}

impl AssemblerConfig {
    /// The default configuration with the rows, bins and range resolution of `scan`, and
    /// `max_missing_azimuths` 5 % of its rows, rounded down, as the default's 20 of 400 (for
    /// replaying scans of a dataset whose layout differs from the CTS350-X defaults).
    pub fn matching(scan: &PolarScan) -> Self {
        AssemblerConfig {
            azimuths_per_rotation: scan.rows(),
            bins: scan.bins,
            range_resolution: scan.range_resolution,
            max_missing_azimuths: scan.rows() / 20,
            ..AssemblerConfig::default()
        }
    }

    /// Checks that the values can describe a sensor; the error says which does not.
    pub fn validate(&self) -> Result<(), AssemblyError> {
        let bad = |reason: String| Err(AssemblyError::InvalidConfig(reason));
        if self.azimuths_per_rotation == 0 {
            return bad("azimuths_per_rotation is 0".into());
        }
        if self.bins == 0 {
            return bad("bins is 0".into());
        }
        if self.encoder_size == 0 {
            return bad("encoder_size is 0".into());
        }
        if self.azimuths_per_rotation > self.encoder_size as usize {
            return bad(format!(
                "azimuths_per_rotation {} exceeds encoder_size {}: two azimuths would share an encoder value",
                self.azimuths_per_rotation, self.encoder_size
            ));
        }
        let bytes = self.azimuths_per_rotation.checked_mul(self.bins);
        if bytes.is_none_or(|b| b > MAX_SCAN_BYTES) {
            return bad(format!(
                "{} azimuths x {} bins exceed the {MAX_SCAN_BYTES} bytes a scan may hold",
                self.azimuths_per_rotation, self.bins
            ));
        }
        if !(self.range_resolution.is_finite() && self.range_resolution > 0.0) {
            return bad(format!(
                "range_resolution {} m is not a positive number",
                self.range_resolution
            ));
        }
        if self.max_missing_azimuths >= self.azimuths_per_rotation {
            return bad(format!(
                "max_missing_azimuths {} must be below azimuths_per_rotation {}",
                self.max_missing_azimuths, self.azimuths_per_rotation
            ));
        }
        if self.max_azimuth_gap_us <= 0 {
            return bad(format!(
                "max_azimuth_gap_us {} is not positive",
                self.max_azimuth_gap_us
            ));
        }
        Ok(())
    }

    /// The slot (row) an encoder value falls in, `encoder * azimuths / encoder_size`.
    fn slot(&self, encoder: u16) -> usize {
        (encoder as u64 * self.azimuths_per_rotation as u64 / self.encoder_size as u64) as usize
    }
}

/// One azimuth message from the radar. The power row is borrowed (a view into the driver's
/// receive buffer, no copy): [`ScanAssembler::push`] copies it into the scan it builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AzimuthPacket<'a> {
    /// When the azimuth was measured, UNIX us.
    pub timestamp: TimestampUs,
    /// Encoder counter, `0..encoder_size` (azimuth = `encoder / encoder_size * 2 pi` rad,
    /// from x forward towards y right).
    pub encoder: u16,
    /// Raw valid byte: [`VALID_BYTE`] (255) for a real reading, anything else when the
    /// sender interpolated the row. Kept raw so replays are byte-identical.
    pub valid_byte: u8,
    /// Power of every range bin (uint8 as recorded; the SDK uses power / 255), bin k centred
    /// at `(k + 0.5) * range_resolution` m.
    pub power: &'a [u8],
}

impl AzimuthPacket<'_> {
    /// Whether the sender marked this azimuth as a real reading (valid byte 255).
    pub fn is_valid(&self) -> bool {
        self.valid_byte == VALID_BYTE
    }
}

/// The packets of a scan, one per row in order: see [`packets`].
#[derive(Debug, Clone)]
pub struct ScanPackets<'a> {
    scan: &'a PolarScan,
    next: usize,
    rows: usize,
}

/// Splits `scan` into the azimuth packets the radar sent for it, row by row (borrowing the
/// power rows). Pushing them into a [`ScanAssembler`] configured for the scan's layout gives
/// the scan back unchanged. A scan that fails [`PolarScan::validate`] yields only the rows
/// for which it holds complete data.
pub fn packets(scan: &PolarScan) -> ScanPackets<'_> {
    let complete_power_rows = scan
        .power
        .len()
        .checked_div(scan.bins)
        .unwrap_or(usize::MAX);
    let rows = scan
        .timestamps
        .len()
        .min(scan.encoders.len())
        .min(scan.valid_bytes.len())
        .min(complete_power_rows);
    ScanPackets {
        scan,
        next: 0,
        rows,
    }
}

impl<'a> Iterator for ScanPackets<'a> {
    type Item = AzimuthPacket<'a>;

    fn next(&mut self) -> Option<AzimuthPacket<'a>> {
        if self.next >= self.rows {
            return None;
        }
        let i = self.next;
        self.next += 1;
        let bins = self.scan.bins;
        Some(AzimuthPacket {
            timestamp: self.scan.timestamps[i],
            encoder: self.scan.encoders[i],
            valid_byte: self.scan.valid_bytes[i],
            power: &self.scan.power[i * bins..(i + 1) * bins],
        })
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.rows - self.next;
        (left, Some(left))
    }
}

impl ExactSizeIterator for ScanPackets<'_> {}

/// What went wrong assembling scans. Packet errors name the packet (timestamp, encoder) and
/// what is wrong with it; the packet was rejected and the assembler's state is unchanged.
/// [`AssemblyError::IncompleteRotation`] instead reports a rotation that was dropped: the
/// packet that closed it was accepted (see [`AssemblyError::rejected_packet`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssemblyError {
    /// The configuration cannot describe a sensor.
    #[error("invalid scan assembler configuration: {0}")]
    InvalidConfig(String),
    /// The packet's power row does not have the configured number of range bins.
    #[error("azimuth packet at {timestamp} us (encoder {encoder}) has {found} range bins, expected {expected}")]
    WrongBinCount {
        /// Packet timestamp, UNIX us.
        timestamp: TimestampUs,
        /// Packet encoder value.
        encoder: u16,
        /// Bins in the packet.
        found: usize,
        /// Bins configured ([`AssemblerConfig::bins`]).
        expected: usize,
    },
    /// The encoder value is not below the encoder size.
    #[error("azimuth packet at {timestamp} us: encoder {encoder} out of range 0..{encoder_size}")]
    EncoderOutOfRange {
        /// Packet timestamp, UNIX us.
        timestamp: TimestampUs,
        /// Packet encoder value.
        encoder: u16,
        /// Configured ticks per turn ([`AssemblerConfig::encoder_size`]).
        encoder_size: u16,
    },
    /// The packet is older than the last accepted one.
    #[error("azimuth packet at {timestamp} us (encoder {encoder}) goes backwards in time from the previous packet at {previous} us")]
    TimestampBackwards {
        /// Packet timestamp, UNIX us.
        timestamp: TimestampUs,
        /// Packet encoder value.
        encoder: u16,
        /// Timestamp of the last accepted packet, UNIX us.
        previous: TimestampUs,
    },
    /// The rotation in progress already has a packet with this encoder value.
    #[error("azimuth packet at {timestamp} us repeats encoder {encoder}, already received at {first_timestamp} us in this rotation")]
    DuplicateEncoder {
        /// Packet timestamp, UNIX us.
        timestamp: TimestampUs,
        /// The repeated encoder value.
        encoder: u16,
        /// Timestamp of the packet first received with it, UNIX us.
        first_timestamp: TimestampUs,
    },
    /// Another encoder value of the rotation in progress already filled this azimuth slot:
    /// the sensor sends more azimuths per rotation than configured.
    #[error("azimuth packet at {timestamp} us: encoder {encoder} falls in azimuth slot {slot}, already filled by encoder {existing_encoder} in this rotation (does the sensor send more than azimuths_per_rotation = {azimuths_per_rotation}?)")]
    SlotTaken {
        /// Packet timestamp, UNIX us.
        timestamp: TimestampUs,
        /// Packet encoder value.
        encoder: u16,
        /// The slot (row) both fall in.
        slot: usize,
        /// The encoder value that filled the slot first.
        existing_encoder: u16,
        /// Configured azimuths per rotation.
        azimuths_per_rotation: usize,
    },
    /// A rotation missed more azimuths than allowed and was dropped (the packet that closed
    /// it was accepted and starts the next rotation).
    #[error("rotation starting at {first_timestamp} us dropped: {received} of {expected} azimuths received, at most {max_missing} may be missing")]
    IncompleteRotation {
        /// Timestamp of the rotation's first received packet, UNIX us.
        first_timestamp: TimestampUs,
        /// Azimuths received.
        received: usize,
        /// Azimuths per rotation.
        expected: usize,
        /// [`AssemblerConfig::max_missing_azimuths`].
        max_missing: usize,
    },
}

impl AssemblyError {
    /// True when the error rejected the packet being pushed (it changed nothing); false for
    /// [`AssemblyError::IncompleteRotation`] (the packet was accepted) and configuration
    /// errors.
    pub fn rejected_packet(&self) -> bool {
        !matches!(
            self,
            AssemblyError::IncompleteRotation { .. } | AssemblyError::InvalidConfig(_)
        )
    }
}

/// Counters since the assembler was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct AssemblerStats {
    /// Packets accepted.
    pub packets_accepted: usize,
    /// Packets rejected with an error.
    pub packets_rejected: usize,
    /// Scans emitted.
    pub scans_emitted: usize,
    /// Rows filled in (interpolated) in emitted scans.
    pub azimuths_filled: usize,
    /// Rotations dropped for missing too many azimuths.
    pub rotations_dropped: usize,
    /// Partial rotations discarded at start or after a silence (their first rows were
    /// never seen).
    pub partial_rotations_discarded: usize,
}

/// The rotation being filled: per-slot metadata and power.
#[derive(Debug)]
struct Rotation {
    /// Partial from the start (rows before its first packet were never seen): discarded
    /// when closed. Holds no power then.
    discard: bool,
    received: Vec<bool>,
    count: usize,
    timestamps: Vec<TimestampUs>,
    encoders: Vec<u16>,
    valid_bytes: Vec<u8>,
    /// `azimuths x bins`, empty when `discard`.
    power: Vec<u8>,
}

impl Rotation {
    fn new(config: &AssemblerConfig, discard: bool) -> Self {
        let n = config.azimuths_per_rotation;
        Rotation {
            discard,
            received: vec![false; n],
            count: 0,
            timestamps: vec![0; n],
            encoders: vec![0; n],
            valid_bytes: vec![FILLED_VALID_BYTE; n],
            power: if discard {
                Vec::new()
            } else {
                vec![0; n * config.bins]
            },
        }
    }

    fn insert(&mut self, slot: usize, packet: &AzimuthPacket<'_>) {
        self.received[slot] = true;
        self.count += 1;
        self.timestamps[slot] = packet.timestamp;
        self.encoders[slot] = packet.encoder;
        self.valid_bytes[slot] = packet.valid_byte;
        if !self.discard {
            let bins = packet.power.len();
            self.power[slot * bins..(slot + 1) * bins].copy_from_slice(packet.power);
        }
    }
}

/// Builds [`PolarScan`]s from azimuth packets pushed one at a time (see the module docs for
/// rotations, missing azimuths and bad packets).
#[derive(Debug)]
pub struct ScanAssembler {
    config: AssemblerConfig,
    current: Option<Rotation>,
    /// Timestamp and encoder of the last accepted packet.
    last: Option<(TimestampUs, u16)>,
    /// The next packet follows a start or a flush: rows before it were never seen.
    restart_pending: bool,
    stats: AssemblerStats,
}

impl ScanAssembler {
    /// An assembler for sensors laid out as `config` says.
    pub fn new(config: AssemblerConfig) -> Result<Self, AssemblyError> {
        config.validate()?;
        Ok(ScanAssembler {
            config,
            current: None,
            last: None,
            restart_pending: true,
            stats: AssemblerStats::default(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &AssemblerConfig {
        &self.config
    }

    /// Counters so far.
    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    /// Adds one azimuth. Returns the completed scan when this packet's encoder wraps below
    /// the previous one (the next rotation begins) or follows a silence longer than
    /// [`AssemblerConfig::max_azimuth_gap_us`]; `Ok(None)` otherwise, and when the closed
    /// rotation was a partial one from the start.
    ///
    /// Errors: a bad packet (wrong bin count, encoder out of range, timestamp before the
    /// previous packet's, an encoder or slot already filled in this rotation) is rejected and
    /// changes nothing; [`AssemblyError::IncompleteRotation`] reports that the rotation this
    /// packet closed missed too many azimuths and was dropped (the packet itself was
    /// accepted). Either way the assembler keeps going with the next packet.
    pub fn push(&mut self, packet: AzimuthPacket<'_>) -> Result<Option<PolarScan>, AssemblyError> {
        let slot = match self.check(&packet) {
            Ok(slot) => slot,
            Err(e) => {
                self.stats.packets_rejected += 1;
                return Err(e);
            }
        };
        let starts_rotation = self.starts_rotation(&packet);
        self.stats.packets_accepted += 1;
        let restarted = self.restart_pending
            || self
                .last
                .is_some_and(|(previous, _)| self.is_silence(previous, packet.timestamp));
        self.restart_pending = false;
        self.last = Some((packet.timestamp, packet.encoder));
        if !starts_rotation {
            if let Some(rotation) = self.current.as_mut() {
                rotation.insert(slot, &packet);
                return Ok(None);
            }
        }
        // Rows before this packet were never seen after a (re)start, unless it is the first
        // slot of its rotation.
        let mut next = Rotation::new(&self.config, restarted && slot != 0);
        next.insert(slot, &packet);
        match self.current.replace(next) {
            Some(closed) => self.close(closed),
            None => Ok(None),
        }
    }

    /// Closes the rotation in progress (at the end of a stream) and returns it as a scan when
    /// it is complete enough; the next packet counts as a restart (its rotation is kept only
    /// if it starts at the first azimuth), and must still not be older than the last one.
    /// Errors as [`AssemblyError::IncompleteRotation`] when it misses too many azimuths.
    pub fn flush(&mut self) -> Result<Option<PolarScan>, AssemblyError> {
        self.restart_pending = true;
        match self.current.take() {
            Some(rotation) => self.close(rotation),
            None => Ok(None),
        }
    }

    /// Validates a packet against the configuration and the state; returns its slot.
    fn check(&self, packet: &AzimuthPacket<'_>) -> Result<usize, AssemblyError> {
        let (timestamp, encoder) = (packet.timestamp, packet.encoder);
        if packet.power.len() != self.config.bins {
            return Err(AssemblyError::WrongBinCount {
                timestamp,
                encoder,
                found: packet.power.len(),
                expected: self.config.bins,
            });
        }
        if encoder >= self.config.encoder_size {
            return Err(AssemblyError::EncoderOutOfRange {
                timestamp,
                encoder,
                encoder_size: self.config.encoder_size,
            });
        }
        if let Some((previous, _)) = self.last {
            if timestamp < previous {
                return Err(AssemblyError::TimestampBackwards {
                    timestamp,
                    encoder,
                    previous,
                });
            }
        }
        let slot = self.config.slot(encoder);
        if !self.starts_rotation(packet) {
            if let Some(rotation) = &self.current {
                if rotation.received[slot] {
                    let existing_encoder = rotation.encoders[slot];
                    return Err(if existing_encoder == encoder {
                        AssemblyError::DuplicateEncoder {
                            timestamp,
                            encoder,
                            first_timestamp: rotation.timestamps[slot],
                        }
                    } else {
                        AssemblyError::SlotTaken {
                            timestamp,
                            encoder,
                            slot,
                            existing_encoder,
                            azimuths_per_rotation: self.config.azimuths_per_rotation,
                        }
                    });
                }
            }
        }
        Ok(slot)
    }

    /// Whether `packet` begins a new rotation: nothing in progress, the encoder wrapped below
    /// the previous packet's, or a silence before it.
    fn starts_rotation(&self, packet: &AzimuthPacket<'_>) -> bool {
        match (self.current.is_some(), self.last) {
            (true, Some((previous, encoder))) => {
                packet.encoder < encoder || self.is_silence(previous, packet.timestamp)
            }
            _ => true,
        }
    }

    fn is_silence(&self, previous: TimestampUs, timestamp: TimestampUs) -> bool {
        (timestamp as i128 - previous as i128) > self.config.max_azimuth_gap_us as i128
    }

    /// Turns a closed rotation into a scan, filling missing rows, or reports it dropped.
    fn close(&mut self, rotation: Rotation) -> Result<Option<PolarScan>, AssemblyError> {
        if rotation.discard {
            self.stats.partial_rotations_discarded += 1;
            return Ok(None);
        }
        let n = self.config.azimuths_per_rotation;
        let missing = n - rotation.count;
        if missing > self.config.max_missing_azimuths {
            self.stats.rotations_dropped += 1;
            let first_timestamp = (0..n)
                .find(|&s| rotation.received[s])
                .map_or(0, |s| rotation.timestamps[s]);
            return Err(AssemblyError::IncompleteRotation {
                first_timestamp,
                received: rotation.count,
                expected: n,
                max_missing: self.config.max_missing_azimuths,
            });
        }
        let scan = fill_missing(&self.config, rotation);
        self.stats.scans_emitted += 1;
        self.stats.azimuths_filled += missing;
        Ok(Some(scan))
    }
}

/// Builds the scan of a closed rotation, filling the slots no packet arrived for (see the
/// module docs for how).
fn fill_missing(config: &AssemblerConfig, mut r: Rotation) -> PolarScan {
    let n = config.azimuths_per_rotation;
    let bins = config.bins;
    let received: Vec<usize> = (0..n).filter(|&s| r.received[s]).collect();
    if let (Some(&first), Some(&last)) = (received.first(), received.last()) {
        let (t_first, t_last) = (r.timestamps[first] as i128, r.timestamps[last] as i128);
        for s in (0..n).filter(|&s| !r.received[s]) {
            // received neighbours in slot order; around the circle for the power
            let after = received.partition_point(|&x| x < s);
            let interior = after > 0 && after < received.len();
            let (a, b) = if interior {
                (received[after - 1], received[after])
            } else {
                (last, first)
            };
            let d = ((s + n - a) % n) as u32;
            let g = match ((b + n - a) % n) as u32 {
                0 => n as u32, // a single received row: copied
                g => g,
            };
            for k in 0..bins {
                let pa = r.power[a * bins + k] as u32;
                let pb = r.power[b * bins + k] as u32;
                r.power[s * bins + k] = ((pa * (g - d) + pb * d + g / 2) / g) as u8;
            }
            let timestamp = if interior {
                let (ta, tb) = (r.timestamps[a] as i128, r.timestamps[b] as i128);
                ta + ((tb - ta) * (s - a) as i128 + (b - a) as i128 / 2) / (b - a) as i128
            } else if last == first {
                t_first
            } else {
                let span = (last - first) as i128;
                let period = |rows: usize| ((t_last - t_first) * rows as i128 + span / 2) / span;
                if s < first {
                    t_first - period(first - s)
                } else {
                    t_last + period(s - last)
                }
            };
            r.timestamps[s] = timestamp.clamp(i64::MIN as i128, i64::MAX as i128) as i64;
            let nearest = if interior || s > last { a } else { first };
            let offset = (s as i64 - nearest as i64) * config.encoder_size as i64;
            let ticks = (2 * offset + n as i64).div_euclid(2 * n as i64);
            r.encoders[s] = (r.encoders[nearest] as i64 + ticks)
                .clamp(0, config.encoder_size as i64 - 1) as u16;
            r.valid_bytes[s] = FILLED_VALID_BYTE;
        }
    }
    PolarScan {
        timestamps: r.timestamps,
        encoders: r.encoders,
        valid_bytes: r.valid_bytes,
        power: r.power,
        bins,
        range_resolution: config.range_resolution,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const ROWS: usize = 16;
    const BINS: usize = 5;
    /// Encoder ticks per slot for 16 azimuths.
    const STEP: u16 = ENCODER_SIZE / ROWS as u16;

    fn config() -> AssemblerConfig {
        AssemblerConfig {
            azimuths_per_rotation: ROWS,
            bins: BINS,
            max_missing_azimuths: 3,
            // rows are 15 ms apart here: 4 lost rows are not yet a silence
            max_azimuth_gap_us: 100_000,
            ..AssemblerConfig::default()
        }
    }

    /// Consecutive synthetic rotations: encoders 13 + 350 i, bursty row times, varied power.
    fn rotations(count: usize) -> Vec<PolarScan> {
        (0..count)
            .map(|k| {
                let start = 1_547_131_046_353_776 + k as i64 * 250_000;
                PolarScan {
                    timestamps: (0..ROWS as i64)
                        .map(|i| start + i * 15_000 + (i % 4) * 37)
                        .collect(),
                    encoders: (0..ROWS as u16).map(|i| 13 + STEP * i).collect(),
                    valid_bytes: (0..ROWS)
                        .map(|i| if i == 7 && k == 1 { 3 } else { 255 })
                        .collect(),
                    power: (0..ROWS * BINS)
                        .map(|j| ((j as u64 * 2_654_435_761 + k as u64 * 97) >> 11) as u8)
                        .collect(),
                    bins: BINS,
                    range_resolution: DEFAULT_RANGE_RESOLUTION_M,
                }
            })
            .collect()
    }

    /// Pushes every packet, collecting scans and errors, then flushes.
    fn assemble<'a>(
        assembler: &mut ScanAssembler,
        stream: impl IntoIterator<Item = AzimuthPacket<'a>>,
    ) -> (Vec<PolarScan>, Vec<AssemblyError>) {
        let (mut scans, mut errors) = (Vec::new(), Vec::new());
        for packet in stream {
            match assembler.push(packet) {
                Ok(Some(scan)) => scans.push(scan),
                Ok(None) => {}
                Err(e) => errors.push(e),
            }
        }
        match assembler.flush() {
            Ok(Some(scan)) => scans.push(scan),
            Ok(None) => {}
            Err(e) => errors.push(e),
        }
        (scans, errors)
    }

    fn all_packets(scans: &[PolarScan]) -> Vec<AzimuthPacket<'_>> {
        scans.iter().flat_map(packets).collect()
    }

    #[test]
    fn packets_reassemble_into_the_same_scans() {
        let scans = rotations(3);
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, all_packets(&scans));
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(out, scans);
        let stats = assembler.stats();
        assert_eq!(stats.packets_accepted, 3 * ROWS);
        assert_eq!((stats.scans_emitted, stats.azimuths_filled), (3, 0));
        // the raw valid byte of a sender-interpolated row survives
        assert_eq!(out[1].valid_bytes[7], 3);
    }

    #[test]
    fn real_oxford_scans_round_trip_byte_for_byte() {
        let Some(tiny) = crate::test_data::oxford_tiny() else {
            return;
        };
        let dataset = crate::Dataset::open(tiny).unwrap();
        let scans: Vec<PolarScan> = (0..dataset.len())
            .map(|i| dataset.read_scan(i).unwrap())
            .collect();
        let mut assembler =
            ScanAssembler::new(AssemblerConfig::default()).expect("CTS350-X defaults");
        let started = std::time::Instant::now();
        let (out, errors) = assemble(&mut assembler, all_packets(&scans));
        eprintln!(
            "assembled {} real scans in {:.2} ms per scan",
            out.len(),
            started.elapsed().as_secs_f64() * 1e3 / scans.len() as f64
        );
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(out.len(), scans.len());
        for (a, b) in out.iter().zip(&scans) {
            assert_eq!(a.to_pixels(), b.to_pixels(), "scan {}", b.first_timestamp());
        }
        assert_eq!(out, scans);
    }

    #[test]
    fn a_dropped_azimuth_is_interpolated_from_its_neighbours_and_marked() {
        let scans = rotations(3);
        let mut stream = all_packets(&scans);
        stream.remove(ROWS + 5); // scan 1, row 5
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, stream);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(out.len(), 3);
        assert_eq!(
            (out[0].clone(), out[2].clone()),
            (scans[0].clone(), scans[2].clone())
        );
        let (got, want) = (&out[1], &scans[1]);
        got.validate(Path::new("assembled")).unwrap();
        assert_eq!(got.interpolated_rows(), want.interpolated_rows() + 1);
        assert!(!got.is_valid(5));
        assert_eq!(got.valid_bytes[5], FILLED_VALID_BYTE);
        assert_eq!(
            got.encoders[5], want.encoders[5],
            "the encoder the sensor would send"
        );
        let (t4, t6) = (want.timestamps[4], want.timestamps[6]);
        assert_eq!(got.timestamps[5], t4 + (t6 - t4 + 1) / 2);
        for k in 0..BINS {
            let (a, b) = (want.row(4)[k] as u16, want.row(6)[k] as u16);
            assert_eq!(got.row(5)[k] as u16, (a + b).div_ceil(2), "bin {k}");
        }
        for i in (0..ROWS).filter(|&i| i != 5) {
            assert_eq!(got.row(i), want.row(i));
            assert_eq!(
                (got.timestamps[i], got.encoders[i], got.valid_bytes[i]),
                (want.timestamps[i], want.encoders[i], want.valid_bytes[i])
            );
        }
        assert_eq!(assembler.stats().azimuths_filled, 1);
    }

    #[test]
    fn lost_first_and_last_rows_blend_across_the_wrap_and_extrapolate_time() {
        let scans = rotations(3);
        let mut stream = all_packets(&scans);
        // scan 1's last two rows and scan 2's first row
        stream.drain(2 * ROWS - 2..2 * ROWS + 1);
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, stream);
        assert!(errors.is_empty(), "{errors:?}");
        let (one, two) = (&out[1], &out[2]);
        for scan in [one, two] {
            scan.validate(Path::new("assembled")).unwrap();
        }
        assert_eq!(one.interpolated_rows(), 2 + 1); // row 7 was already marked by the sender
        assert_eq!(two.interpolated_rows(), 1);
        // scan 2 row 0 lies between row 15 and row 1 of the same rotation
        let want = &scans[2];
        for k in 0..BINS {
            let (a, b) = (want.row(15)[k] as u16, want.row(1)[k] as u16);
            assert_eq!(two.row(0)[k] as u16, (a + b).div_ceil(2));
        }
        assert_eq!(two.encoders[0], 13);
        assert!(two.timestamps[0] < want.timestamps[1]);
        let period = (want.timestamps[15] - want.timestamps[1]) as f64 / 14.0;
        assert!((two.timestamps[0] as f64 - (want.timestamps[1] as f64 - period)).abs() <= 1.0);
        // scan 1 rows 14 and 15: 1/3 and 2/3 of the way from row 13 to row 0
        let want = &scans[1];
        for k in 0..BINS {
            let (a, b) = (want.row(13)[k] as u32, want.row(0)[k] as u32);
            assert_eq!(one.row(14)[k] as u32, (2 * a + b + 1) / 3);
            assert_eq!(one.row(15)[k] as u32, (a + 2 * b + 1) / 3);
        }
        assert_eq!(&one.encoders[14..], &[13 + 14 * STEP, 13 + 15 * STEP]);
        assert!(
            one.timestamps[15] > one.timestamps[14] && one.timestamps[14] > want.timestamps[13]
        );
    }

    #[test]
    fn a_rotation_missing_too_many_azimuths_is_reported_and_dropped() {
        let scans = rotations(3);
        let mut stream = all_packets(&scans);
        stream.drain(ROWS + 2..ROWS + 6); // 4 > max 3
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let mut out = Vec::new();
        let mut dropped = Vec::new();
        for packet in stream {
            match assembler.push(packet) {
                Ok(Some(scan)) => out.push(scan),
                Ok(None) => {}
                Err(e) => dropped.push((packet, e)),
            }
        }
        out.extend(assembler.flush().unwrap());
        assert_eq!(out, vec![scans[0].clone(), scans[2].clone()]);
        assert_eq!(dropped.len(), 1);
        let (packet, error) = &dropped[0];
        assert_eq!(
            packet.timestamp, scans[2].timestamps[0],
            "reported by the wrap"
        );
        assert!(!error.rejected_packet());
        assert_eq!(
            *error,
            AssemblyError::IncompleteRotation {
                first_timestamp: scans[1].timestamps[0],
                received: ROWS - 4,
                expected: ROWS,
                max_missing: 3
            }
        );
        assert!(error.to_string().contains("12 of 16"), "{error}");
        assert_eq!(assembler.stats().rotations_dropped, 1);
    }

    #[test]
    fn bad_packets_are_rejected_with_what_is_wrong_and_the_stream_carries_on() {
        let scans = rotations(3);
        let good = all_packets(&scans);
        let short = [1u8; BINS - 1];
        let at = |i: usize| good[i];
        let garbage: Vec<(usize, AzimuthPacket<'_>, &str)> = vec![
            (
                3,
                AzimuthPacket {
                    power: &short,
                    ..at(3)
                },
                "has 4 range bins, expected 5",
            ),
            (
                4,
                AzimuthPacket {
                    encoder: 6000,
                    ..at(4)
                },
                "encoder 6000 out of range 0..5600",
            ),
            (
                20,
                AzimuthPacket {
                    timestamp: at(19).timestamp - 1,
                    ..at(20)
                },
                "goes backwards in time",
            ),
            (21, at(20), "repeats encoder"),
            (
                22,
                AzimuthPacket {
                    encoder: at(21).encoder + 1,
                    timestamp: at(21).timestamp,
                    ..at(21)
                },
                "already filled by encoder",
            ),
        ];
        let mut stream = good.clone();
        for (i, packet, _) in garbage.iter().rev() {
            stream.insert(*i, *packet);
        }
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, stream);
        assert_eq!(out, scans, "bad packets change nothing");
        assert_eq!(errors.len(), garbage.len());
        for (error, (_, _, what)) in errors.iter().zip(&garbage) {
            assert!(error.rejected_packet());
            assert!(error.to_string().contains(what), "{error} lacks {what:?}");
        }
        assert!(matches!(
            errors[0],
            AssemblyError::WrongBinCount {
                found: 4,
                expected: 5,
                ..
            }
        ));
        assert!(matches!(
            errors[1],
            AssemblyError::EncoderOutOfRange { encoder: 6000, .. }
        ));
        assert!(matches!(
            errors[2],
            AssemblyError::TimestampBackwards { .. }
        ));
        assert!(matches!(errors[3], AssemblyError::DuplicateEncoder { .. }));
        assert!(matches!(
            errors[4],
            AssemblyError::SlotTaken { slot: 5, .. }
        ));
        let stats = assembler.stats();
        assert_eq!(
            (stats.packets_rejected, stats.packets_accepted),
            (5, 3 * ROWS)
        );
    }

    #[test]
    fn the_partial_rotation_at_start_is_discarded_unless_it_starts_at_the_first_azimuth() {
        let scans = rotations(3);
        let stream = all_packets(&scans);
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, stream[1..].to_vec());
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(out, scans[1..]);
        assert_eq!(assembler.stats().partial_rotations_discarded, 1);
        // starting on slot 0 of a rotation keeps it
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, _) = assemble(&mut assembler, stream[ROWS..].to_vec());
        assert_eq!(out, scans[1..]);
        assert_eq!(assembler.stats().partial_rotations_discarded, 0);
    }

    #[test]
    fn a_silence_closes_the_rotation_and_restarts_the_stream() {
        let scans = rotations(4);
        let mut stream = all_packets(&scans);
        // the sensor goes quiet after scan 1 row 13 (rows 14, 15 lost), for 2 s,
        // and comes back mid-rotation (scan 2 row 2 onward are delayed)
        let resume = 2 * ROWS + 2;
        stream.drain(2 * ROWS - 2..resume);
        for p in &mut stream[2 * ROWS - 2..] {
            p.timestamp += 2_000_000;
        }
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, stream);
        assert!(errors.is_empty(), "{errors:?}");
        // scan 1 emitted with two filled rows; the partial scan 2 discarded; scan 3 kept
        assert_eq!(out.len(), 3);
        assert_eq!(out[0], scans[0]);
        assert_eq!(out[1].interpolated_rows(), 2 + 1);
        assert_eq!(&out[1].timestamps[..14], &scans[1].timestamps[..14]);
        assert_eq!(out[2].timestamps[0], scans[3].timestamps[0] + 2_000_000);
        assert_eq!(assembler.stats().partial_rotations_discarded, 1);
    }

    #[test]
    fn invalid_configurations_say_which_value_is_wrong() {
        let cases: [(AssemblerConfig, &str); 6] = [
            (
                AssemblerConfig {
                    bins: usize::MAX / 2,
                    ..config()
                },
                "bytes a scan may hold",
            ),
            (
                AssemblerConfig {
                    bins: 0,
                    ..config()
                },
                "bins is 0",
            ),
            (
                AssemblerConfig {
                    azimuths_per_rotation: 0,
                    ..config()
                },
                "azimuths_per_rotation is 0",
            ),
            (
                AssemblerConfig {
                    range_resolution: f64::NAN,
                    ..config()
                },
                "range_resolution",
            ),
            (
                AssemblerConfig {
                    max_missing_azimuths: ROWS,
                    ..config()
                },
                "max_missing_azimuths",
            ),
            (
                AssemblerConfig {
                    azimuths_per_rotation: 6000,
                    ..config()
                },
                "exceeds encoder_size",
            ),
        ];
        for (config, what) in cases {
            let msg = ScanAssembler::new(config).unwrap_err().to_string();
            assert!(msg.contains(what), "{msg} lacks {what}");
        }
        let defaults = AssemblerConfig::default();
        assert_eq!(
            (
                defaults.azimuths_per_rotation,
                defaults.bins,
                defaults.encoder_size
            ),
            (400, 3768, 5600)
        );
        assert_eq!(defaults.range_resolution, 0.0432);
    }

    #[test]
    fn malformed_scans_and_extreme_timestamps_do_not_panic() {
        let mut scan = rotations(1).remove(0);
        scan.power.truncate(3 * BINS + 2);
        assert_eq!(packets(&scan).len(), 3);
        scan.bins = 0;
        assert_eq!(packets(&scan).count(), ROWS);
        // at the end of time, with the last rows lost: their extrapolated times saturate
        let mut scan = rotations(1).remove(0);
        for (i, t) in scan.timestamps.iter_mut().enumerate() {
            *t = i64::MAX - 60 * (13 - i as i64).max(0);
        }
        let stream: Vec<_> = packets(&scan).take(ROWS - 2).collect();
        let mut assembler = ScanAssembler::new(config()).unwrap();
        let (out, errors) = assemble(&mut assembler, stream);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(
            out[0].timestamps[ROWS - 1],
            i64::MAX,
            "clamped, not wrapped"
        );
        out[0].validate(Path::new("assembled")).unwrap();
    }
}
