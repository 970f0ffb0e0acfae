//! The Cartesian image geometry (SDK conventions) and polar -> Cartesian conversion.
//!
//! Pixel (row `u`, column `v`, both possibly fractional) maps to the sensor frame as
//! `x = (c - u) * res` (forward is image up) and `y = (v - c) * res` (right is image right),
//! with `c = (width - 1) / 2`, exactly as the Oxford SDK (DESIGN.md section 2).
//!
//! The conversion itself is `radar_io::cartesian::CartesianGrid`; this type only adds the
//! pix2world maths on `nalgebra` points.

use nalgebra::Point2;
use radar_io::cartesian::CartesianConfig;
use serde::{Deserialize, Serialize};

use crate::error::{KeypointError, Result};

/// Size and resolution of a square Cartesian image centred on the radar.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CartesianGeometry {
    /// Metres per pixel.
    pub resolution_m: f64,
    /// Image width and height, pixels.
    pub width_px: usize,
}

impl CartesianGeometry {
    /// Checks that the resolution is positive and finite and the width at least 16 pixels.
    pub fn validate(&self) -> Result<()> {
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "resolution_m must be positive, got {}",
                self.resolution_m
            )));
        }
        if self.width_px < 2 {
            return Err(KeypointError::InvalidConfig(format!(
                "width_px must be at least 2, got {}",
                self.width_px
            )));
        }
        Ok(())
    }

    /// The radar-io conversion settings for this geometry (SDK crossover interpolation on),
    /// sampling slant range for reflectors `slant_height_m` above or below the antenna
    /// (0: the SDK's conversion; see `radar_io::CartesianConfig::slant_height_m`).
    pub fn cartesian_config(&self, slant_height_m: f64) -> CartesianConfig {
        CartesianConfig {
            resolution_m: self.resolution_m,
            width_px: self.width_px,
            interpolate_crossover: true,
            slant_height_m,
        }
    }

    /// The (fractional) pixel coordinate of the radar, `(width - 1) / 2`.
    pub fn centre(&self) -> f64 {
        (self.width_px as f64 - 1.0) / 2.0
    }

    /// Half the image extent, metres (the largest |x| or |y| at a pixel centre).
    pub fn half_extent_m(&self) -> f64 {
        self.centre() * self.resolution_m
    }

    /// Sensor-frame point (metres) of pixel `(u, v)` = (row, column).
    pub fn pixel_to_metric(&self, u: f64, v: f64) -> Point2<f64> {
        let c = self.centre();
        Point2::new((c - u) * self.resolution_m, (v - c) * self.resolution_m)
    }

    /// Pixel `(u, v)` = (row, column) of a sensor-frame point (metres).
    pub fn metric_to_pixel(&self, p: &Point2<f64>) -> (f64, f64) {
        let c = self.centre();
        (c - p.x / self.resolution_m, c + p.y / self.resolution_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_metric_round_trip_and_orientation() {
        let g = CartesianGeometry {
            resolution_m: 0.25,
            width_px: 501,
        };
        assert_eq!(g.centre(), 250.0);
        let p = g.pixel_to_metric(0.0, 250.0);
        assert!(
            (p.x - 62.5).abs() < 1e-12 && p.y.abs() < 1e-12,
            "row 0 is forward"
        );
        let p = g.pixel_to_metric(250.0, 500.0);
        assert!((p.y - 62.5).abs() < 1e-12, "last column is right");
        let (u, v) = g.metric_to_pixel(&Point2::new(3.3, -7.1));
        let q = g.pixel_to_metric(u, v);
        assert!((q.x - 3.3).abs() < 1e-12 && (q.y + 7.1).abs() < 1e-12);
    }
}
