//! One radar sweep in polar form, and its Oxford PNG encoding.
//!
//! PNG layout (DESIGN.md section 2): 8-bit grey, one row per azimuth; columns 0-7 an int64 LE
//! timestamp (UNIX us), columns 8-9 a uint16 LE encoder counter (azimuth = c / 5600 * 2 pi),
//! column 10 the valid byte (255 = real reading, anything else = interpolated by the driver),
//! then the power bins (uint8). Rows and bins are read from the image, never assumed.

use std::path::{Path, PathBuf};

use crate::error::{IoError, Result};
use crate::se2::{mid_timestamp, TimestampUs};

/// Encoder ticks per full turn of the Navtech CTS350-X.
pub const ENCODER_SIZE: u16 = 5600;
/// Range bin size used by the official SDK, metres (bin k is centred at `(k + 0.5) * res`).
pub const DEFAULT_RANGE_RESOLUTION_M: f64 = 0.0432;
/// Metadata bytes at the start of every PNG row (timestamp, encoder, valid).
pub const METADATA_COLUMNS: usize = 11;
/// The valid byte of a real (not interpolated) azimuth.
pub const VALID_BYTE: u8 = 255;

/// One radar sweep: per-azimuth metadata and the power returns, rows x bins.
#[derive(Debug, Clone, PartialEq)]
pub struct PolarScan {
    /// Per-azimuth timestamps, UNIX us (non-decreasing).
    pub timestamps: Vec<TimestampUs>,
    /// Per-azimuth encoder counters, `0..ENCODER_SIZE`.
    pub encoders: Vec<u16>,
    /// Per-azimuth raw valid bytes (255 = real reading; kept raw for a lossless round trip).
    pub valid_bytes: Vec<u8>,
    /// Power returns, row-major `rows x bins`, uint8 as recorded (the SDK uses power / 255).
    pub power: Vec<u8>,
    /// Range bins per azimuth.
    pub bins: usize,
    /// Metres per range bin; bin k is centred at `(k + 0.5) * range_resolution`.
    pub range_resolution: f64,
}

impl PolarScan {
    /// Number of azimuth rows.
    pub fn rows(&self) -> usize {
        self.timestamps.len()
    }

    /// Power bins of azimuth row `i`.
    pub fn row(&self, i: usize) -> &[u8] {
        &self.power[i * self.bins..(i + 1) * self.bins]
    }

    /// Azimuth of encoder counter `c`, radians in `[0, 2 pi)`, exactly as the SDK in f64:
    /// `c / 5600 * 2 pi`.
    pub fn encoder_to_azimuth(c: u16) -> f64 {
        c as f64 / ENCODER_SIZE as f64 * 2.0 * std::f64::consts::PI
    }

    /// Per-azimuth angles, radians (f64; the SDK returns these cast to f32).
    pub fn azimuths(&self) -> Vec<f64> {
        self.encoders
            .iter()
            .map(|&c| Self::encoder_to_azimuth(c))
            .collect()
    }

    /// Whether row `i` is a real reading (valid byte == 255) rather than interpolated.
    pub fn is_valid(&self, i: usize) -> bool {
        self.valid_bytes[i] == VALID_BYTE
    }

    /// Number of interpolated rows (valid byte != 255).
    pub fn interpolated_rows(&self) -> usize {
        self.valid_bytes
            .iter()
            .filter(|&&v| v != VALID_BYTE)
            .count()
    }

    /// Timestamp of the first row: the scan's name in the dataset (us).
    pub fn first_timestamp(&self) -> TimestampUs {
        self.timestamps[0]
    }

    /// Timestamp of the last row (us).
    pub fn last_timestamp(&self) -> TimestampUs {
        *self.timestamps.last().expect("a scan has at least one row")
    }

    /// Scan mid-time as used by the ground truth, `ceil((first + last) / 2)` (us).
    pub fn mid_timestamp(&self) -> TimestampUs {
        mid_timestamp(self.first_timestamp(), self.last_timestamp())
    }

    /// Range of the centre of bin `k`, metres.
    pub fn bin_range(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.range_resolution
    }

