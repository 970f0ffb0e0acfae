//! The small 8-bit Cartesian image of a scan for `run.mcap`.
//!
//! Display mapping: pixel = min(255, power / 255 * gain * 255), then the image's noise floor
//! (the `noise_percentile`-th percentile of its pixels: most of a radar image is background)
//! is subtracted and the rest stretched back to 0..255. Structure stays, the speckle of the
//! background goes, and the PNG gets about half as large (a simulated urban scan at 256 px:
//! 55 KB without the floor, 32 KB with the 75th percentile).

use ndarray::Array2;
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::PolarScan;

use crate::output::settings::OutputConfig;

/// Converts scans to display images, rebuilding the sample map only when the scan layout
/// changes.
pub struct ScanImager {
    config: CartesianConfig,
    gain: f32,
    noise_percentile: f64,
    grid: Option<CartesianGrid>,
    buffer: Array2<f32>,
}

impl ScanImager {
    /// An imager for `width_px` x `width_px` images at `resolution_m` metres per pixel;
    /// pixel = min(255, power / 255 * gain * 255), with the default noise floor
    /// (`OutputConfig::mcap_image_noise_percentile`).
    pub fn new(width_px: usize, resolution_m: f64, gain: f64) -> Self {
        ScanImager {
            config: CartesianConfig {
                resolution_m,
                width_px,
                interpolate_crossover: true,
                slant_height_m: 0.0,
            },
            gain: gain as f32,
            noise_percentile: OutputConfig::default().mcap_image_noise_percentile,
            grid: None,
            buffer: Array2::zeros((width_px, width_px)),
        }
    }

    /// The imager the `[output]` settings describe (size, resolution, gain, noise floor).
    pub fn from_config(config: &OutputConfig) -> Self {
        ScanImager::new(
            config.mcap_image_width_px,
            config.mcap_image_resolution_m,
            config.mcap_image_gain,
        )
        .with_noise_percentile(config.mcap_image_noise_percentile)
    }

    /// Sets the percentile of the image's pixels taken as its noise floor (0 keeps the plain
    /// gain mapping), clamped to 0..=100.
    pub fn with_noise_percentile(mut self, percentile: f64) -> Self {
        self.noise_percentile = if percentile.is_finite() {
            percentile.clamp(0.0, 100.0)
        } else {
            0.0
        };
        self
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
        let mut pixels: Vec<u8> = self
            .buffer
            .iter()
            .map(|v| (v * gain).clamp(0.0, 255.0) as u8)
            .collect();
        subtract_floor(&mut pixels, self.noise_percentile);
        let w = self.config.width_px;
        Ok((pixels, w, w))
    }
}

/// Subtracts the `percentile`-th percentile of `pixels` and stretches the rest to 0..255.
fn subtract_floor(pixels: &mut [u8], percentile: f64) {
    if pixels.is_empty() || percentile <= 0.0 {
        return;
    }
    let mut histogram = [0usize; 256];
    for &p in pixels.iter() {
        histogram[p as usize] += 1;
    }
    let rank = ((percentile / 100.0) * pixels.len() as f64).ceil() as usize;
    let mut seen = 0;
    let mut floor = 255usize;
    for (value, &n) in histogram.iter().enumerate() {
        seen += n;
        if seen >= rank.max(1) {
            floor = value;
            break;
        }
    }
    if floor == 0 {
        return;
    }
    if floor >= 255 {
        pixels.iter_mut().for_each(|p| *p = 0);
        return;
    }
    let scale = 255.0 / (255 - floor) as f32;
    let mut table = [0u8; 256];
    for (v, t) in table.iter_mut().enumerate() {
        *t = ((v.saturating_sub(floor)) as f32 * scale)
            .round()
            .min(255.0) as u8;
    }
    pixels.iter_mut().for_each(|p| *p = table[*p as usize]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_removes_the_background_and_keeps_the_peaks() {
        // 90 % background at 40, a few targets at 100 and 255.
        let mut pixels: Vec<u8> = std::iter::repeat_n(40u8, 90)
            .chain(std::iter::repeat_n(100u8, 5))
            .chain(std::iter::repeat_n(255u8, 5))
            .collect();
        subtract_floor(&mut pixels, 75.0);
        assert!(pixels[..90].iter().all(|&p| p == 0));
        assert_eq!(pixels[95], 255);
        // 100 stretched from 40..255 to 0..255.
        assert_eq!(pixels[90], ((60.0f32 * 255.0 / 215.0).round()) as u8);
    }

    #[test]
    fn percentile_zero_and_empty_images_are_left_alone() {
        let mut pixels = vec![10u8, 20, 30];
        subtract_floor(&mut pixels, 0.0);
        assert_eq!(pixels, vec![10, 20, 30]);
        let mut empty: Vec<u8> = Vec::new();
        subtract_floor(&mut empty, 75.0);
        assert!(empty.is_empty());
        // A flat image at the floor becomes black, not a division by zero.
        let mut flat = vec![255u8; 8];
        subtract_floor(&mut flat, 50.0);
        assert!(flat.iter().all(|&p| p == 0));
    }

    #[test]
    fn a_scan_image_has_the_configured_size_and_a_dark_background() {
        let rows = 400;
        let bins = 600;
        let mut power = vec![10u8; rows * bins];
        // A ring of strong returns at bin 300 (13 m).
        for r in 0..rows {
            power[r * bins + 300] = 200;
        }
        let scan = PolarScan {
            timestamps: (0..rows as i64).map(|r| 1_000_000 + r * 625).collect(),
            encoders: (0..rows).map(|r| (r * 14) as u16).collect(),
            valid_bytes: vec![255; rows],
            power,
            bins,
            range_resolution: 0.0432,
        };
        let config = OutputConfig {
            mcap_image_width_px: 64,
            ..Default::default()
        };
        let (pixels, w, h) = ScanImager::from_config(&config).image(&scan).unwrap();
        assert_eq!((w, h, pixels.len()), (64, 64, 64 * 64));
        let dark = pixels.iter().filter(|&&p| p == 0).count();
        assert!(dark > pixels.len() / 2, "{dark} dark pixels");
        assert!(pixels.iter().any(|&p| p > 100));
    }
}
