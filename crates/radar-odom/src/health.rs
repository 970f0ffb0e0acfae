//! Per-frame health of the odometry: is the scan usable, and can its match be trusted?
//!
//! Every estimate of [`crate::DenseOdometry`] carries a [`FrameHealth`]: a [`Verdict`]
//! (`ok`, `doubtful`, `failed`) and the [`HealthReason`] behind it, from
//! - the scan itself ([`ScanCheck`]): blank (no power), saturated (most bins at 255),
//!   frozen (the same power as the previous scan under new timestamps: a stuck sensor),
//!   too few returns after masking, many interpolated azimuth rows;
//! - the match: a weak correlation peak, disagreement with the constant-velocity motion
//!   prior, or a velocity no vehicle reaches;
//! - the clock: a scan timed before the previous one (a sensor restart, its clock reset).
//!
//! What the odometry does with it (see [`crate::odometry`]): an unusable scan (`failed`
//! with a scan reason) never becomes the reference or a keyframe; its step is the
//! constant-velocity prediction with the covariance of [`HealthConfig::predicted_sigma_m`]
//! and [`HealthConfig::predicted_sigma_deg`]. A doubtful match is redone with a wide search
//! (Fourier-Mellin registration at any rotation, then the local matcher about its answer);
//! when that finds a better-supported pose the frame is `doubtful` / `recovered`. A step
//! whose velocity is implausible is replaced by the prediction (`failed` /
//! `implausible_motion`) and the motion prior and compensation are reset, so one bad match
//! never poisons the frames after it. Such a step (and a wide-search answer that moved
//! farther than any vehicle can in the time: a kidnap, a teleport in the data) carries the
//! covariance of a lost track, anything within the matcher's reach, so that a back end can
//! let a verified loop closure re-localise it. A scan timed before the previous one (a
//! sensor restart) is matched without a time step: no motion prior, its step never feeds
//! the motion model, `doubtful` / `clock_jump`.

use nalgebra::Matrix3;
use radar_io::PolarScan;
use serde::{Deserialize, Serialize};

use crate::error::OdomError;

/// How far an estimate can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// A normal match: the covariance describes the error.
    Ok,
    /// The match was usable but its evidence is weaker than usual, or it was recovered by
    /// the wide search; the covariance still holds, look at the reason.
    Doubtful,
    /// No match: the step is a prediction (constant velocity) with a large covariance.
    Failed,
}

/// Why a frame is not plainly `ok` (or `none` when it is).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HealthReason {
    /// Nothing to report.
    None,
    /// (failed) The scan has (almost) no power: a blank frame.
    Blank,
    /// (failed) Most bins are at full scale (255): a saturated frame.
    Saturated,
    /// (failed) The power is identical to the previous scan's under new timestamps: the
    /// sensor is stuck (a standing vehicle still sees speckle change).
    Frozen,
    /// (failed) Too few returns survive the mask to register anything.
    TooFewReturns,
    /// (doubtful) Many azimuth rows are interpolated (invalid) in the scan.
    InterpolatedRows,
    /// (doubtful) Weak match evidence (a low correlation peak, a yaw at the search edge, or
    /// for keypoints a failed fit); the wide search agreed or found nothing better.
    WeakPeak,
    /// (doubtful) The match disagrees with the constant-velocity prediction; the wide
    /// search agreed with the local match (a real abrupt manoeuvre) or found nothing.
    PriorDisagreement,
    /// (doubtful) The local search failed and the wide search (any rotation) gave the pose.
    Recovered,
    /// (failed) Every match gave a velocity beyond the motion-compensation limits (or the
    /// wide search a speed beyond them): the step is the prediction (or the wide search's
    /// answer) with the covariance of a lost track, the prior and compensation state are reset.
    ImplausibleMotion,
    /// (doubtful) The match's peak lay beyond the vehicle's reach of the constant-velocity
    /// prediction (traffic moving with us); the pose was read from the cells within reach
    /// (see [`crate::reach`]).
    HeldToReach,
    /// (doubtful) The scan is timed before the previous one: the sensor's clock jumped back
    /// (a restart). Matched without a motion prior; its step never feeds the motion model.
    ClockJump,
}