    /// Checks internal consistency (sizes, encoder range, time order); `source` names the
    /// origin of the data in the error.
    pub fn validate(&self, source: &Path) -> Result<()> {
        let bad = |reason: String| IoError::BadScan {
            path: source.to_path_buf(),
            reason,
        };
        let rows = self.timestamps.len();
        if rows == 0 {
            return Err(bad("scan has no azimuth rows".into()));
        }
        if self.bins == 0 {
            return Err(bad("scan has no range bins".into()));
        }
        if self.encoders.len() != rows || self.valid_bytes.len() != rows {
            return Err(bad(format!(
                "metadata lengths differ: {} timestamps, {} encoders, {} valid flags",
                rows,
                self.encoders.len(),
                self.valid_bytes.len()
            )));
        }
        if self.power.len() != rows * self.bins {
            return Err(bad(format!(
                "power has {} values, expected {} rows x {} bins",
                self.power.len(),
                rows,
                self.bins
            )));
        }
        if !(self.range_resolution.is_finite() && self.range_resolution > 0.0) {
            return Err(bad(format!(
                "range resolution {} is not a positive number",
                self.range_resolution
            )));
        }
        if let Some((i, &c)) = self
            .encoders
            .iter()
            .enumerate()
            .find(|(_, &c)| c >= ENCODER_SIZE)
        {
            return Err(bad(format!(
                "row {i}: encoder value {c} out of range 0..{ENCODER_SIZE}"
            )));
        }
        if let Some(i) = (1..rows).find(|&i| self.timestamps[i] < self.timestamps[i - 1]) {
            return Err(bad(format!(
                "row {i}: timestamp {} goes backwards from {} in row {}",
                self.timestamps[i],
                self.timestamps[i - 1],
                i - 1
            )));
        }
        Ok(())
    }

    /// Reads and validates an Oxford polar PNG; the range resolution is
    /// [`DEFAULT_RANGE_RESOLUTION_M`] unless changed afterwards.
    pub fn read_png(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
        Self::from_png_bytes(&bytes, path)
    }

