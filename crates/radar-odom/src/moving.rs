//! Moving-return rejection: after a scan's pose is estimated, its returns that no earlier
//! scan saw at the same place in the world are masked before the scan serves as a
//! reference (keyframe) for the next matches.
//!
//! Why: a vehicle in the keyframe correlates with itself in the next scans, and that peak
//! sits where the vehicle moved, not where the world did (a car alongside at the ego speed:
//! at zero translation). Removed from the reference, the vehicles of the later scans only
//! meet empty space and the static world's peak is the only one. A static return is seen
//! again from 2-5 m further on; a car that moved more than [`MovingRejectionConfig::tolerance_m`]
//! between the scans (relative to the world) is not.
//!
//! Feedback guard: the check uses the pose just estimated, so a wrong estimate would mask
//! static structure and poison every later match against this reference. When less than
//! [`MovingRejectionConfig::min_kept_fraction`] of the image's energy passes, the estimate is
//! not trusted and the image is kept whole.

use ndarray::Array2;
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::OdomError;

/// Settings of moving-return rejection (TOML section `[moving_rejection]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MovingRejectionConfig {
    /// Whether to mask moving returns in each new keyframe (default false).
    pub enabled: bool,
    /// How many earlier scans a return must be seen in (all of them; default 2). More
    /// scans reach further back and reject slower or longer vehicles (a bus alongside
    /// overlaps itself one scan later).
    pub scans: usize,
    /// A return counts as seen before when an earlier scan has a return within this
    /// distance of it in the world, metres (default 0.8; the motion-compensated images are
    /// smoothed over ~0.4 m and a constant-velocity error is ~0.1 m).
    pub tolerance_m: f64,
    /// Pixels at most this fraction of the image's largest value count as empty in the
    /// earlier scans (default 0.05).
    pub empty_fraction: f64,
    /// When less than this fraction of the image's energy (sum of squares) would be kept,
    /// the image is kept whole: the pose it was aligned with is suspect (default 0.5).
    pub min_kept_fraction: f64,
}

impl Default for MovingRejectionConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            scans: 2,
            tolerance_m: 0.8,
            empty_fraction: 0.05,
            min_kept_fraction: 0.5,
        }
    }
}

impl MovingRejectionConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        if self.scans == 0 || self.scans > 16 {
            return Err(OdomError::Config(format!(
                "moving_rejection.scans = {} must be within 1..=16",
                self.scans
            )));
        }
        if !(self.tolerance_m.is_finite() && self.tolerance_m >= 0.0) {
            return Err(OdomError::Config(format!(
                "moving_rejection.tolerance_m = {} must be >= 0",
                self.tolerance_m
            )));
        }
        for (v, name) in [
            (self.empty_fraction, "moving_rejection.empty_fraction"),
            (self.min_kept_fraction, "moving_rejection.min_kept_fraction"),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(OdomError::Config(format!("{name} = {v} must be in [0, 1]")));
            }
        }
        Ok(())
    }
}

/// An earlier scan: its occupancy dilated by the tolerance, and its pose `T_{j,k}` relative
/// to the newest scan k.
struct Earlier {
    occupied: Vec<bool>,
    in_newest: Pose2,
}

/// The last few scans' occupancy, for [`MovingReturnFilter::filter`].
pub(crate) struct MovingReturnFilter {
    config: MovingRejectionConfig,
    resolution_m: f64,
    width: usize,
    earlier: Vec<Earlier>,
}

impl MovingReturnFilter {
    pub(crate) fn new(config: MovingRejectionConfig, resolution_m: f64, width: usize) -> Self {
        Self {
            config,
            resolution_m,
            width,
            earlier: Vec::new(),
        }
    }

    /// Forgets the earlier scans.
    pub(crate) fn clear(&mut self) {
        self.earlier.clear();
    }

    /// Records scan k's `image` after its step `T_{k-1,k}` (`None` for the first scan of a
    /// sequence): the earlier scans are moved into k's frame and the oldest dropped.
    pub(crate) fn push(&mut self, image: &Array2<f32>, step: Option<&Pose2>) {
        match step {
            None => self.earlier.clear(),
            Some(s) => {
                let back = s.inverse();
                for e in &mut self.earlier {
                    // T_{j,k} = T_{j,k-1} T_{k-1,k}; stored as T_{k,j} = T_{k,k-1} T_{k-1,j}
                    e.in_newest = back * e.in_newest;
                }
            }
        }
        let occupied = dilated_occupancy(
            image,
            self.config.empty_fraction,
            (self.config.tolerance_m / self.resolution_m).round() as usize,
        );
        self.earlier.insert(
            0,
            Earlier {
                occupied,
                in_newest: Pose2::identity(),
            },
        );
        self.earlier.truncate(self.config.scans + 1);
    }

