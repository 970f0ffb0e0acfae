//! Synthetic polar scans of a 2D world of point and wall reflectors, for tests with exact
//! known motion. Frames as DESIGN.md: x forward, y right, azimuth from x towards y.

#![allow(dead_code)]

use radar_io::{PolarScan, Pose2};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// A static world: reflector positions (metres, world frame) with their power (0-255).
pub struct World {
    pub points: Vec<(f64, f64, f64)>,
}

impl World {
    /// `n` random point reflectors within `extent` metres, plus short wall segments.
    pub fn random(seed: u64, n: usize, extent: f64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut points = Vec::new();
        for _ in 0..n {
            points.push((
                rng.gen_range(-extent..extent),
                rng.gen_range(-extent..extent),
                rng.gen_range(60.0..200.0),
            ));
        }
        for _ in 0..12 {
            let (x0, y0) = (
                rng.gen_range(-extent..extent),
                rng.gen_range(-extent..extent),
            );
            let a: f64 = rng.gen_range(0.0..std::f64::consts::PI);
            let len = rng.gen_range(5.0..20.0);
            let mut s = 0.0;
            while s < len {
                points.push((x0 + s * a.cos(), y0 + s * a.sin(), 120.0));
                s += 0.25;
            }
        }
        Self { points }
    }

    /// A long featureless corridor: two straight walls along x at `y = +-half_width`.
    pub fn corridor(half_width: f64, length: f64) -> Self {
        let mut points = Vec::new();
        let mut x = -length / 2.0;
        while x < length / 2.0 {
            points.push((x, half_width, 150.0));
            points.push((x, -half_width, 150.0));
            x += 0.2;
        }
        Self { points }
    }

    /// The scan seen from `pose` (`T_world_sensor`), 400 azimuths x `bins` bins of 4.32 cm.
    pub fn scan(&self, pose: &Pose2, bins: usize, t0: i64) -> PolarScan {
        let rows = 400usize;
        let res = 0.0432;
        let mut power = vec![0f32; rows * bins];
        let inv = pose.inverse();
        for &(x, y, p) in &self.points {
            let q = inv * nalgebra::Point2::new(x, y);
            let r = (q.x * q.x + q.y * q.y).sqrt();
            let mut az = q.y.atan2(q.x);
            if az < 0.0 {
                az += std::f64::consts::TAU;
            }
            let fb = r / res - 0.5;
            if fb < 1.0 || fb >= (bins - 2) as f64 {
                continue;
            }
            // rows are centred at (13 + 14 i) / 5600 * 2 pi
            let fr = (az / std::f64::consts::TAU * 5600.0 - 13.0) / 14.0;
            // spread: gaussian in azimuth (beam ~1.8 deg) and range (~2 bins)
            for dr in -3i64..=3 {
                let ri = (fr.round() as i64 + dr).rem_euclid(rows as i64) as usize;
                let da = fr - (fr.round() + dr as f64);
                let wa = (-(da * da) / (2.0 * 1.0)).exp();
                for db in -4i64..=4 {
                    let b = fb.round() as i64 + db;
                    if b < 0 || b >= bins as i64 {
                        continue;
                    }
                    let dbf = fb - b as f64;
                    let wb = (-(dbf * dbf) / (2.0 * 1.5 * 1.5)).exp();
                    power[ri * bins + b as usize] += (p * wa * wb) as f32;
                }
            }
        }
        let power = power.iter().map(|&v| v.min(255.0) as u8).collect();
        PolarScan {
            timestamps: (0..rows as i64).map(|i| t0 + i * 625).collect(),
            encoders: (0..rows as u16).map(|i| 13 + 14 * i).collect(),
            valid_bytes: vec![255; rows],
            power,
            bins,
            range_resolution: res,
        }
    }
}

/// A scan whose power is uniform random noise.
pub fn noise_scan(seed: u64, bins: usize, t0: i64) -> PolarScan {
    let mut rng = Pcg64::seed_from_u64(seed);
    let rows = 400usize;
    PolarScan {
        timestamps: (0..rows as i64).map(|i| t0 + i * 625).collect(),
        encoders: (0..rows as u16).map(|i| 13 + 14 * i).collect(),
        valid_bytes: vec![255; rows],
        power: (0..rows * bins).map(|_| rng.gen_range(0..=255u8)).collect(),
        bins,
        range_resolution: 0.0432,
    }
}

/// `(x, y, yaw)` of a pose.
pub fn xyyaw(p: &Pose2) -> (f64, f64, f64) {
    (p.translation.x, p.translation.y, p.rotation.angle())
}

/// One row of the real tiny sample's `gt/pairs.csv`: scan files and the gt pose of `src`
/// in `dst`'s frame (metres, radians).
pub struct GtPair {
    pub src: String,
    pub dst: String,
    pub gt: (f64, f64, f64),
}

/// The gt pairs of the real tiny sample (`tiny/gt/pairs.csv`).
pub fn gt_pairs(tiny: &std::path::Path) -> Vec<GtPair> {
    let text = std::fs::read_to_string(tiny.join("gt/pairs.csv")).expect("pairs.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            GtPair {
                src: f[0].to_string(),
                dst: f[1].to_string(),
                gt: (
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                    f[4].parse().unwrap(),
                ),
            }
        })
        .collect()
}

/// Median of `v` (the mean of the two middle values for an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}
