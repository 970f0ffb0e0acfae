//! Motion compensation: undoing the distortion of a scan swept while the vehicle moves.
//!
//! A spinning radar measures azimuth row `i` at its own time `t_i` (per-azimuth timestamps of
//! the [`PolarScan`]), so at 10 m/s the first and last rows of a 4 Hz scan are seen from
//! poses 2.5 m apart. With a constant body velocity `xi = (vx, vy, yaw rate)` in the sensor
//! frame (x forward, y right, yaw positive = right turn), the sensor pose at time `t` in the
//! reference frame (the sensor at the reference time `t_ref`, by default the scan mid-time
//! that the ground truth uses) is `T_ref_t = exp((t - t_ref) xi)` (SE(2) exponential). A
//! return at azimuth `theta` and range `r` in row `i` lies at
//! `p_ref = T_ref_ti * r (cos theta, sin theta)`.
//!
//! - [`Velocity`]: the twist, e.g. from the previous relative pose over its time span.
//! - [`undistort_point`] / [`undistorted_points`]: compensated positions of returns.
//! - [`MotionCompensatedGrid`]: a polar -> Cartesian conversion whose pixels are positions
//!   in the reference frame (each pixel's azimuth row, hence time, is found by a short
//!   fixed-point iteration), with the SDK's grid layout and bilinear sampling; with zero
//!   velocity it matches radar-io's Cartesian conversion.

use nalgebra::{Point2, Vector2};
use ndarray::Array2;
use radar_io::cartesian::{CartesianConfig, PolarSample};
use radar_io::{PolarScan, Pose2, RelativePose, TimestampUs};
use rayon::prelude::*;

/// Options of motion compensation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct MotionCompensationConfig {
    /// Compensate at all (off: the plain conversion). Default true.
    pub enabled: bool,
    /// Fixed-point iterations that find each Cartesian pixel's azimuth row (and so its
    /// time) under motion. Default 2 (at 10 m/s and 0.5 rad/s the second moves a point by
    /// well under a millimetre).
    pub iterations: usize,
    /// Reject velocities above this speed, m/s (a bad previous estimate must not fold the
    /// image). Default 60.
    pub max_speed_mps: f64,
    /// Reject yaw rates above this, rad/s. Default 3.
    pub max_yaw_rate_rps: f64,
}

impl Default for MotionCompensationConfig {
    fn default() -> Self {
        MotionCompensationConfig {
            enabled: true,
            iterations: 2,
            max_speed_mps: 60.0,
            max_yaw_rate_rps: 3.0,
        }
    }
}

/// Why a scan could not be compensated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// The velocity is not finite or beyond the configured limits.
    #[error("implausible velocity {0:?} (limits in MotionCompensationConfig)")]
    ImplausibleVelocity(Velocity),
    /// The polar data or the scan does not fit the grid.
    #[error("{0}")]
    Mismatch(String),
    /// The scan has fewer than 2 rows, or its azimuths are not increasing.
    #[error("scan cannot be compensated: {0}")]
    BadScan(String),
}

/// A constant body twist in the sensor frame: metres per second forward (`vx`) and right
/// (`vy`), radians per second of yaw (positive = right turn).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Velocity {
    /// Forward speed, m/s.
    pub vx: f64,
    /// Rightward speed, m/s.
    pub vy: f64,
    /// Yaw rate, rad/s (positive turns x towards y).
    pub yaw_rate: f64,
}

impl Velocity {
    /// No motion.
    pub fn zero() -> Self {
        Velocity::default()
    }

