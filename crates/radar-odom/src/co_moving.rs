//! Co-moving return mask: drops the returns of vehicles that move with the ego vehicle.
//!
//! Why: with traffic the forward motion is underestimated (x bias -0.07 to -0.14 m per frame
//! at 20 vehicles on held-out simulated drives, README "Traffic robustness"). A vehicle
//! ahead, behind or alongside at the ego speed stays at one place in the sensor frame, so
//! its returns put a second mode near zero relative motion into the correlation volume and
//! the soft-argmax averages it in; zeroing the simulator's moving returns removes the bias.
//!
//! Test per return of scan k (value `v` at pixel `q`), with the motion prior `T_{kf,k}` (the
//! constant-velocity prediction in the keyframe's frame): a static return was at
//! `T_{kf,k} q` in the keyframe, a co-moving one at `q` itself. A return whose keyframe has
//! one of at least `same_place_ratio * v` near `q` and none above `static_ratio * v` near
//! `T_{kf,k} q` (each within `search_px`) is zeroed before matching; only when the prior
//! moves at least `min_motion_m` (at lower speed the two places overlap). A wall along the
//! road is supported at both places and kept; a vehicle the ego meets or overtakes is not
//! near `q` in the keyframe and is kept too.
//!
//! The test is weak where the masked image is dense: it also drops about 18 % of the
//! returns of a drive without traffic (structure not seen from the keyframe), which costs
//! little there, so it stays off by default. Measured (README "Traffic robustness"): at 20
//! vehicles drift falls on all six drives (e.g. 9.23 -> 4.31 %, 4.09 -> 3.47 %), at 0-4
//! vehicles it moves -0.09 to +0.14 points, and it leaves the yaw bias of the shadows.

use ndarray::Array2;
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::OdomError;

/// Settings of the co-moving return mask (TOML section `[co_moving]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoMovingConfig {
    /// Whether to drop co-moving returns (default false).
    pub enabled: bool,
    /// Least predicted motion since the keyframe for the test, metres (default 3.0: more
    /// than half a car length, so a car's own extent does not support it at both places).
    pub min_motion_m: f64,
    /// Half side of the square searched for keyframe support around each place, pixels
    /// (default 1: 3 x 3 pixels, 1.2 m at 0.4 m/px, the prior's error and the smoothing).
    pub search_px: usize,
    /// A return counts as kept in place when the keyframe has one of at least this share of
    /// its value at the same pixel (default 0.5)...
    pub same_place_ratio: f32,
    /// ... and as not static when the keyframe has none above this share of its value
    /// where the prior puts it (default 0.25).
    pub static_ratio: f32,
}

impl Default for CoMovingConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            min_motion_m: 3.0,
            search_px: 1,
            same_place_ratio: 0.5,
            static_ratio: 0.25,
        }
    }
}

impl CoMovingConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        if !(self.min_motion_m.is_finite() && self.min_motion_m > 0.0) {
            return Err(OdomError::Config(format!(
                "co_moving.min_motion_m = {} must be positive",
                self.min_motion_m
            )));
        }
        if self.search_px > 4 {
            return Err(OdomError::Config(format!(
                "co_moving.search_px = {} must be at most 4",
                self.search_px
            )));
        }
        for (v, name) in [
            (self.same_place_ratio, "same_place_ratio"),
            (self.static_ratio, "static_ratio"),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(OdomError::Config(format!(
                    "co_moving.{name} = {v} must be in [0, 1]"
                )));
            }
        }
        Ok(())
    }
}

/// The keyframe image the test reads, and the settings.
#[derive(Debug, Clone)]
pub struct CoMovingMask {
    config: CoMovingConfig,
    /// Metres per pixel of the images.
    resolution_m: f64,
    /// The keyframe's image as matched (SDK layout: row 0 forward, column 0 left), or empty.
    keyframe: Array2<f32>,
}

impl CoMovingMask {
    /// A mask for images of `resolution_m` metres per pixel.
    pub fn new(config: CoMovingConfig, resolution_m: f64) -> Self {
        Self {
            config,
            resolution_m,
            keyframe: Array2::zeros((0, 0)),
        }
    }

    /// `image` is the new keyframe.
    pub fn set_keyframe(&mut self, image: &Array2<f32>) {
        if self.keyframe.dim() != image.dim() {
            self.keyframe = image.clone();
        } else {
            self.keyframe.assign(image);
        }
    }

