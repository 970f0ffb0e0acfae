//! Motion compensation of matched points with the per-azimuth row timestamps.
//!
//! Each azimuth row is measured from the sensor pose at its own time `t`, so a point seen at
//! azimuth `phi` is in the frame at `t(phi)`, not at the scan mid-time the ground truth refers
//! to. With a constant velocity (the current relative-pose estimate divided by the time between
//! the two scans' mid-times), the point in the mid-time frame is `T_mid_t * p` with
//! `T_mid_t = (v s, omega s)`, `s = t(phi) - t_mid` (first order in `s`).

use nalgebra::{Point2, Vector2};
use radar_io::{PolarScan, Pose2, TimestampUs};

/// Per-azimuth timing of one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanTiming {
    /// Scan mid-time, us.
    pub mid: TimestampUs,
    /// Azimuth of row 0, radians.
    first_azimuth: f64,
    /// Azimuth step between rows, radians.
    step: f64,
    /// Row time minus mid-time, seconds.
    offsets_s: Vec<f64>,
}

impl ScanTiming {
    /// Timing of `scan` (uniform azimuth spacing assumed, as the SDK does).
    pub fn of(scan: &PolarScan) -> Option<Self> {
        let az = scan.azimuths();
        if az.len() < 2 {
            return None;
        }
        let two_pi = 2.0 * std::f64::consts::PI;
        let step = (az[1] - az[0]).rem_euclid(two_pi);
        if step <= 0.0 {
            return None;
        }
        let mid = scan.mid_timestamp();
        Some(Self {
            mid,
            first_azimuth: az[0],
            step,
            offsets_s: scan
                .timestamps
                .iter()
                .map(|&t| (t - mid) as f64 * 1e-6)
                .collect(),
        })
    }

    /// Time of the row that saw sensor-frame point `p`, minus the mid-time, seconds.
    pub fn offset_s(&self, p: &Point2<f64>) -> f64 {
        let two_pi = 2.0 * std::f64::consts::PI;
        let phi = p.y.atan2(p.x).rem_euclid(two_pi);
        let n = self.offsets_s.len();
        let row = ((phi - self.first_azimuth).rem_euclid(two_pi) / self.step).round() as usize % n;
        self.offsets_s[row]
    }

    /// `p` moved into the mid-time frame given the velocity `(vx, vy, omega)` (m/s, rad/s).
    pub fn compensate(&self, p: &Point2<f64>, velocity: &[f64; 3]) -> Point2<f64> {
        let s = self.offset_s(p);
        Pose2::new(
            Vector2::new(velocity[0] * s, velocity[1] * s),
            velocity[2] * s,
        ) * p
    }
}

/// Velocity `(vx, vy, omega)` of a constant-velocity motion that moves by `pose` in `dt_s`.
pub fn velocity_of(pose: &Pose2, dt_s: f64) -> [f64; 3] {
    if dt_s <= 0.0 {
        return [0.0; 3];
    }
    [
        pose.translation.x / dt_s,
        pose.translation.y / dt_s,
        pose.rotation.angle() / dt_s,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_seen_after_mid_time_moves_forward_with_the_vehicle() {
        let rows = 400;
        let scan = PolarScan {
            timestamps: (0..rows as i64).map(|i| i * 625).collect(), // 0.25 s sweep
            encoders: (0..rows).map(|i| (i * 14) as u16).collect(),
            valid_bytes: vec![255; rows],
            power: vec![0; rows * 4],
            bins: 4,
            range_resolution: 0.0432,
        };
        let t = ScanTiming::of(&scan).unwrap();
        // Azimuth 0 is row 0 (first row, ~0.125 s before mid); azimuth 180 deg is mid.
        let ahead = Point2::new(10.0, 0.0);
        assert!((t.offset_s(&ahead) + 0.1247).abs() < 1e-3);
        let behind = Point2::new(-10.0, 0.0);
        assert!(t.offset_s(&behind).abs() < 1e-3);
        // 10 m/s forward: the point ahead was seen from 1.25 m behind the mid pose.
        let c = t.compensate(&ahead, &[10.0, 0.0, 0.0]);
        assert!((c.x - (10.0 - 1.247)).abs() < 0.01, "{c}");
    }
}