    /// Decodes and validates an Oxford polar PNG held in memory; `source` names it in errors.
    pub fn from_png_bytes(bytes: &[u8], source: &Path) -> Result<Self> {
        let png_err = |reason: String| IoError::Png {
            path: source.to_path_buf(),
            reason,
        };
        let bad = |reason: String| IoError::BadScan {
            path: source.to_path_buf(),
            reason,
        };
        let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::IDENTITY);
        // A hostile header could ask for gigabytes; a real scan is ~1.5 MB.
        decoder.set_limits(png::Limits {
            bytes: 256 * 1024 * 1024,
        });
        let mut reader = decoder.read_info().map_err(|e| png_err(e.to_string()))?;
        let (color, depth) = reader.output_color_type();
        if color != png::ColorType::Grayscale || depth != png::BitDepth::Eight {
            return Err(bad(format!(
                "expected 8-bit greyscale, found {color:?} with {} bits",
                depth as u8
            )));
        }
        let info = reader.info();
        let (width, height) = (info.width as usize, info.height as usize);
        if width <= METADATA_COLUMNS {
            return Err(bad(format!(
                "image is {width} columns wide: needs more than the {METADATA_COLUMNS} metadata columns"
            )));
        }
        // Deflate cannot expand data more than ~1032:1: a header declaring far more pixels
        // than the file could hold is truncated, and allocating for it would waste memory.
        let raw_size = (width as u64 + 1) * height as u64;
        if raw_size > bytes.len() as u64 * 1100 + 65536 {
            return Err(png_err(format!(
                "truncated: the header declares {width} x {height} pixels but the file has only {} bytes",
                bytes.len()
            )));
        }
        let mut pixels = vec![0u8; reader.output_buffer_size()];
        let frame = reader
            .next_frame(&mut pixels)
            .map_err(|e| png_err(e.to_string()))?;
        let line = frame.line_size;
        if line != width {
            return Err(bad(format!(
                "unexpected line size {line} for width {width}"
            )));
        }
        let pixels = pixels
            .get(..width * height)
            .ok_or_else(|| bad(format!("decoded image is smaller than {width} x {height}")))?;
        Self::from_pixels(pixels, width, height, source)
    }

    /// Builds a scan from raw Oxford PNG pixel data (`height` rows of `width` bytes).
    pub fn from_pixels(pixels: &[u8], width: usize, height: usize, source: &Path) -> Result<Self> {
        if width <= METADATA_COLUMNS || pixels.len() != width * height {
            return Err(IoError::BadScan {
                path: source.to_path_buf(),
                reason: format!(
                    "{} bytes do not form {height} rows of {width} columns with power bins",
                    pixels.len()
                ),
            });
        }
        let bins = width - METADATA_COLUMNS;
        let mut scan = PolarScan {
            timestamps: Vec::with_capacity(height),
            encoders: Vec::with_capacity(height),
            valid_bytes: Vec::with_capacity(height),
            power: Vec::with_capacity(height * bins),
            bins,
            range_resolution: DEFAULT_RANGE_RESOLUTION_M,
        };
        for row in pixels.chunks_exact(width) {
            scan.timestamps
                .push(i64::from_le_bytes(row[0..8].try_into().expect("8 bytes")));
            scan.encoders.push(u16::from_le_bytes([row[8], row[9]]));
            scan.valid_bytes.push(row[10]);
            scan.power.extend_from_slice(&row[METADATA_COLUMNS..]);
        }
        scan.validate(source)?;
        Ok(scan)
    }

    /// The Oxford PNG pixel data of this scan (`rows` lines of `11 + bins` bytes).
    pub fn to_pixels(&self) -> Vec<u8> {
        let width = METADATA_COLUMNS + self.bins;
        let mut pixels = Vec::with_capacity(width * self.rows());
        for i in 0..self.rows() {
            pixels.extend_from_slice(&self.timestamps[i].to_le_bytes());
            pixels.extend_from_slice(&self.encoders[i].to_le_bytes());
            pixels.push(self.valid_bytes[i]);
            pixels.extend_from_slice(self.row(i));
        }
        pixels
    }

    /// Encodes this scan as an Oxford polar PNG (lossless: decoding gives the same scan).
    pub fn to_png_bytes(&self) -> Result<Vec<u8>> {
        let width = METADATA_COLUMNS + self.bins;
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, width as u32, self.rows() as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_compression(png::Compression::Fast);
            let mut writer = enc
                .write_header()
                .map_err(|e| IoError::InvalidArgument(format!("PNG header: {e}")))?;
            writer
                .write_image_data(&self.to_pixels())
                .map_err(|e| IoError::InvalidArgument(format!("PNG data: {e}")))?;
        }
        Ok(out)
    }

    /// Writes this scan as an Oxford polar PNG, atomically (temporary file, then rename).
    pub fn write_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        self.validate(path)?;
        let bytes = self.to_png_bytes()?;
        write_atomically(path, &bytes)
    }
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename, so readers never
/// see a half-written file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp: PathBuf = path.to_path_buf();
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    tmp.set_file_name(format!(".{name}.tmp{}", std::process::id()));
    // errors name the file the caller asked for, not the temporary
    std::fs::write(&tmp, bytes).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        IoError::io(path, e)
    })?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        IoError::io(path, e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(rows: usize, bins: usize) -> PolarScan {
        PolarScan {
            timestamps: (0..rows as i64).map(|i| 1_000_000 + 625 * i).collect(),
            encoders: (0..rows)
                .map(|i| (i * 14 + 13) as u16 % ENCODER_SIZE)
                .collect(),
            valid_bytes: (0..rows).map(|i| if i == 3 { 0 } else { 255 }).collect(),
            power: (0..rows * bins).map(|k| (k * 7 % 251) as u8).collect(),
            bins,
            range_resolution: DEFAULT_RANGE_RESOLUTION_M,
        }
    }

    #[test]
    fn png_round_trip_is_lossless() {
        let scan = synthetic(40, 100);
        let bytes = scan.to_png_bytes().unwrap();
        let back = PolarScan::from_png_bytes(&bytes, Path::new("mem.png")).unwrap();
        assert_eq!(back, scan);
        assert_eq!(back.to_pixels(), scan.to_pixels());
        assert_eq!(back.interpolated_rows(), 1);
        assert!(!back.is_valid(3));
    }

    #[test]
    fn encoder_out_of_range_is_reported_with_the_row() {
        let mut scan = synthetic(10, 20);
        scan.encoders[4] = 6000;
        let bytes = scan.to_png_bytes().unwrap();
        let err = PolarScan::from_png_bytes(&bytes, Path::new("x.png")).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("x.png") && msg.contains("row 4") && msg.contains("6000"),
            "{msg}"
        );
    }

    #[test]
    fn extreme_timestamps_decode_without_overflow() {
        // found by the polar_png fuzz target: the mid-time summed two i64 row timestamps
        let mut scan = synthetic(4, 5);
        scan.timestamps = vec![i64::MAX - 3, i64::MAX - 2, i64::MAX - 1, i64::MAX];
        let bytes = scan.to_png_bytes().unwrap();
        let back = PolarScan::from_png_bytes(&bytes, Path::new("big.png")).unwrap();
        assert_eq!(back.mid_timestamp(), i64::MAX - 1);
    }

    #[test]
    fn backwards_timestamps_are_reported() {
        let mut scan = synthetic(10, 20);
        scan.timestamps[6] = scan.timestamps[5] - 1;
        let bytes = scan.to_png_bytes().unwrap();
        let msg = PolarScan::from_png_bytes(&bytes, Path::new("t.png"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("row 6") && msg.contains("backwards"), "{msg}");
    }
}
