//! The small 8-bit Cartesian image of each scan for `run.mcap`.

use ndarray::Array2;
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::PolarScan;

/// Converts scans to display images, rebuilding the sample map only when the scan layout
/// changes.
pub struct ScanImager {
    config: CartesianConfig,
    gain: f32,
    grid: Option<CartesianGrid>,
    buffer: Array2<f32>,
}

impl ScanImager {
    /// An imager for `width_px` x `width_px` images at `resolution_m` metres per pixel;
    /// pixel = min(255, power / 255 * gain * 255).
    pub fn new(width_px: usize, resolution_m: f64, gain: f64) -> Self {
        ScanImager {
            config: CartesianConfig {
                resolution_m,
                width_px,
                interpolate_crossover: true,
            },
            gain: gain as f32,
            grid: None,
            buffer: Array2::zeros((width_px, width_px)),
        }
    }

    /// The image of `scan` (row-major, forward up) with its width and height.
    pub fn image(&mut self, scan: &PolarScan) -> anyhow::Result<(Vec<u8>, usize, usize)> {
        if !self.grid.as_ref().is_some_and(|g| g.fits(scan)) {
            self.grid = Some(CartesianGrid::for_scan(self.config, scan)?);
        }
        let Some(grid) = &self.grid else {
            anyhow::bail!("no Cartesian grid");
        };
        grid.convert_into(&scan.power, &mut self.buffer);
        let gain = self.gain * 255.0;
        let pixels = self
            .buffer
            .iter()
            .map(|v| (v * gain).clamp(0.0, 255.0) as u8)
            .collect();
        let w = self.config.width_px;
        Ok((pixels, w, w))
    }
}