impl HealthReason {
    /// Every reason, in column order (for counting and documentation).
    pub const ALL: [HealthReason; 12] = [
        HealthReason::None,
        HealthReason::Blank,
        HealthReason::Saturated,
        HealthReason::Frozen,
        HealthReason::TooFewReturns,
        HealthReason::InterpolatedRows,
        HealthReason::WeakPeak,
        HealthReason::PriorDisagreement,
        HealthReason::Recovered,
        HealthReason::ImplausibleMotion,
        HealthReason::HeldToReach,
        HealthReason::ClockJump,
    ];

    /// The snake_case name used in CSV, JSON and MCAP (`none`, `blank`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            HealthReason::None => "none",
            HealthReason::Blank => "blank",
            HealthReason::Saturated => "saturated",
            HealthReason::Frozen => "frozen",
            HealthReason::TooFewReturns => "too_few_returns",
            HealthReason::InterpolatedRows => "interpolated_rows",
            HealthReason::WeakPeak => "weak_peak",
            HealthReason::PriorDisagreement => "prior_disagreement",
            HealthReason::Recovered => "recovered",
            HealthReason::ImplausibleMotion => "implausible_motion",
            HealthReason::HeldToReach => "held_to_reach",
            HealthReason::ClockJump => "clock_jump",
        }
    }

    /// Whether the reason makes the scan itself unusable (it must not become a reference).
    pub fn unusable_scan(self) -> bool {
        matches!(
            self,
            HealthReason::Blank
                | HealthReason::Saturated
                | HealthReason::Frozen
                | HealthReason::TooFewReturns
        )
    }
}

impl Verdict {
    /// The snake_case name used in CSV, JSON and MCAP (`ok`, `doubtful`, `failed`).
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Doubtful => "doubtful",
            Verdict::Failed => "failed",
        }
    }
}

/// The health of one odometry estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FrameHealth {
    /// How far the estimate can be trusted.
    pub verdict: Verdict,
    /// Why (`none` for `ok`).
    pub reason: HealthReason,
}

impl FrameHealth {
    /// A normal frame.
    pub const OK: FrameHealth = FrameHealth {
        verdict: Verdict::Ok,
        reason: HealthReason::None,
    };

    /// A doubtful frame for `reason`.
    pub fn doubtful(reason: HealthReason) -> Self {
        FrameHealth {
            verdict: Verdict::Doubtful,
            reason,
        }
    }

    /// A failed frame for `reason`.
    pub fn failed(reason: HealthReason) -> Self {
        FrameHealth {
            verdict: Verdict::Failed,
            reason,
        }
    }

    /// The worse of two verdicts (the first reason on a tie).
    pub fn worst(self, other: FrameHealth) -> FrameHealth {
        if other.verdict > self.verdict {
            other
        } else {
            self
        }
    }
}

impl std::fmt::Display for FrameHealth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.verdict.as_str(), self.reason.as_str())
    }
}