    /// The constant twist that moves by `pose` (`T_{k-1,k}`) in `dt_s` seconds: the SE(2)
    /// logarithm of `pose` divided by `dt_s`. Zero when `dt_s` is not positive.
    pub fn from_relative_pose(pose: &Pose2, dt_s: f64) -> Self {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Velocity::zero();
        }
        let theta = pose.rotation.angle();
        let t = pose.translation.vector;
        // V(theta)^-1 t, V = [[a, -b], [b, a]] with a = sin/theta, b = (1 - cos)/theta
        let (a, b) = v_coefficients(theta);
        let det = a * a + b * b;
        let (ux, uy) = ((a * t.x + b * t.y) / det, (-b * t.x + a * t.y) / det);
        Velocity {
            vx: ux / dt_s,
            vy: uy / dt_s,
            yaw_rate: theta / dt_s,
        }
    }

    /// The twist of a relative pose over its mid-time span (`source_timestamp -
    /// destination_timestamp`), e.g. the previous odometry estimate.
    pub fn from_relative(relative: &RelativePose) -> Self {
        let dt = (relative.source_timestamp - relative.destination_timestamp) as f64 * 1e-6;
        Self::from_relative_pose(&relative.pose, dt)
    }

    /// `T_ref_t = exp(dt_s * xi)`: the sensor pose `dt_s` seconds after the reference time,
    /// in the reference frame.
    pub fn pose_after(&self, dt_s: f64) -> Pose2 {
        let theta = self.yaw_rate * dt_s;
        let (ux, uy) = (self.vx * dt_s, self.vy * dt_s);
        let (a, b) = v_coefficients(theta);
        Pose2::new(Vector2::new(a * ux - b * uy, b * ux + a * uy), theta)
    }

    /// Speed, m/s.
    pub fn speed(&self) -> f64 {
        self.vx.hypot(self.vy)
    }

    /// Whether the twist is finite and within `config`'s speed and yaw-rate limits (what
    /// a vehicle can do; a failed match can give far more).
    pub fn is_plausible(&self, config: &MotionCompensationConfig) -> bool {
        self.check(config).is_ok()
    }

    fn check(&self, config: &MotionCompensationConfig) -> Result<(), MotionError> {
        let finite = self.vx.is_finite() && self.vy.is_finite() && self.yaw_rate.is_finite();
        if !finite
            || self.speed() > config.max_speed_mps
            || self.yaw_rate.abs() > config.max_yaw_rate_rps
        {
            return Err(MotionError::ImplausibleVelocity(*self));
        }
        Ok(())
    }
}

/// `(sin(theta) / theta, (1 - cos(theta)) / theta)`, with series near 0.
fn v_coefficients(theta: f64) -> (f64, f64) {
    if theta.abs() < 1e-6 {
        (1.0 - theta * theta / 6.0, 0.5 * theta)
    } else {
        (theta.sin() / theta, (1.0 - theta.cos()) / theta)
    }
}

/// The position in the reference frame (metres) of a return at `range_m` and `azimuth_rad`
/// measured `time_offset_s` after the reference time.
pub fn undistort_point(
    range_m: f64,
    azimuth_rad: f64,
    time_offset_s: f64,
    velocity: &Velocity,
) -> Vector2<f64> {
    let p = Point2::new(range_m * azimuth_rad.cos(), range_m * azimuth_rad.sin());
    (velocity.pose_after(time_offset_s) * p).coords
}

/// One return with its compensated position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompensatedPoint {
    /// Azimuth row of the return.
    pub row: usize,
    /// Range bin of the return.
    pub bin: usize,
    /// Power (`power / 255`).
    pub power: f32,
    /// Position in the reference frame, metres (x forward, y right).
    pub position: Vector2<f64>,
}

/// Compensated positions of every return with power `>= min_power` (bin centres at
/// `(k + 0.5) * range_resolution`), referenced to `reference_us` (e.g. the scan's
/// `mid_timestamp()`).
pub fn undistorted_points(
    scan: &PolarScan,
    velocity: &Velocity,
    reference_us: TimestampUs,
    min_power: u8,
) -> Vec<CompensatedPoint> {
    let azimuths = scan.azimuths();
    let mut out = Vec::new();
    for (row, &azimuth) in azimuths.iter().enumerate() {
        let dt = (scan.timestamps[row] - reference_us) as f64 * 1e-6;
        let pose = velocity.pose_after(dt);
        let (s, c) = azimuth.sin_cos();
        for (bin, &power) in scan.row(row).iter().enumerate() {
            if power < min_power {
                continue;
            }
            let r = scan.bin_range(bin);
            out.push(CompensatedPoint {
                row,
                bin,
                power: power as f32 / 255.0,
                position: (pose * Point2::new(r * c, r * s)).coords,
            });
        }
    }
    out
}

/// Polar -> Cartesian conversion into the reference frame of a moving sensor.
///
/// The grid is radar-io's (SDK) layout: pixel (row i, col j) at `x = (c - i) * res`,
/// `y = (j - c) * res`, `c = (w - 1) / 2`; bilinear between range bins and azimuth rows,
/// with interpolation across the wrap-around between the last and first rows when the
/// configuration asks for it; zero outside the data.
#[derive(Debug)]
pub struct MotionCompensatedGrid {
    cartesian: CartesianConfig,
    config: MotionCompensationConfig,
    /// Spacing of the exactly located pixels under motion (default 4; 1 = every pixel).
    node_spacing_px: usize,
    /// Scratch for the coarse grid of exactly located pixels (reused across scans).
    nodes: std::sync::Mutex<Vec<(f64, f64)>>,
}

impl Clone for MotionCompensatedGrid {
    /// The same converter (with its own scratch).
    fn clone(&self) -> Self {
        Self {
            cartesian: self.cartesian,
            config: self.config,
            node_spacing_px: self.node_spacing_px,
            nodes: std::sync::Mutex::new(Vec::new()),
        }
    }
}