    /// Zeroes the co-moving returns of `image` (scan k) given the prior `in_keyframe`
    /// (`T_{kf,k}`); returns how many pixels were zeroed (0 when the prior moves less than
    /// `min_motion_m` or no keyframe is set).
    pub fn apply(&self, image: &mut Array2<f32>, in_keyframe: &Pose2) -> usize {
        let t = in_keyframe.translation.vector;
        if self.keyframe.dim() != image.dim() || t.norm() < self.config.min_motion_m {
            return 0;
        }
        let (rows, cols) = image.dim();
        let (cr, cc) = ((rows as f64 - 1.0) / 2.0, (cols as f64 - 1.0) / 2.0);
        let (s, c) = in_keyframe.rotation.angle().sin_cos();
        let res = self.resolution_m;
        let reach = self.config.search_px as isize;
        // the strongest keyframe value within `search_px` of a place
        let strongest = |r: f64, col: f64| -> f32 {
            let (r0, c0) = (r.round() as isize, col.round() as isize);
            let mut best = 0.0f32;
            for rr in r0 - reach..=r0 + reach {
                for cc in c0 - reach..=c0 + reach {
                    if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                        best = best.max(self.keyframe[(rr as usize, cc as usize)]);
                    }
                }
            }
            best
        };
        let mut zeroed = 0;
        for ((r, col), v) in image.indexed_iter_mut() {
            if *v <= 0.0 || strongest(r as f64, col as f64) < self.config.same_place_ratio * *v {
                continue;
            }
            // pixel -> scan k's frame (x forward, y right) -> keyframe frame -> pixel
            let (x, y) = ((cr - r as f64) * res, (col as f64 - cc) * res);
            let (xk, yk) = (c * x - s * y + t.x, s * x + c * y + t.y);
            if strongest(cr - xk / res, cc + yk / res) < self.config.static_ratio * *v {
                *v = 0.0;
                zeroed += 1;
            }
        }
        zeroed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A return at (x, y) metres in an image of `n` x `n` pixels at `res` m/px.
    fn put(image: &mut Array2<f32>, res: f64, x: f64, y: f64) {
        let c = (image.nrows() as f64 - 1.0) / 2.0;
        image[(
            (c - x / res).round() as usize,
            (c + y / res).round() as usize,
        )] = 1.0;
    }

    #[test]
    fn a_return_that_kept_its_place_is_dropped_and_static_ones_stay() {
        let (n, res) = (161, 0.4);
        let motion = Pose2::new(nalgebra::Vector2::new(6.0, 0.0), 0.0);
        let mut keyframe = Array2::zeros((n, n));
        let mut scan = Array2::zeros((n, n));
        // a pole 15 m ahead of the keyframe: 9 m ahead of scan k
        put(&mut keyframe, res, 15.0, -4.0);
        put(&mut scan, res, 9.0, -4.0);
        // a car 8 m ahead, at the ego speed: 8 m ahead in both
        put(&mut keyframe, res, 8.0, 3.0);
        put(&mut scan, res, 8.0, 3.0);
        // a wall along the road, 5 m to the left, 20 m either side of the keyframe
        for k in -20..=20 {
            put(&mut keyframe, res, k as f64, -5.0);
            put(&mut scan, res, k as f64 - 6.0, -5.0);
        }
        let mut mask = CoMovingMask::new(CoMovingConfig::default(), res);
        mask.set_keyframe(&keyframe);
        let before = scan.iter().filter(|&&v| v > 0.0).count();
        let mut masked = scan.clone();
        assert_eq!(mask.apply(&mut masked, &motion), 1, "only the car");
        assert_eq!(masked.iter().filter(|&&v| v > 0.0).count(), before - 1);
        let c = (n as f64 - 1.0) / 2.0;
        let px = |x: f64, y: f64| {
            (
                (c - x / res).round() as usize,
                (c + y / res).round() as usize,
            )
        };
        assert_eq!(masked[px(8.0, 3.0)], 0.0);
        assert_eq!(masked[px(9.0, -4.0)], 1.0);
        // too little motion: nothing can be told apart
        let slow = Pose2::new(nalgebra::Vector2::new(1.0, 0.0), 0.0);
        let mut unchanged = scan.clone();
        assert_eq!(mask.apply(&mut unchanged, &slow), 0);
        assert_eq!(unchanged, scan);
    }
}
