//! Polar -> Cartesian conversion of a masked scan for the matcher.
//!
//! SDK conventions (DESIGN.md section 2): pixel (row i, col j) is at `x = (c - i) res`
//! (forward up), `y = (j - c) res` (right), radar at the centre pixel `c = w / 2`; azimuth
//! `atan2(y, x)` in `[0, 2 pi)` sampled bilinearly with the SDK's wrap-around between the last
//! and first azimuth; bin k centred at `(k + 0.5) * range_resolution`; zero outside the data.
//!
//! Unlike the SDK's remap, range is first averaged over blocks of `round(res /
//! range_resolution)` bins (an anti-aliasing filter: a 0.4 m pixel covers ~9 bins of
//! 4.32 cm, which plain bilinear sampling would pick two of), and only the disk of radius
//! `c` pixels (the matcher's field of view) is filled.
//!
//! This is a private helper of the matcher; `radar_io::cartesian` is the general converter.

use ndarray::Array2;
use radar_io::PolarScan;

use crate::error::OdomError;

/// One output pixel's bilinear taps into the range-pooled polar image.
#[derive(Debug, Clone, Copy)]
struct Tap {
    /// Output index `i * w + j`.
    out: u32,
    /// Rows (azimuths) blended, and the weight of `r1`.
    r0: u32,
    r1: u32,
    wr: f32,
    /// Pooled bin (the next one is `b0 + 1`) and the weight of the next one.
    b0: u32,
    wb: f32,
}

/// Precomputed polar -> Cartesian sample map for one azimuth layout.
#[derive(Debug, Clone)]
pub(crate) struct PolarToCartesian {
    width: usize,
    rows: usize,
    bins: usize,
    encoder0: u16,
    encoder1: u16,
    range_resolution: f64,
    pool: usize,
    /// Full-resolution bins the masks need (`pooled_bins * pool`).
    used_bins: usize,
    pooled_bins: usize,
    taps: Vec<Tap>,
    pooled: Vec<f32>,
}

impl PolarToCartesian {
    /// Builds the map for `scan`'s layout: `width x width` pixels of `resolution_m`.
    pub(crate) fn for_scan(
        scan: &PolarScan,
        resolution_m: f64,
        width: usize,
        slant_height_m: f64,
    ) -> Result<Self, OdomError> {
        let rows = scan.rows();
        if rows < 2 || scan.bins == 0 {
            return Err(OdomError::InvalidInput(format!(
                "scan has {rows} azimuths and {} bins; need at least 2 and 1",
                scan.bins
            )));
        }
        let az0 = PolarScan::encoder_to_azimuth(scan.encoders[0]);
        let az1 = PolarScan::encoder_to_azimuth(scan.encoders[1]);
        let step = az1 - az0;
        let nominal = std::f64::consts::TAU / rows as f64;
        if !(step > 0.5 * nominal && step < 1.5 * nominal) {
            return Err(OdomError::InvalidInput(format!(
                "azimuth step {step:.5} rad between the first two rows is far from 2 pi / {rows}"
            )));
        }
        let rr = scan.range_resolution;
        let pool = ((resolution_m / rr).round() as usize).max(1);
        let prr = pool as f64 * rr;
        let c = (width / 2) as f64;
        let max_range = c * resolution_m + 2.0 * prr;
        let pooled_bins = ((max_range / prr).ceil() as usize + 2).min(scan.bins.div_ceil(pool));
        let used_bins = pooled_bins * pool;
        let mut taps = Vec::new();
        let r2 = c * c;
        for i in 0..width {
            for j in 0..width {
                let (di, dj) = (i as f64 - c, j as f64 - c);
                if di * di + dj * dj > r2 {
                    continue;
                }
                let x = (c - i as f64) * resolution_m;
                let y = (j as f64 - c) * resolution_m;
                // the slant range a reflector at this ground position is seen at
                let range = (x * x + y * y + slant_height_m * slant_height_m).sqrt();
                let mut ang = y.atan2(x);
                if ang < 0.0 {
                    ang += std::f64::consts::TAU;
                }
                let u = ((range - prr / 2.0) / prr).max(0.0);
                let v = (ang - az0) / step;
                let b0 = u.floor();
                if b0 as usize >= pooled_bins {
                    continue;
                }
                let vf = v.floor();
                let r0 = (vf as i64).rem_euclid(rows as i64) as u32;
                let r1 = ((vf as i64) + 1).rem_euclid(rows as i64) as u32;
                taps.push(Tap {
                    out: (i * width + j) as u32,
                    r0,
                    r1,
                    wr: (v - vf) as f32,
                    b0: b0 as u32,
                    wb: (u - b0) as f32,
                });
            }
        }
        Ok(Self {
            width,
            rows,
            bins: scan.bins,
            encoder0: scan.encoders[0],
            encoder1: scan.encoders[1],
            range_resolution: rr,
            pool,
            used_bins,
            pooled_bins,
            taps,
            pooled: vec![0.0; rows * pooled_bins],
        })
    }

    /// Whether `scan` has the layout this map was built for.
    pub(crate) fn fits(&self, scan: &PolarScan) -> bool {
        scan.rows() == self.rows
            && scan.bins == self.bins
            && scan.encoders.first() == Some(&self.encoder0)
            && scan.encoders.get(1) == Some(&self.encoder1)
            && scan.range_resolution == self.range_resolution
    }

    /// Full-resolution bins per azimuth that [`Self::convert`] reads.
    pub(crate) fn used_bins(&self) -> usize {
        self.used_bins
    }

    /// Azimuth rows.
    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    /// Converts the masked polar power `polar` (row-major `rows x used_bins`) into `out`
    /// (`width x width`; pixels outside the disk are set to 0).
    pub(crate) fn convert(
        &mut self,
        polar: &[f32],
        out: &mut Array2<f32>,
    ) -> Result<(), OdomError> {
        if polar.len() != self.rows * self.used_bins || out.dim() != (self.width, self.width) {
            return Err(OdomError::InvalidInput(format!(
                "conversion buffers of {} and {:?} do not fit {} x {} bins / {} px",
                polar.len(),
                out.dim(),
                self.rows,
                self.used_bins,
                self.width
            )));
        }
        let inv = 1.0 / self.pool as f32;
        for (src, dst) in polar
            .chunks_exact(self.used_bins)
            .zip(self.pooled.chunks_exact_mut(self.pooled_bins))
        {
            for (d, block) in dst.iter_mut().zip(src.chunks_exact(self.pool)) {
                *d = block.iter().sum::<f32>() * inv;
            }
        }
        let flat = out
            .as_slice_mut()
            .ok_or_else(|| OdomError::InvalidInput("output image not contiguous".into()))?;
        flat.fill(0.0);
        let pb = self.pooled_bins;
        let p = &self.pooled;
        for t in &self.taps {
            let b0 = t.b0 as usize;
            let row = |r: u32| {
                let base = r as usize * pb + b0;
                let a = p[base];
                let b = if b0 + 1 < pb { p[base + 1] } else { 0.0 };
                a + (b - a) * t.wb
            };
            let a = row(t.r0);
            let b = row(t.r1);
            flat[t.out as usize] = a + (b - a) * t.wr;
        }
        Ok(())
    }
}
