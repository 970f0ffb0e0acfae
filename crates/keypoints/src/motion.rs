//! Motion compensation of matched points with the per-azimuth row timestamps.
//!
//! Each azimuth row is measured from the sensor pose at its own time `t`, so a point seen at
//! azimuth `phi` is in the frame at `t(phi)`, not at the scan mid-time the ground truth refers
//! to. With a constant body twist `xi = log(T_{k-1,k}) / dt` (the current relative-pose
//! estimate over the time between the two scans' mid-times; x forward, y right, yaw positive
//! = right turn), the point in the mid-time frame is `T_mid_t * p` with
//! `T_mid_t = exp(s xi)` (SE(2) exponential), `s = t(phi) - t_mid`, `t(phi)` the timestamp
//! of the row the point's azimuth falls in.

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

    /// `p` moved into the mid-time frame given the body twist `(vx, vy, omega)` (m/s,
    /// rad/s; see [`velocity_of`]): `exp(s xi) * p`.
    pub fn compensate(&self, p: &Point2<f64>, velocity: &[f64; 3]) -> Point2<f64> {
        pose_after(velocity, self.offset_s(p)) * p
    }
}

/// How one scan was swept: its row timing and the constant body twist the sensor moved at
/// meanwhile. Two scans registered at any relative rotation (a loop closure, a map keyframe)
/// each need their own: the same wall is seen at different azimuths, so at different times
/// of each sweep, and the distortion no longer cancels as it nearly does between
/// consecutive scans on the same heading.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Row timing of the scan.
    pub timing: ScanTiming,
    /// Body twist `(vx, vy, omega)` during the sweep: m/s, m/s, rad/s, sensor frame (x
    /// forward, y right, omega positive = right turn); see [`velocity_of`].
    pub twist: [f64; 3],
}

impl Sweep {
    /// The sweep of `scan` at `twist` (`None` when the scan's timing is unusable).
    pub fn of(scan: &PolarScan, twist: [f64; 3]) -> Option<Self> {
        ScanTiming::of(scan).map(|timing| Sweep { timing, twist })
    }

    /// `p` moved into the scan's mid-time frame.
    pub fn compensate(&self, p: &Point2<f64>) -> Point2<f64> {
        self.timing.compensate(p, &self.twist)
    }

    /// Where the scan shows a point that is at `q` in its mid-time frame: the inverse of
    /// [`compensate`](Self::compensate) (the row's time taken at `q`'s azimuth, then once
    /// more at the azimuth found).
    pub fn distort(&self, q: &Point2<f64>) -> Point2<f64> {
        let at = |p: &Point2<f64>| pose_after(&self.twist, self.timing.offset_s(p)).inverse() * q;
        at(&at(q))
    }
}

/// `(sin theta / theta, (1 - cos theta) / theta)`, the coefficients of the SE(2) `V` matrix
/// `[[a, -b], [b, a]]` (series near zero).
fn v_coefficients(theta: f64) -> (f64, f64) {
    if theta.abs() < 1e-6 {
        (1.0 - theta * theta / 6.0, theta / 2.0)
    } else {
        (theta.sin() / theta, (1.0 - theta.cos()) / theta)
    }
}

/// `exp(s xi)`: the pose `s` seconds after the reference time, in the reference frame.
pub fn pose_after(velocity: &[f64; 3], s: f64) -> Pose2 {
    let theta = velocity[2] * s;
    let (ux, uy) = (velocity[0] * s, velocity[1] * s);
    let (a, b) = v_coefficients(theta);
    Pose2::new(Vector2::new(a * ux - b * uy, b * ux + a * uy), theta)
}

/// Body twist `(vx, vy, omega)` (m/s, rad/s) of the constant-velocity motion that moves by
/// `pose` in `dt_s` seconds: `log(pose) / dt_s` (zero when `dt_s <= 0`).
pub fn velocity_of(pose: &Pose2, dt_s: f64) -> [f64; 3] {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return [0.0; 3];
    }
    let theta = pose.rotation.angle();
    let t = pose.translation.vector;
    // V(theta)^-1 t.
    let (a, b) = v_coefficients(theta);
    let det = a * a + b * b;
    [
        (a * t.x + b * t.y) / det / dt_s,
        (-b * t.x + a * t.y) / det / dt_s,
        theta / dt_s,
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

    #[test]
    fn distorting_undoes_compensating() {
        let rows = 400;
        let scan = PolarScan {
            timestamps: (0..rows as i64).map(|i| i * 625).collect(),
            encoders: (0..rows).map(|i| (i * 14) as u16).collect(),
            valid_bytes: vec![255; rows],
            power: vec![0; rows * 4],
            bins: 4,
            range_resolution: 0.0432,
        };
        // 9 m/s turning at 20 deg/s
        let sweep = Sweep::of(&scan, [9.0, 0.1, 0.35]).unwrap();
        let mut worst = 0.0f64;
        for i in 2..71 {
            let a = i as f64 * 5.0f64.to_radians() + 0.01;
            for r in [10.0, 30.0, 80.0] {
                let p = Point2::new(r * a.cos(), r * a.sin());
                worst = worst.max((sweep.distort(&sweep.compensate(&p)) - p).norm());
            }
        }
        // away from the row where the sweep starts and ends (a point that moves across it
        // belongs to the other end of the sweep), within one row's motion: 0.6 ms is 6 mm
        // of travel and, at 80 m, 18 mm of turn
        assert!(worst < 0.03, "worst {worst} m");
    }

    #[test]
    fn the_twist_of_a_pose_integrates_back_to_it() {
        let pose = Pose2::new(Vector2::new(2.4, -0.3), -0.2);
        let v = velocity_of(&pose, 0.25);
        let back = pose_after(&v, 0.25);
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!((back.rotation.angle() - pose.rotation.angle()).abs() < 1e-12);
        // exp(a xi) exp(b xi) = exp((a + b) xi): a constant twist.
        let two = pose_after(&v, 0.1) * pose_after(&v, 0.15);
        assert!((two.translation.vector - pose.translation.vector).norm() < 1e-12);
        // A turning vehicle does not move straight: the first-order step would be off.
        let turn = Pose2::new(Vector2::new(2.5, 0.0), 0.3);
        let half = pose_after(&velocity_of(&turn, 0.25), 0.125);
        assert!(half.translation.y < -0.01, "{half}");
        assert_eq!(velocity_of(&pose, 0.0), [0.0; 3]);
    }
}