    /// `image` (the newest scan k, already [`Self::push`]ed) with the returns that are not
    /// seen in every one of the `scans` earlier ones zeroed; returns the kept energy
    /// fraction. With fewer earlier scans, or when the kept fraction is below the config's,
    /// `image` is left whole.
    pub(crate) fn filter(&self, image: &mut Array2<f32>) -> f64 {
        let earlier = &self.earlier[1.min(self.earlier.len())..];
        if earlier.len() < self.config.scans {
            return 1.0;
        }
        let w = self.width;
        let c = (w / 2) as f64;
        let res = self.resolution_m;
        let mut keep = vec![true; w * w];
        let (mut total, mut kept) = (0.0f64, 0.0f64);
        for ((i, j), &v) in image.indexed_iter() {
            if v <= 0.0 {
                continue;
            }
            let e2 = (v as f64) * (v as f64);
            total += e2;
            let p = nalgebra::Point2::new((c - i as f64) * res, (j as f64 - c) * res);
            let seen = earlier.iter().all(|e| {
                // T_{k,j} stored: the point of k in j's frame is T_{j,k} p = T_{k,j}^-1 p
                let q = e.in_newest.inverse_transform_point(&p);
                let (ii, jj) = ((c - q.x / res).round(), (c + q.y / res).round());
                if ii < 0.0 || jj < 0.0 || ii >= w as f64 || jj >= w as f64 {
                    return true; // outside what the earlier scan saw: no evidence
                }
                e.occupied[ii as usize * w + jj as usize]
            });
            keep[i * w + j] = seen;
            if seen {
                kept += e2;
            }
        }
        let fraction = if total > 0.0 { kept / total } else { 1.0 };
        if fraction >= self.config.min_kept_fraction {
            for (v, &k) in image.iter_mut().zip(&keep) {
                if !k {
                    *v = 0.0;
                }
            }
        }
        fraction
    }
}

/// Pixels above `empty_fraction` of the image's largest value, dilated by a square of
/// half-side `radius` pixels (separable running maximum).
fn dilated_occupancy(image: &Array2<f32>, empty_fraction: f64, radius: usize) -> Vec<bool> {
    let (h, w) = image.dim();
    let peak = image.iter().cloned().fold(0.0f32, f32::max);
    let t = (peak as f64 * empty_fraction) as f32;
    let occupied: Vec<bool> = image.iter().map(|&v| v > t && v > 0.0).collect();
    // rows then columns: a prefix count tells whether any pixel within the radius is set
    let dilate = |src: &[bool], len: usize, lines: usize, at: &dyn Fn(usize, usize) -> usize| {
        let mut out = vec![false; src.len()];
        let mut prefix = vec![0u32; len + 1];
        for l in 0..lines {
            for k in 0..len {
                prefix[k + 1] = prefix[k] + src[at(l, k)] as u32;
            }
            for k in 0..len {
                let (a, b) = (k.saturating_sub(radius), (k + radius + 1).min(len));
                out[at(l, k)] = prefix[b] > prefix[a];
            }
        }
        out
    };
    let rows = dilate(&occupied, w, h, &|l, k| l * w + k);
    dilate(&rows, h, w, &|l, k| k * w + l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// A 101 x 101 image at 0.5 m/px: a wall (a row of returns) 10 m to the right, fixed in
    /// the world, and a car block that drives with the sensor (fixed in the sensor frame).
    fn scene(sensor_x: f64) -> Array2<f32> {
        let (w, res) = (101usize, 0.5);
        let c = (w / 2) as f64;
        let mut image = Array2::zeros((w, w));
        // wall: world y = 10, world x in [-15, 15]
        for k in -30..=30 {
            let wx = k as f64 * 0.5;
            let x = wx - sensor_x;
            let (i, j) = ((c - x / res).round(), (c + 10.0 / res).round());
            if (0.0..w as f64).contains(&i) {
                image[(i as usize, j as usize)] = 1.0;
            }
        }
        // car alongside, 4 m to the left, 5 m long, moving with the sensor
        for x in [-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0] {
            let (i, j) = ((c - x / res).round() as usize, (c - 4.0 / res) as usize);
            image[(i, j)] = 0.8;
        }
        image
    }

    #[test]
    fn returns_moving_with_the_sensor_are_masked_and_the_wall_kept() {
        let config = MovingRejectionConfig {
            enabled: true,
            scans: 2,
            tolerance_m: 0.5,
            ..Default::default()
        };
        let mut filter = MovingReturnFilter::new(config, 0.5, 101);
        let step = Pose2::new(Vector2::new(3.0, 0.0), 0.0);
        for (k, x) in [0.0, 3.0, 6.0].iter().enumerate() {
            filter.push(&scene(*x), (k > 0).then_some(&step));
        }
        let mut image = scene(6.0);
        let fraction = filter.filter(&mut image);
        let c = 50usize;
        // wall pixels within the earlier scans' view are kept
        let wall: f32 = image.column(c + 20).iter().sum();
        assert!(wall >= 20.0, "wall kept: {wall}");
        // every car pixel is gone (the car moved 3 and 6 m through the world)
        let car: f32 = image.column(c - 8).iter().sum();
        assert_eq!(car, 0.0, "car masked");
        assert!(fraction > 0.5 && fraction < 1.0, "{fraction}");
    }

    #[test]
    fn a_wrong_pose_does_not_poison_the_image() {
        let config = MovingRejectionConfig {
            enabled: true,
            tolerance_m: 0.5,
            ..Default::default()
        };
        let mut filter = MovingReturnFilter::new(config, 0.5, 101);
        // steps estimated sideways by 3 m: nothing lines up, so nothing may be masked
        let wrong = Pose2::new(Vector2::new(3.0, 3.0), 0.0);
        for (k, x) in [0.0, 3.0, 6.0].iter().enumerate() {
            filter.push(&scene(*x), (k > 0).then_some(&wrong));
        }
        let before = scene(6.0);
        let mut image = before.clone();
        let fraction = filter.filter(&mut image);
        assert!(fraction < 0.5, "{fraction}");
        assert_eq!(image, before);
    }
}