/// Thresholds of the health checks and the recovery (TOML section `[health]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HealthConfig {
    /// Check scans and matches at all (default true); false reports every frame `ok` and
    /// never recovers.
    pub enabled: bool,
    /// A scan whose share of bins at 255 exceeds this is saturated (default 0.5; real
    /// Oxford scans have well under 0.01).
    pub saturated_fraction: f64,
    /// A scan whose mean power (0..1, power / 255) is below this is blank (default 0.002;
    /// real scans are about 0.2, simulated ones 0.05 or more).
    pub blank_mean_power: f64,
    /// A scan identical to the previous one (power bytes) under new timestamps is frozen
    /// (default true).
    pub detect_frozen: bool,
    /// A masked image with fewer non-zero pixels than this has too few returns
    /// (default 50).
    pub min_image_pixels: usize,
    /// A scan with more than this share of interpolated (invalid) azimuth rows is doubtful
    /// (default 0.2).
    pub max_interpolated_fraction: f64,
    /// A match whose peak normalised correlation is below this is weak and triggers the
    /// wide search (default 0.05).
    pub min_peak_correlation: f64,
    /// A step whose yaw is within this of the matcher's yaw search limit
    /// (`matcher.theta_max_rad`, 15 deg by default), degrees, is doubtful and triggers the
    /// wide search: a larger rotation lands at the edge (default 1.5).
    pub yaw_edge_margin_deg: f64,
    /// A step farther than this from the constant-velocity prediction triggers the wide
    /// search, metres (default 2.0; braking at 8 m/s^2 moves 0.5 m per 4 Hz scan).
    pub prior_gate_m: f64,
    /// The same in yaw, degrees (default 10).
    pub prior_gate_deg: f64,
    /// Redo a weak or disagreeing match with a wide search (Fourier-Mellin at any rotation,
    /// then the local matcher about it); default true.
    pub wide_search: bool,
    /// The wide search's answer replaces the local one only when its rotation confidence
    /// (highest over second rotation peak) is at least this (default 1.0: any; the
    /// correlation peak of [`Self::wide_min_peak_gain`] decides).
    pub wide_min_rotation_confidence: f64,
    /// ... and its normalised correlation peak at least this many times the local
    /// match's (default 1.2; an implausible local match needs no gain).
    pub wide_min_peak_gain: f64,
    /// Standard deviation of a predicted (constant-velocity) step in x and y, metres
    /// (default 1.5).
    pub predicted_sigma_m: f64,
    /// ... and in yaw, degrees (default 10).
    pub predicted_sigma_deg: f64,
    /// A wide-search answer whose translation standard deviation (its larger axis) exceeds
    /// this, metres, is no recovery but a lost track: the scan shows a place the previous
    /// one hardly overlaps (a kidnap). The step is `failed` with the covariance of a lost
    /// track (anything within the matcher's reach), so that a loop closure can place it
    /// (default 1.0; a recovered pivot's is about 0.1, a normal match's 0.02-0.2).
    pub lost_sigma_m: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        HealthConfig {
            enabled: true,
            saturated_fraction: 0.5,
            blank_mean_power: 0.002,
            detect_frozen: true,
            min_image_pixels: 50,
            max_interpolated_fraction: 0.2,
            min_peak_correlation: 0.05,
            yaw_edge_margin_deg: 1.5,
            prior_gate_m: 2.0,
            prior_gate_deg: 10.0,
            wide_search: true,
            wide_min_rotation_confidence: 1.0,
            wide_min_peak_gain: 1.2,
            predicted_sigma_m: 1.5,
            predicted_sigma_deg: 10.0,
            lost_sigma_m: 1.0,
        }
    }
}

impl HealthConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        for (v, name, lo, hi) in [
            (self.saturated_fraction, "saturated_fraction", 0.0, 1.0),
            (self.blank_mean_power, "blank_mean_power", 0.0, 1.0),
            (
                self.max_interpolated_fraction,
                "max_interpolated_fraction",
                0.0,
                1.0,
            ),
            (self.min_peak_correlation, "min_peak_correlation", 0.0, 1.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(OdomError::Config(format!(
                    "health.{name} = {v} must be in [{lo}, {hi}]"
                )));
            }
        }
        for (v, name) in [
            (self.prior_gate_m, "prior_gate_m"),
            (self.prior_gate_deg, "prior_gate_deg"),
            (self.wide_min_peak_gain, "wide_min_peak_gain"),
            (self.yaw_edge_margin_deg, "yaw_edge_margin_deg"),
            (self.predicted_sigma_m, "predicted_sigma_m"),
            (self.predicted_sigma_deg, "predicted_sigma_deg"),
            (self.lost_sigma_m, "lost_sigma_m"),
            (
                self.wide_min_rotation_confidence,
                "wide_min_rotation_confidence",
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(OdomError::Config(format!(
                    "health.{name} = {v} must be positive"
                )));
            }
        }
        Ok(())
    }

    /// The covariance of a predicted step: `predicted_sigma_m` in x and y,
    /// `predicted_sigma_deg` in yaw, uncorrelated.
    pub fn predicted_covariance(&self) -> Matrix3<f64> {
        let s = self.predicted_sigma_m * self.predicted_sigma_m;
        let r = self.predicted_sigma_deg.to_radians().powi(2);
        Matrix3::from_diagonal(&nalgebra::Vector3::new(s, s, r))
    }
}

/// Scan-level checks: blank, saturated, frozen, interpolated rows. Keeps a fingerprint of
/// the previous scan's power for the frozen check.
#[derive(Debug, Clone, Default)]
pub struct ScanCheck {
    previous: Option<(u64, i64)>,
}