/// Per-scan quantities the conversion needs.
struct ScanTiming {
    rows: usize,
    bins: usize,
    range_resolution: f64,
    az0: f64,
    az_step: f64,
    /// `T_ref_ti` of each row as (x, y, cos yaw, sin yaw), for interpolation without trig.
    row_poses: Vec<[f64; 4]>,
}

impl ScanTiming {
    /// Timing of `scan` whose polar data holds the first `bins` bins of every row.
    fn new(
        scan: &PolarScan,
        bins: usize,
        velocity: &Velocity,
        reference_us: TimestampUs,
    ) -> Result<Self, MotionError> {
        let rows = scan.rows();
        if rows < 2 || scan.bins < 2 {
            return Err(MotionError::BadScan(format!(
                "{rows} rows x {} bins; need at least 2 x 2",
                scan.bins
            )));
        }
        let azimuths = scan.azimuths();
        let az_step = azimuths[1] - azimuths[0];
        if az_step.is_nan() || az_step <= 0.0 {
            return Err(MotionError::BadScan(format!(
                "azimuths of rows 0 and 1 are not increasing ({} -> {} rad)",
                azimuths[0], azimuths[1]
            )));
        }
        let row_poses = scan
            .timestamps
            .iter()
            .map(|&t| {
                let p = velocity.pose_after((t - reference_us) as f64 * 1e-6);
                [
                    p.translation.x,
                    p.translation.y,
                    p.rotation.re,
                    p.rotation.im,
                ]
            })
            .collect();
        Ok(ScanTiming {
            rows,
            bins,
            range_resolution: scan.range_resolution,
            az0: azimuths[0],
            az_step,
            row_poses,
        })
    }

    /// Fractional azimuth row of a sensor-frame angle (radians), in `[0, rows)` with the
    /// wrap-around segment `[rows - 1, rows)` between the last and the first row.
    fn row_of(&self, angle: f64) -> f64 {
        let mut a = angle;
        if a < 0.0 {
            a += std::f64::consts::TAU;
        }
        let rows = self.rows as f64;
        let v = (a - self.az0) / self.az_step;
        // angles are within a turn of az0, so one wrap suffices (and avoids fmod, a libm
        // call on this hot path)
        if v < 0.0 {
            v + rows
        } else if v >= rows {
            (v - rows).min(rows - 1e-9)
        } else {
            v
        }
    }

    /// `T^-1 q` for the sensor pose `T` of the row nearest fractional row `v`: the point `q`
    /// of the reference frame as seen from the sensor at that row's time. (Rows are 0.6 ms
    /// apart, 6 mm at 10 m/s: interpolating between them changed nothing measurable and
    /// cost a third of the conversion.)
    fn to_row_frame(&self, v: f64, q: (f64, f64)) -> (f64, f64) {
        // v >= 0: truncation of v + 0.5 rounds (and is not a libm call)
        let i = (v + 0.5) as usize;
        let p = self.row_poses[if i < self.rows { i } else { 0 }];
        let (dx, dy) = (q.0 - p[0], q.1 - p[1]);
        (p[2] * dx + p[3] * dy, -p[3] * dx + p[2] * dy)
    }
}

impl MotionCompensatedGrid {
    /// A converter for images of `cartesian`'s size and resolution.
    pub fn new(
        cartesian: CartesianConfig,
        config: MotionCompensationConfig,
    ) -> Result<Self, MotionError> {
        if cartesian.width_px == 0
            || !(cartesian.resolution_m.is_finite() && cartesian.resolution_m > 0.0)
        {
            return Err(MotionError::Mismatch(format!(
                "Cartesian grid {} px at {} m/px is not a valid image",
                cartesian.width_px, cartesian.resolution_m
            )));
        }
        Ok(MotionCompensatedGrid {
            cartesian,
            config,
            node_spacing_px: 4,
            nodes: std::sync::Mutex::new(Vec::new()),
        })
    }

    /// The Cartesian configuration.
    pub fn cartesian(&self) -> &CartesianConfig {
        &self.cartesian
    }

    /// The scan's power (`power / 255`) as a compensated image referenced to the scan's
    /// mid-time.
    pub fn convert(
        &self,
        scan: &PolarScan,
        velocity: &Velocity,
    ) -> Result<Array2<f32>, MotionError> {
        let mut out = Array2::zeros((self.cartesian.width_px, self.cartesian.width_px));
        self.convert_into(scan, &scan.power, velocity, scan.mid_timestamp(), &mut out)?;
        Ok(out)
    }

