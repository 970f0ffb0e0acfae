//! The Cartesian image geometry (SDK conventions) and polar -> Cartesian conversion.
//!
//! Pixel (row `u`, column `v`, both possibly fractional) maps to the sensor frame as
//! `x = (c - u) * res` (forward is image up) and `y = (v - c) * res` (right is image right),
//! with `c = (width - 1) / 2`, exactly as the Oxford SDK (DESIGN.md section 2).
//!
//! The conversion is a private stand-in for `radar_io::cartesian::CartesianGrid` (not in
//! radar-io yet when this crate was written): a precomputed bilinear sample map with the
//! SDK's crossover wrap, zero outside the data.

use nalgebra::Point2;
use ndarray::Array2;
use radar_io::PolarScan;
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
        if self.width_px < 16 {
            return Err(KeypointError::InvalidConfig(format!(
                "width_px must be at least 16, got {}",
                self.width_px
            )));
        }
        Ok(())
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

/// One pixel's bilinear sample in the crossover-padded polar array.
#[derive(Debug, Clone, Copy)]
struct Sample {
    /// Flat index of pixel in the output image.
    pixel: u32,
    /// Padded row (0 = last azimuth row, 1..=rows = the scan's rows, rows + 1 = first row).
    row: u16,
    /// Range bin of the left neighbour.
    bin: u16,
    /// Fractional part along rows.
    fr: f32,
    /// Fractional part along bins.
    fb: f32,
}

/// A precomputed polar -> Cartesian sample map for one azimuth layout.
#[derive(Debug, Clone)]
pub struct PolarToCartesian {
    geometry: CartesianGeometry,
    encoders: Vec<u16>,
    bins: usize,
    range_resolution: f64,
    samples: Vec<Sample>,
}

impl PolarToCartesian {
    /// Builds the sample map for the azimuth layout, bin count and range resolution of `scan`.
    ///
    /// Azimuths are assumed uniformly spaced (as the SDK does: only the first two are used).
    pub fn for_scan(geometry: CartesianGeometry, scan: &PolarScan) -> Result<Self> {
        geometry.validate()?;
        let rows = scan.rows();
        if rows < 2 || scan.bins < 2 || scan.power.len() != rows * scan.bins {
            return Err(KeypointError::InvalidInput(format!(
                "polar scan needs at least 2 rows and 2 bins with rows x bins power values, got {} rows, {} bins, {} values",
                rows,
                scan.bins,
                scan.power.len()
            )));
        }
        if rows > u16::MAX as usize - 2 || scan.bins > u16::MAX as usize {
            return Err(KeypointError::InvalidInput(format!(
                "polar scan too large: {rows} rows, {} bins",
                scan.bins
            )));
        }
        let az = scan.azimuths();
        let mut step = az[1] - az[0];
        if step <= 0.0 {
            step += 2.0 * std::f64::consts::PI;
        }
        if !(step > 0.0 && step.is_finite()) {
            return Err(KeypointError::InvalidInput(
                "polar scan azimuths are not increasing".into(),
            ));
        }
        let w = geometry.width_px;
        let res_p = scan.range_resolution;
        let mut samples = Vec::with_capacity(w * w);
        for i in 0..w {
            for j in 0..w {
                let p = geometry.pixel_to_metric(i as f64, j as f64);
                let r = (p.x * p.x + p.y * p.y).sqrt();
                let mut angle = p.y.atan2(p.x);
                if angle < 0.0 {
                    angle += 2.0 * std::f64::consts::PI;
                }
                let su = ((r - res_p / 2.0) / res_p).max(0.0);
                let sv = (angle - az[0]) / step + 1.0;
                let b0 = su.floor();
                let r0 = sv.floor();
                if b0 < 0.0 || b0 as usize >= scan.bins || r0 < 0.0 || r0 as usize > rows + 1 {
                    continue;
                }
                samples.push(Sample {
                    pixel: (i * w + j) as u32,
                    row: r0 as u16,
                    bin: b0 as u16,
                    fr: (sv - r0) as f32,
                    fb: (su - b0) as f32,
                });
            }
        }
        Ok(Self {
            geometry,
            encoders: scan.encoders.clone(),
            bins: scan.bins,
            range_resolution: scan.range_resolution,
            samples,
        })
    }

    /// The image geometry this map produces.
    pub fn geometry(&self) -> &CartesianGeometry {
        &self.geometry
    }

    /// Whether `scan` has the azimuth layout, bins and range resolution this map was built for.
    pub fn fits(&self, scan: &PolarScan) -> bool {
        scan.bins == self.bins
            && scan.range_resolution == self.range_resolution
            && scan.encoders == self.encoders
    }

    /// Converts `scan` (which must [`fit`](Self::fits)) to a Cartesian image of power / 255.
    pub fn convert(&self, scan: &PolarScan) -> Array2<f32> {
        let w = self.geometry.width_px;
        let rows = scan.rows();
        let bins = self.bins;
        let mut out = Array2::<f32>::zeros((w, w));
        let flat = out.as_slice_mut().expect("standard layout");
        let at = |padded_row: usize, bin: usize| -> f32 {
            if bin >= bins || padded_row > rows + 1 {
                return 0.0;
            }
            let row = match padded_row {
                0 => rows - 1,
                r if r == rows + 1 => 0,
                r => r - 1,
            };
            scan.power[row * bins + bin] as f32
        };
        for s in &self.samples {
            let r = s.row as usize;
            let b = s.bin as usize;
            let v00 = at(r, b);
            let v01 = at(r, b + 1);
            let v10 = at(r + 1, b);
            let v11 = at(r + 1, b + 1);
            let top = v00 + (v01 - v00) * s.fb;
            let bottom = v10 + (v11 - v10) * s.fb;
            flat[s.pixel as usize] = (top + (bottom - top) * s.fr) / 255.0;
        }
        out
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

    #[test]
    fn single_bright_azimuth_lands_where_expected() {
        // 400 rows, row 100 (azimuth ~ 90 deg = right) bright at bin 200 (8.66 m).
        let rows = 400;
        let bins = 300;
        let mut power = vec![0u8; rows * bins];
        power[100 * bins + 200] = 255;
        let scan = PolarScan {
            timestamps: (0..rows as i64).collect(),
            encoders: (0..rows).map(|i| (i * 14) as u16).collect(),
            valid_bytes: vec![255; rows],
            power,
            bins,
            range_resolution: 0.0432,
        };
        let g = CartesianGeometry {
            resolution_m: 0.1,
            width_px: 201,
        };
        let map = PolarToCartesian::for_scan(g, &scan).unwrap();
        assert!(map.fits(&scan));
        let img = map.convert(&scan);
        let (mut best, mut at) = (0.0, (0, 0));
        for ((i, j), &v) in img.indexed_iter() {
            if v > best {
                best = v;
                at = (i, j);
            }
        }
        let p = g.pixel_to_metric(at.0 as f64, at.1 as f64);
        let r = (200.0 + 0.5) * 0.0432;
        assert!(p.x.abs() < 0.3, "x {}", p.x);
        assert!((p.y - r).abs() < 0.15, "y {} vs {r}", p.y);
    }
}