impl ScanCheck {
    /// Checks `scan` against `config` (and the previous scan checked, for `frozen`); `None`
    /// when it is fine. The worst finding wins: blank, saturated, frozen (failed), then
    /// interpolated rows (doubtful).
    pub fn check(&mut self, config: &HealthConfig, scan: &PolarScan) -> Option<FrameHealth> {
        if !config.enabled || scan.power.is_empty() {
            self.previous = None;
            return None;
        }
        let stats = power_stats(&scan.power);
        let previous = self
            .previous
            .replace((stats.fingerprint, scan.first_timestamp()));
        let fingerprint = stats.fingerprint;
        let n = scan.power.len() as f64;
        let (sum, full) = (stats.sum, stats.full);
        if (sum as f64 / 255.0 / n) < config.blank_mean_power {
            return Some(FrameHealth::failed(HealthReason::Blank));
        }
        if full as f64 / n > config.saturated_fraction {
            return Some(FrameHealth::failed(HealthReason::Saturated));
        }
        if config.detect_frozen {
            if let Some((f, t)) = previous {
                if f == fingerprint && t != scan.first_timestamp() {
                    return Some(FrameHealth::failed(HealthReason::Frozen));
                }
            }
        }
        let rows = scan.rows().max(1) as f64;
        if scan.interpolated_rows() as f64 / rows > config.max_interpolated_fraction {
            return Some(FrameHealth::doubtful(HealthReason::InterpolatedRows));
        }
        None
    }

    /// Forgets the previous scan.
    pub fn reset(&mut self) {
        self.previous = None;
    }
}

/// What one pass over the power bytes gives the scan checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct PowerStats {
    /// A 64-bit fingerprint (FNV-1a over 8-byte words): equal for identical scans; two
    /// different scans collide with probability about 2^-64.
    fingerprint: u64,
    /// Sum of the power bytes.
    sum: u64,
    /// Number of bytes at full scale (255).
    full: usize,
}

/// Fingerprint, sum and full-scale count of the power bytes, in two passes that the
/// compiler vectorises with baseline SSE2: the sum and the count in 16 narrow lanes per block,
/// the fingerprint over four interleaved words so that its multiplies do not wait on each
/// other (one pass with one hash chain and word tricks took 6 % of `radar-slam odometry`).
fn power_stats(power: &[u8]) -> PowerStats {
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut lanes = [
        0xcbf2_9ce4_8422_2325 ^ power.len() as u64,
        0x9e37_79b9_7f4a_7c15,
        0xc2b2_ae3d_27d4_eb4f,
        0x1656_67b1_9e37_79f9,
    ];
    let mut blocks = power.chunks_exact(32);
    for block in &mut blocks {
        for (lane, word) in lanes.iter_mut().zip(block.chunks_exact(8)) {
            let w = u64::from_le_bytes(word.try_into().expect("8 bytes"));
            *lane = (*lane ^ w).wrapping_mul(PRIME);
            *lane ^= *lane >> 29;
        }
    }
    for &b in blocks.remainder() {
        lanes[0] = (lanes[0] ^ b as u64).wrapping_mul(PRIME);
    }
    let fingerprint = lanes
        .iter()
        .fold(0u64, |h, &l| (h.rotate_left(23) ^ l).wrapping_mul(PRIME));
    // 255 rows of 16 bytes per block: a u8 lane counts at most 255 full bytes and a u16
    // lane sums at most 255 * 255
    let (mut sum, mut full) = (0u64, 0usize);
    for block in power.chunks(255 * 16) {
        let mut sums = [0u16; 16];
        let mut fulls = [0u8; 16];
        let mut rows = block.chunks_exact(16);
        for row in &mut rows {
            for k in 0..16 {
                sums[k] += row[k] as u16;
                fulls[k] += (row[k] == 255) as u8;
            }
        }
        sum += sums.iter().map(|&v| v as u64).sum::<u64>();
        full += fulls.iter().map(|&v| v as usize).sum::<usize>();
        for &b in rows.remainder() {
            sum += b as u64;
            full += (b == 255) as usize;
        }
    }
    PowerStats {
        fingerprint,
        sum,
        full,
    }
}