    /// Converts polar values `polar` (row-major `rows x b` in `scan`'s layout, e.g. a
    /// masked power: the first `b <= bins` bins of every row, farther ones count as 0) into
    /// `out` (replaced by a `(w, w)` array if it has another shape), each pixel being a
    /// position in the sensor frame at `reference_us`.
    pub fn convert_into<T: PolarSample>(
        &self,
        scan: &PolarScan,
        polar: &[T],
        velocity: &Velocity,
        reference_us: TimestampUs,
        out: &mut Array2<f32>,
    ) -> Result<(), MotionError> {
        let rows = scan.rows().max(1);
        let bins = polar.len() / rows;
        if polar.len() != rows * bins || bins > scan.bins || bins == 0 {
            return Err(MotionError::Mismatch(format!(
                "polar data has {} values, the scan is {} rows x {} bins",
                polar.len(),
                scan.rows(),
                scan.bins
            )));
        }
        let velocity = if self.config.enabled {
            velocity.check(&self.config)?;
            *velocity
        } else {
            Velocity::zero()
        };
        let timing = ScanTiming::new(scan, bins, &velocity, reference_us)?;
        let moving = velocity != Velocity::zero();
        let iterations = if moving { self.config.iterations } else { 0 };
        let w = self.cartesian.width_px;
        if out.dim() != (w, w) || !out.is_standard_layout() {
            *out = Array2::zeros((w, w));
        }
        let c = (w as f64 - 1.0) / 2.0;
        let res = self.cartesian.resolution_m;
        let crossover = self.cartesian.interpolate_crossover;
        let dst = out.as_slice_mut().expect("standard layout");
        // pixels whose return would lie beyond the data (allowing for the motion during
        // the sweep) are 0 without the search
        let sweep_s = (scan.last_timestamp() - scan.first_timestamp()).max(0) as f64 * 1e-6;
        let reach = (bins as f64 + 1.0) * timing.range_resolution
            + velocity.vx.hypot(velocity.vy) * sweep_s;
        let reach2 = reach * reach;
        // where each pixel samples the polar data, (range, fractional row): exact on a
        // coarse grid of nodes, bilinear in between (the map is smooth there; 1/16 of the
        // searches); near the sensor and across the azimuth seam every pixel is exact
        let h2 = self.cartesian.slant_height_m * self.cartesian.slant_height_m;
        let locate = |i: f64, j: f64| {
            let q = ((c - i) * res, (j - c) * res);
            let q_angle = q.1.atan2(q.0);
            // find the row whose pose sees q at that row's own azimuth
            let mut p = q;
            let mut angle = q_angle;
            for _ in 0..iterations {
                p = timing.to_row_frame(timing.row_of(angle), q);
                angle = q_angle + angle_between(q, p);
            }
            ((p.0 * p.0 + p.1 * p.1 + h2).sqrt(), timing.row_of(angle))
        };
        // not moving: the plain polar map, every pixel exact (the SDK's conversion)
        let k = if moving { self.node_spacing_px } else { 1 };
        let nodes_per_side = (w - 1) / k + 2;
        let mut nodes = self
            .nodes
            .lock()
            .map_err(|_| MotionError::Mismatch("node buffer poisoned".into()))?;
        nodes.resize(nodes_per_side * nodes_per_side, (0.0, 0.0));
        nodes
            .par_chunks_mut(nodes_per_side)
            .enumerate()
            .for_each(|(a, row)| {
                for (b, n) in row.iter_mut().enumerate() {
                    *n = locate((a * k) as f64, (b * k) as f64);
                }
            });
        let nodes = &*nodes;
        let half_turn = rows as f64 / 2.0;
        let exact_within = EXACT_WITHIN_M;
        // position of a pixel between its cell's nodes: (pixel index % k) / k
        let fractions: Vec<f64> = (0..k).map(|d| d as f64 / k as f64).collect();
        // bands of k image rows between the same two rows of nodes, cell by cell (the pixels
        // of a cell sample nearby polar values: better cache use than whole image rows)
        dst.par_chunks_mut(w * k).enumerate().for_each(|(a, band)| {
            let band_rows = band.len() / w;
            for b in 0..w.div_ceil(k) {
                let corner = |da: usize, db: usize| nodes[(a + da) * nodes_per_side + b + db];
                let (n00, n01, n10, n11) = (corner(0, 0), corner(0, 1), corner(1, 0), corner(1, 1));
                let (vmin, vmax) = (
                    n00.1.min(n01.1).min(n10.1).min(n11.1),
                    n00.1.max(n01.1).max(n10.1).max(n11.1),
                );
                let near = n00.0.min(n01.0).min(n10.0).min(n11.0) < exact_within;
                let exact = near || vmax - vmin > half_turn;
                // bilinear between the nodes: along the row (fj), then across rows (fi)
                let (top_step, bottom_step) = (
                    (n01.0 - n00.0, n01.1 - n00.1),
                    (n11.0 - n10.0, n11.1 - n10.1),
                );
                let columns = b * k..((b + 1) * k).min(w);
                for r in 0..band_rows {
                    let i = a * k + r;
                    let (x, fi) = ((c - i as f64) * res, fractions[r]);
                    let row_out = &mut band[r * w..(r + 1) * w];
                    for (d, o) in row_out[columns.clone()].iter_mut().enumerate() {
                        let j = b * k + d;
                        let y = (j as f64 - c) * res;
                        if x * x + y * y > reach2 {
                            *o = 0.0;
                            continue;
                        }
                        let (range, v) = if exact {
                            locate(i as f64, j as f64)
                        } else {
                            let fj = fractions[d];
                            let top = (n00.0 + top_step.0 * fj, n00.1 + top_step.1 * fj);
                            let bottom = (n10.0 + bottom_step.0 * fj, n10.1 + bottom_step.1 * fj);
                            (
                                top.0 + (bottom.0 - top.0) * fi,
                                top.1 + (bottom.1 - top.1) * fi,
                            )
                        };
                        *o = sample(polar, &timing, range, v, crossover);
                    }
                }
            }
        });
        Ok(())
    }
}