/// Counts the non-zero pixels of a masked image (too few returns to register below
/// [`HealthConfig::min_image_pixels`]).
pub(crate) fn nonzero_pixels(image: &ndarray::Array2<f32>) -> usize {
    image.iter().filter(|&&v| v > 0.0).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(power: impl Fn(usize, usize) -> u8, t0: i64) -> PolarScan {
        let (rows, bins) = (400usize, 500usize);
        PolarScan {
            timestamps: (0..rows as i64).map(|i| t0 + i * 625).collect(),
            encoders: (0..rows).map(|i| (i * 14) as u16).collect(),
            valid_bytes: vec![255; rows],
            power: (0..rows * bins)
                .map(|k| power(k / bins, k % bins))
                .collect(),
            bins,
            range_resolution: 0.0438,
        }
    }

    #[test]
    fn blank_saturated_and_frozen_scans_are_found() {
        let config = HealthConfig::default();
        let mut check = ScanCheck::default();
        let texture = |i: usize, j: usize| ((i * 31 + j * 17) % 97) as u8;
        assert_eq!(check.check(&config, &scan(texture, 0)), None);
        let other = |i: usize, j: usize| ((i * 13 + j * 7) % 89) as u8;
        assert_eq!(check.check(&config, &scan(other, 250_000)), None);
        // the same power again under new timestamps: frozen
        assert_eq!(
            check.check(&config, &scan(other, 500_000)),
            Some(FrameHealth::failed(HealthReason::Frozen))
        );
        assert_eq!(
            check.check(&config, &scan(|_, _| 0, 750_000)),
            Some(FrameHealth::failed(HealthReason::Blank))
        );
        assert_eq!(
            check.check(&config, &scan(|_, _| 255, 1_000_000)),
            Some(FrameHealth::failed(HealthReason::Saturated))
        );
        let mut half = scan(texture, 1_250_000);
        half.valid_bytes[..200].fill(0);
        assert_eq!(
            check.check(&config, &half),
            Some(FrameHealth::doubtful(HealthReason::InterpolatedRows))
        );
        let off = HealthConfig {
            enabled: false,
            ..config
        };
        assert_eq!(check.check(&off, &scan(|_, _| 255, 1_500_000)), None);
    }

    #[test]
    fn power_stats_match_the_plain_sums() {
        // lengths not a multiple of the 32-byte block, runs of 255
        for (len, seed) in [(0usize, 1u64), (7, 2), (8, 3), (1029, 4), (200_001, 5)] {
            let mut x = seed;
            let power: Vec<u8> = (0..len)
                .map(|k| {
                    x = x
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    if k % 11 < 3 {
                        255
                    } else {
                        (x >> 56) as u8
                    }
                })
                .collect();
            let s = power_stats(&power);
            assert_eq!(s.sum, power.iter().map(|&p| p as u64).sum::<u64>());
            assert_eq!(s.full, power.iter().filter(|&&p| p == 255).count());
            // one changed byte anywhere (each lane, the remainder) changes the fingerprint
            for at in [0, len / 3, len / 2 + 9, len.saturating_sub(1)] {
                let mut other = power.clone();
                if let Some(p) = other.get_mut(at) {
                    *p ^= 1;
                    assert_ne!(power_stats(&other).fingerprint, s.fingerprint, "{len} {at}");
                }
            }
        }
        let full = vec![255u8; 4096];
        assert_eq!(power_stats(&full).sum, 255 * 4096);
        assert_eq!(power_stats(&full).full, 4096);
    }

    #[test]
    fn the_worst_verdict_wins_and_names_round_trip() {
        let a = FrameHealth::doubtful(HealthReason::WeakPeak);
        let b = FrameHealth::failed(HealthReason::Saturated);
        assert_eq!(a.worst(b), b);
        assert_eq!(b.worst(a), b);
        assert_eq!(FrameHealth::OK.worst(a), a);
        #[derive(Serialize)]
        struct W {
            r: HealthReason,
        }
        for r in HealthReason::ALL {
            let text = toml::to_string(&W { r }).unwrap();
            assert_eq!(text.trim(), format!("r = \"{}\"", r.as_str()));
        }
    }
}