/// Pixels nearer the sensor than this are located exactly (the polar map curves too much
/// there for bilinear interpolation between nodes), metres.
const EXACT_WITHIN_M: f64 = 8.0;

/// The signed angle from direction `a` to direction `b` (radians): a short series when the
/// angle is small (the usual case: a point seen from a nearby pose), `atan2` otherwise.
fn angle_between(a: (f64, f64), b: (f64, f64)) -> f64 {
    let dot = a.0 * b.0 + a.1 * b.1;
    let cross = a.0 * b.1 - a.1 * b.0;
    if dot > 0.0 && cross.abs() < 0.2 * dot {
        let t = cross / dot;
        let t2 = t * t;
        // atan(t) to O(t^9): error below 1e-7 rad for |t| < 0.2
        t * (1.0 - t2 * (1.0 / 3.0 - t2 * (1.0 / 5.0 - t2 * (1.0 / 7.0))))
    } else {
        cross.atan2(dot)
    }
}

/// Bilinear sample of polar data at `range` metres and fractional row `v` (0 outside).
fn sample<T: PolarSample>(
    polar: &[T],
    timing: &ScanTiming,
    range: f64,
    v: f64,
    crossover: bool,
) -> f32 {
    let res = timing.range_resolution;
    let u = ((range - res / 2.0) / res).max(0.0);
    // u >= 0: truncation is floor
    let u0 = u as usize;
    let fu = (u - u0 as f64) as f32;
    if u0 >= timing.bins {
        return 0.0;
    }
    let value_at = |row: usize| -> f32 {
        let base = row * timing.bins;
        let a = polar[base + u0].to_f32();
        let b = if u0 + 1 < timing.bins {
            polar[base + u0 + 1].to_f32()
        } else {
            0.0
        };
        (1.0 - fu) * a + fu * b
    };
    let r0 = (v as usize).min(timing.rows - 1);
    let fv = (v - r0 as f64) as f32;
    let r1 = if r0 + 1 < timing.rows {
        r0 + 1
    } else if crossover {
        0
    } else {
        return (1.0 - fv) * value_at(r0);
    };
    (1.0 - fv) * value_at(r0) + fv * value_at(r1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_log_round_trip() {
        let pose = Pose2::new(Vector2::new(2.4, -0.3), -0.2);
        let v = Velocity::from_relative_pose(&pose, 0.25);
        let back = v.pose_after(0.25);
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!((back.rotation.angle() - pose.rotation.angle()).abs() < 1e-12);
        // straight motion
        let v = Velocity {
            vx: 10.0,
            vy: 0.0,
            yaw_rate: 0.0,
        };
        assert!((v.pose_after(0.1).translation.x - 1.0).abs() < 1e-12);
        assert_eq!(Velocity::from_relative_pose(&pose, 0.0), Velocity::zero());
        // composition: exp(a) exp(b) = exp(a + b) for the same twist
        let v = Velocity {
            vx: 8.0,
            vy: 0.5,
            yaw_rate: 0.7,
        };
        let two = v.pose_after(0.1) * v.pose_after(0.15);
        let one = v.pose_after(0.25);
        assert!((two.translation.vector - one.translation.vector).norm() < 1e-12);
    }

    #[test]
    fn implausible_velocity_is_refused() {
        let grid = MotionCompensatedGrid::new(
            CartesianConfig {
                resolution_m: 1.0,
                width_px: 11,
                interpolate_crossover: true,
                slant_height_m: 0.0,
            },
            MotionCompensationConfig::default(),
        )
        .unwrap();
        let scan = sim::static_scan(&[], 40, 64);
        let fast = Velocity {
            vx: 500.0,
            vy: 0.0,
            yaw_rate: 0.0,
        };
        assert!(matches!(
            grid.convert(&scan, &fast),
            Err(MotionError::ImplausibleVelocity(_))
        ));
        let nan = Velocity {
            vx: f64::NAN,
            vy: 0.0,
            yaw_rate: 0.0,
        };
        assert!(grid.convert(&scan, &nan).is_err());
        let mut out = Array2::zeros((11, 11));
        let short = vec![0u8; 5];
        assert!(matches!(
            grid.convert_into(&scan, &short, &Velocity::zero(), 0, &mut out),
            Err(MotionError::Mismatch(_))
        ));
    }

    /// A scan of the Oxford tiny set, when the shared data is there.
    fn a_real_scan() -> Option<PolarScan> {
        let tiny = radar_io::test_data::oxford_tiny()?;
        let path = std::fs::read_dir(tiny.join("radar"))
            .ok()?
            .next()?
            .ok()?
            .path();
        Some(PolarScan::read_png(path).unwrap())
    }

    #[test]
    fn interpolated_locations_match_exact_ones_under_motion() {
        let Some(scan) = a_real_scan() else {
            return;
        };
        let config = CartesianConfig {
            resolution_m: 0.4,
            width_px: 251,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        };
        let v = Velocity {
            vx: 12.0,
            vy: 0.3,
            yaw_rate: 0.6,
        };
        let interpolated = MotionCompensatedGrid::new(config, Default::default()).unwrap();
        let mut exact = interpolated.clone();
        exact.node_spacing_px = 1;
        let a = interpolated.convert(&scan, &v).unwrap();
        let b = exact.convert(&scan, &v).unwrap();
        let diff: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
        let total: f32 = b.iter().sum();
        let plain = MotionCompensatedGrid::new(config, Default::default())
            .unwrap()
            .convert(&scan, &Velocity::zero())
            .unwrap();
        let moved: f32 = plain.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
        eprintln!(
            "interpolated vs exact: {:.4} of the image; compensation itself moves {:.4}",
            diff / total,
            moved / total
        );
        // interpolation error far below the compensation it approximates (raw speckle
        // changes from bin to bin, so even centimetres show in the raw image's difference)
        assert!(diff < 0.05 * moved, "{diff} vs {moved}");
    }

    #[test]
    fn zero_velocity_matches_the_sdk_conversion() {
        let Some(scan) = a_real_scan() else {
            return;
        };
        let config = CartesianConfig::default();
        let sdk = radar_io::CartesianGrid::for_scan(config, &scan)
            .unwrap()
            .convert(&scan);
        let ours = MotionCompensatedGrid::new(config, MotionCompensationConfig::default())
            .unwrap()
            .convert(&scan, &Velocity::zero())
            .unwrap();
        // every pixel but the centre one, which the SDK samples at angle pi (a quirk)
        let c = config.width_px / 2;
        let max = sdk
            .indexed_iter()
            .filter(|&((i, j), _)| (i, j) != (c, c))
            .map(|((i, j), a)| (a - ours[[i, j]]).abs())
            .fold(0.0f32, f32::max);
        eprintln!("max difference to the SDK conversion: {max}");
        assert!(max < 1e-4, "max difference {max}");
    }

    /// Exact simulation of a spinning radar sweeping point reflectors while moving.
    pub(super) mod sim {
        use super::*;

        /// The scan's time span: 4 Hz.
        pub const SWEEP_US: i64 = 250_000;
        pub const RANGE_RES: f64 = 0.0432;

        /// A scan of `rows` azimuths x `bins` bins; reflectors (position in the frame of the
        /// sensor at `t_ref` = mid-time, power) seen from the moving sensor, all `height_m`
        /// above (or below) it: their returns lie at slant range.
        pub fn scan(
            reflectors: &[(Vector2<f64>, f32)],
            velocity: &Velocity,
            rows: usize,
            bins: usize,
            height_m: f64,
        ) -> PolarScan {
            let t0: i64 = 1_547_131_046_000_000;
            let timestamps: Vec<i64> = (0..rows as i64)
                .map(|i| t0 + i * SWEEP_US / rows as i64)
                .collect();
            let mid = radar_io::mid_timestamp(timestamps[0], timestamps[rows - 1]);
            let encoders: Vec<u16> = (0..rows)
                .map(|i| (i * radar_io::ENCODER_SIZE as usize / rows) as u16)
                .collect();
            let mut power = vec![0u8; rows * bins];
            let step = std::f64::consts::TAU / rows as f64;
            for i in 0..rows {
                let pose = velocity.pose_after((timestamps[i] - mid) as f64 * 1e-6);
                let theta = PolarScan::encoder_to_azimuth(encoders[i]);
                for (p, amp) in reflectors {
                    let local = pose.inverse_transform_point(&Point2::from(*p));
                    let angle = local.y.atan2(local.x);
                    let d = (angle - theta + std::f64::consts::PI)
                        .rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    // beam: triangular over +- one azimuth step
                    let beam = (1.0 - d.abs() / step).max(0.0);
                    if beam == 0.0 {
                        continue;
                    }
                    let u = local.coords.norm().hypot(height_m) / RANGE_RES - 0.5;
                    // range profile: triangular over +- 1.5 bins
                    let k0 = (u - 1.5).ceil().max(0.0) as usize;
                    for k in k0..((u + 1.5).floor() as usize + 1).min(bins) {
                        let g = (1.0 - (k as f64 - u).abs() / 1.5).max(0.0);
                        let cell = &mut power[i * bins + k];
                        *cell = (*cell as f64 + 255.0 * (*amp as f64) * beam * g).min(255.0) as u8;
                    }
                }
            }
            PolarScan {
                timestamps,
                encoders,
                valid_bytes: vec![255; rows],
                power,
                bins,
                range_resolution: RANGE_RES,
            }
        }

        pub fn static_scan(
            reflectors: &[(Vector2<f64>, f32)],
            rows: usize,
            bins: usize,
        ) -> PolarScan {
            scan(reflectors, &Velocity::zero(), rows, bins, 0.0)
        }
    }

    #[test]
    fn slant_projection_puts_raised_reflectors_at_their_ground_range() {
        // point reflectors 3 m above the antenna, 4-30 m away, standing still
        let h = 3.0;
        let reflectors: Vec<(Vector2<f64>, f32)> = [4.0, 6.0, 10.0, 18.0, 30.0]
            .iter()
            .enumerate()
            .map(|(k, &r)| {
                let a = 0.4 + k as f64 * 1.1;
                (Vector2::new(r * a.cos(), r * a.sin()), 1.0)
            })
            .collect();
        let scan = sim::scan(&reflectors, &Velocity::zero(), 400, 900, h);
        let (res, w) = (0.1, 701);
        let grid = |height: f64| {
            MotionCompensatedGrid::new(
                CartesianConfig {
                    resolution_m: res,
                    width_px: w,
                    interpolate_crossover: true,
                    slant_height_m: height,
                },
                MotionCompensationConfig::default(),
            )
            .unwrap()
        };
        // the ground range of each reflector's power-weighted centroid in the image
        let ranges = |height: f64| -> Vec<f64> {
            let image = grid(height).convert(&scan, &Velocity::zero()).unwrap();
            let c = (w as f64 - 1.0) / 2.0;
            reflectors
                .iter()
                .map(|(p, _)| {
                    let (mut sum, mut weight) = (0.0, 0.0);
                    for ((i, j), &v) in image.indexed_iter() {
                        let q = Vector2::new((c - i as f64) * res, (j as f64 - c) * res);
                        if (q - p).norm() < 1.5 && v > 0.0 {
                            sum += q.norm() * v as f64;
                            weight += v as f64;
                        }
                    }
                    sum / weight - p.norm()
                })
                .collect()
        };
        let plain = ranges(0.0);
        let projected = ranges(h);
        eprintln!("range error per reflector: plain {plain:.3?} m, projected {projected:.3?} m");
        // plain: pushed out by about h^2 / 2r (1 m at 4 m, 0.15 m at 30 m)
        assert!(plain[0] > 0.8 && plain[4] > 0.1, "{plain:?}");
        assert!(plain.windows(2).all(|w| w[0] > w[1]), "{plain:?}");
        // projected: where they are, to the image's resolution
        assert!(projected.iter().all(|e| e.abs() < 0.05), "{projected:?}");
    }

    #[test]
    fn compensation_restores_reflector_positions() {
        // reflectors on a ring 20-60 m away; 10 m/s forward, turning at 0.5 rad/s
        let reflectors: Vec<(Vector2<f64>, f32)> = (0..24)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 24.0 + 0.1;
                let r = 20.0 + 40.0 * ((k * 7) % 24) as f64 / 24.0;
                (Vector2::new(r * a.cos(), r * a.sin()), 1.0)
            })
            .collect();
        let velocity = Velocity {
            vx: 10.0,
            vy: 0.0,
            yaw_rate: 0.5,
        };
        let scan = sim::scan(&reflectors, &velocity, 400, 1500, 0.0);
        let mid = scan.mid_timestamp();
        let error_with = |v: &Velocity| -> f64 {
            let points = undistorted_points(&scan, v, mid, 1);
            let mut total = 0.0;
            for (p, _) in &reflectors {
                // power-weighted centroid of the returns near each reflector
                let (mut sum, mut weight) = (Vector2::zeros(), 0.0);
                for q in points.iter().filter(|q| (q.position - p).norm() < 4.0) {
                    sum += q.position * q.power as f64;
                    weight += q.power as f64;
                }
                total += (sum / weight - p).norm();
            }
            total / reflectors.len() as f64
        };
        let raw = error_with(&Velocity::zero());
        let compensated = error_with(&velocity);
        eprintln!("mean reflector position error: raw {raw:.3} m, compensated {compensated:.3} m");
        assert!(raw > 0.5, "{raw}");
        assert!(compensated < 0.1, "{compensated}");
    }

    /// Registration error (m, deg) of a simulated pair of scans with and without
    /// compensation; velocities constant within each scan, switching at the boundary.
    fn pair_errors(first: Velocity, second: Velocity) -> ((f64, f64), (f64, f64)) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let reflectors_a: Vec<(Vector2<f64>, f32)> = (0..500)
            .map(|_| {
                let r: f64 = rng.gen_range(5.0..45.0);
                let a: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
                (
                    Vector2::new(r * a.cos(), r * a.sin()),
                    rng.gen_range(0.4..1.0),
                )
            })
            .collect();
        let half = sim::SWEEP_US as f64 * 0.5e-6;
        let truth = first.pose_after(half) * second.pose_after(half);
        let reflectors_b: Vec<(Vector2<f64>, f32)> = reflectors_a
            .iter()
            .map(|(p, a)| (truth.inverse_transform_point(&Point2::from(*p)).coords, *a))
            .collect();
        let (rows, bins) = (400, 1100);
        let scan_a = sim::scan(&reflectors_a, &first, rows, bins, 0.0);
        let scan_b = sim::scan(&reflectors_b, &second, rows, bins, 0.0);
        let cartesian = CartesianConfig {
            resolution_m: 0.2,
            width_px: 451,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        };
        let grid =
            MotionCompensatedGrid::new(cartesian, MotionCompensationConfig::default()).unwrap();
        let fm = crate::fourier_mellin::FourierMellin::new(Default::default(), cartesian.width_px)
            .unwrap();
        let error = |va: &Velocity, vb: &Velocity| -> (f64, f64) {
            let a = grid.convert(&scan_a, va).unwrap();
            let b = grid.convert(&scan_b, vb).unwrap();
            let r = fm.register(&a, &b, cartesian.resolution_m).unwrap();
            let e = truth.inverse() * r.pose;
            (
                e.translation.vector.norm(),
                e.rotation.angle().to_degrees().abs(),
            )
        };
        (
            error(&Velocity::zero(), &Velocity::zero()),
            error(&first, &second),
        )
    }

    #[test]
    fn compensation_gain_on_simulated_pairs() {
        let cases = [
            (
                "10 m/s straight",
                Velocity {
                    vx: 10.0,
                    vy: 0.0,
                    yaw_rate: 0.0,
                },
                Velocity {
                    vx: 10.0,
                    vy: 0.0,
                    yaw_rate: 0.0,
                },
            ),
            (
                "10 m/s, 0.5 rad/s turn",
                Velocity {
                    vx: 10.0,
                    vy: 0.0,
                    yaw_rate: 0.5,
                },
                Velocity {
                    vx: 10.0,
                    vy: 0.0,
                    yaw_rate: 0.5,
                },
            ),
            (
                "braking 15 -> 5 m/s in a turn",
                Velocity {
                    vx: 15.0,
                    vy: 0.0,
                    yaw_rate: 0.3,
                },
                Velocity {
                    vx: 5.0,
                    vy: 0.0,
                    yaw_rate: 0.3,
                },
            ),
            (
                "turn-in 0 -> 0.8 rad/s at 10 m/s",
                Velocity {
                    vx: 10.0,
                    vy: 0.0,
                    yaw_rate: 0.0,
                },
                Velocity {
                    vx: 10.0,
                    vy: 0.5,
                    yaw_rate: 0.8,
                },
            ),
        ];
        eprintln!("case | raw error m, deg | compensated error m, deg");
        for (name, first, second) in cases {
            let (raw, comp) = pair_errors(first, second);
            eprintln!(
                "{name} | {:.3} m {:.3} deg | {:.3} m {:.3} deg",
                raw.0, raw.1, comp.0, comp.1
            );
            assert!(
                comp.0 < 0.05 && comp.1 < 0.1,
                "{name}: compensated {comp:?}"
            );
        }
    }
}
