//! Polar -> Cartesian conversion with the official SDK's conventions
//! (`radar_polar_to_cartesian` of robotcar-dataset-sdk, see `tiny/golden/README.md`).
//!
//! Grid: pixel (row i, col j) has `x = (c - i) * res` (forward, image up) and
//! `y = (j - c) * res` (right), with `c = w / 2` for odd widths (the radar is the centre
//! pixel) and `w / 2 - 0.5` for even widths. Each pixel samples the polar image at
//! `u = max(0, (r - res_polar / 2) / res_polar)` (fractional bin) and
//! `v = (angle - az[0]) / (az[1] - az[0])` (fractional row), all computed in float32 as the
//! SDK does, then bilinear interpolation with zeros outside the data. With
//! `interpolate_crossover`, the last and first rows are joined across the wrap-around.
//!
//! The SDK quirks are reproduced: only `az[0]` and `az[1]` are used (uniform spacing
//! assumed), and the centre pixel of an odd grid is sampled at angle pi (its x is `-0.0`).
//! The sample map (indices and bilinear weights) is computed once per grid and azimuth
//! layout and reused for every scan.

use ndarray::Array2;
use rayon::prelude::*;

use crate::error::{IoError, Result};
use crate::polar::PolarScan;

/// Largest accepted image width, pixels (the sample map takes 24 bytes per pixel: 400 MB).
pub const MAX_WIDTH_PX: usize = 4096;

/// Output pixels above which conversion is split over threads.
const PARALLEL_MIN_PIXELS: usize = 32 * 1024;

/// What Cartesian image to make.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct CartesianConfig {
    /// Metres per pixel. Default 0.25.
    pub resolution_m: f64,
    /// Image width and height, pixels. Default 501 (an odd width puts the radar on the
    /// centre pixel).
    pub width_px: usize,
    /// Interpolate across the wrap-around between the last and first azimuth rows, as the
    /// SDK's default does. Default true.
    pub interpolate_crossover: bool,
    /// Height of the reflectors relative to the antenna, metres: each pixel at ground range
    /// `r` samples the polar data at slant range `sqrt(r^2 + h^2)`. Default 0 (ground range
    /// = slant range, as the SDK's conversion does; only then is the output SDK-exact). A
    /// scan matcher wants the projection: a spinning radar measures slant range, so raised
    /// reflectors appear pushed outwards by about `h^2 / 2r`, most near the sensor.
    pub slant_height_m: f64,
}

impl Default for CartesianConfig {
    fn default() -> Self {
        CartesianConfig {
            resolution_m: 0.25,
            width_px: 501,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        }
    }
}

/// A polar value that can be sampled: raw `u8` power becomes `power / 255` (float32
/// division, as the SDK), `f32` is used as is (e.g. a mask in polar form).
pub trait PolarSample: Copy + Send + Sync {
    /// The value as the SDK's float32.
    fn to_f32(self) -> f32;
}

impl PolarSample for u8 {
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32 / 255.0
    }
}

impl PolarSample for f32 {
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
}

/// The four bilinear taps of one output pixel: `polar[a]`, `polar[a + 1]`, `polar[b]`,
/// `polar[b + 1]` with weights `w`. Taps outside the data have weight 0 and an in-bounds
/// index.
#[derive(Debug, Clone, Copy, Default)]
struct Tap {
    a: u32,
    b: u32,
    w: [f32; 4],
}

/// A precomputed polar -> Cartesian sample map for one grid and one azimuth layout.
#[derive(Debug, Clone)]
pub struct CartesianGrid {
    config: CartesianConfig,
    rows: usize,
    bins: usize,
    /// SDK float32 values the map was built from: `az[0]`, `az[1]`, range resolution.
    az0: f32,
    az1: f32,
    range_resolution: f32,
    taps: Vec<Tap>,
}

impl CartesianGrid {
    /// Builds the sample map for `config` and a polar layout: per-row `azimuths` (radians;
    /// only the first two are used, like the SDK), `bins` range bins of `range_resolution`
    /// metres.
    pub fn new(
        config: CartesianConfig,
        azimuths: &[f64],
        bins: usize,
        range_resolution: f64,
    ) -> Result<Self> {
        let bad = |s: String| Err(IoError::InvalidArgument(s));
        if !(config.resolution_m.is_finite() && config.resolution_m > 0.0) {
            return bad(format!(
                "Cartesian resolution {} m is not a positive number",
                config.resolution_m
            ));
        }
        if config.width_px == 0 || config.width_px > MAX_WIDTH_PX {
            return bad(format!(
                "Cartesian width {} px is outside 1..={MAX_WIDTH_PX}",
                config.width_px
            ));
        }
        let rows = azimuths.len();
        if rows < 2 || rows > u32::MAX as usize / 2 {
            return bad(format!("{rows} azimuth rows: need at least 2"));
        }
        if bins < 2 || rows.saturating_mul(bins) > u32::MAX as usize - 1 {
            return bad(format!("{bins} range bins: need at least 2"));
        }
        if !(range_resolution.is_finite() && range_resolution > 0.0) {
            return bad(format!(
                "range resolution {range_resolution} m is not a positive number"
            ));
        }
        let (az0, az1) = (azimuths[0] as f32, azimuths[1] as f32);
        if !(config.slant_height_m.is_finite() && config.slant_height_m.abs() < 100.0) {
            return bad(format!(
                "slant height {} m is not a number within +-100 m",
                config.slant_height_m
            ));
        }
        let step = az1 - az0;
        if !(step.is_finite() && step > 0.0) {
            return bad(format!(
                "azimuth step {step} rad between the first two rows is not positive"
            ));
        }
        let mut grid = CartesianGrid {
            config,
            rows,
            bins,
            az0,
            az1,
            range_resolution: range_resolution as f32,
            taps: Vec::new(),
        };
        grid.taps = grid.build_taps();
        Ok(grid)
    }

    /// Builds the sample map for the azimuth layout, bins and range resolution of `scan`.
    pub fn for_scan(config: CartesianConfig, scan: &PolarScan) -> Result<Self> {
        Self::new(config, &scan.azimuths(), scan.bins, scan.range_resolution)
    }

    /// Whether `scan` has the layout this map was built for (rows, bins, the first two
    /// azimuths and the range resolution, as the SDK's float32 values), so that
    /// [`convert`](Self::convert) gives what a fresh map would.
    pub fn fits(&self, scan: &PolarScan) -> bool {
        scan.rows() == self.rows
            && scan.bins == self.bins
            && scan.range_resolution as f32 == self.range_resolution
            && PolarScan::encoder_to_azimuth(scan.encoders[0]) as f32 == self.az0
            && PolarScan::encoder_to_azimuth(scan.encoders[1]) as f32 == self.az1
    }

    /// The grid's configuration.
    pub fn config(&self) -> &CartesianConfig {
        &self.config
    }

    /// Image width (= height), pixels.
    pub fn width(&self) -> usize {
        self.config.width_px
    }

    /// Azimuth rows the map expects.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Range bins the map expects.
    pub fn bins(&self) -> usize {
        self.bins
    }

    /// The radar's position in pixel coordinates (row = col): `w / 2` rounded down for odd
    /// widths, `w / 2 - 0.5` for even widths.
    pub fn centre_px(&self) -> f64 {
        let w = self.config.width_px;
        if w % 2 == 1 {
            (w / 2) as f64
        } else {
            w as f64 / 2.0 - 0.5
        }
    }

    /// Sensor-frame position (x forward, y right; metres) of the centre of pixel
    /// (`row`, `col`).
    pub fn pixel_to_xy(&self, row: f64, col: f64) -> (f64, f64) {
        let c = self.centre_px();
        let r = self.config.resolution_m;
        ((c - row) * r, (col - c) * r)
    }

    /// Fractional pixel (row, col) of the sensor-frame point (x forward, y right; metres).
    pub fn xy_to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let c = self.centre_px();
        let r = self.config.resolution_m;
        (c - x / r, c + y / r)
    }

    /// Converts a scan's power (`power / 255`) into a new `(w, w)` image.
    ///
    /// # Panics
    /// When the scan's rows x bins differ from the map's (check [`fits`](Self::fits)).
    pub fn convert(&self, scan: &PolarScan) -> Array2<f32> {
        let w = self.config.width_px;
        let mut out = Array2::zeros((w, w));
        self.convert_into(&scan.power, &mut out);
        out
    }

    /// Converts polar values (`rows x bins`, row-major) into `out`, which is replaced by a
    /// `(w, w)` array if it has another shape.
    ///
    /// # Panics
    /// When `polar.len() != rows * bins` of this map.
    pub fn convert_into<T: PolarSample>(&self, polar: &[T], out: &mut Array2<f32>) {
        assert_eq!(
            polar.len(),
            self.rows * self.bins,
            "polar data has {} values, the Cartesian map expects {} rows x {} bins",
            polar.len(),
            self.rows,
            self.bins
        );
        let w = self.config.width_px;
        if out.dim() != (w, w) || !out.is_standard_layout() {
            *out = Array2::zeros((w, w));
        }
        let dst = out.as_slice_mut().expect("standard layout");
        let fill = |(row_out, row_taps): (&mut [f32], &[Tap])| {
            for (o, t) in row_out.iter_mut().zip(row_taps) {
                let (a, b) = (t.a as usize, t.b as usize);
                *o = t.w[0] * polar[a].to_f32()
                    + t.w[1] * polar[a + 1].to_f32()
                    + t.w[2] * polar[b].to_f32()
                    + t.w[3] * polar[b + 1].to_f32();
            }
        };
        if w * w >= PARALLEL_MIN_PIXELS {
            dst.par_chunks_mut(w)
                .zip(self.taps.par_chunks(w))
                .for_each(fill);
        } else {
            dst.chunks_mut(w).zip(self.taps.chunks(w)).for_each(fill);
        }
    }

    /// The SDK's float32 pixel coordinates: `linspace(-m, m, w)` computed in f64, then cast.
    fn coords(&self) -> Vec<f32> {
        let w = self.config.width_px;
        let res = self.config.resolution_m;
        let m = if w % 2 == 0 {
            (w as f64 / 2.0 - 0.5) * res
        } else {
            (w / 2) as f64 * res
        };
        if w == 1 {
            return vec![(-m) as f32];
        }
        let step = (m - -m) / (w - 1) as f64;
        let mut c: Vec<f32> = (0..w).map(|k| (k as f64 * step + -m) as f32).collect();
        c[w - 1] = m as f32;
        c
    }

    fn build_taps(&self) -> Vec<Tap> {
        let w = self.config.width_px;
        let coords = self.coords();
        let mut taps = vec![Tap::default(); w * w];
        let build_row = |(i, row): (usize, &mut [Tap])| {
            let x = -coords[i]; // negated, so the centre is -0.0 (SDK quirk: angle pi)
            for (j, tap) in row.iter_mut().enumerate() {
                *tap = self.tap_at(x, coords[j]);
            }
        };
        if w * w >= PARALLEL_MIN_PIXELS {
            taps.par_chunks_mut(w).enumerate().for_each(build_row);
        } else {
            taps.chunks_mut(w).enumerate().for_each(build_row);
        }
        taps
    }

    /// The taps for sensor-frame float32 coordinates (`x` forward, `y` right).
    fn tap_at(&self, x: f32, y: f32) -> Tap {
        let h = self.config.slant_height_m as f32;
        let range = (y * y + x * x + h * h).sqrt();
        let mut angle = atan2_f32(y, x);
        if angle < 0.0 {
            angle += 2.0 * std::f32::consts::PI;
        }
        let res = self.range_resolution;
        let mut u = (range - res / 2.0) / res;
        if u < 0.0 {
            u = 0.0;
        }
        let mut v = (angle - self.az0) / (self.az1 - self.az0);
        let padded_rows = if self.config.interpolate_crossover {
            v += 1.0;
            self.rows + 2
        } else {
            self.rows
        };
        // bilinear weights along range (columns) and azimuth (padded rows)
        let (u0, fu) = (u.floor(), u - u.floor());
        let (v0, fv) = (v.floor(), v - v.floor());
        let col_taps = [(u0 as f64, 1.0 - fu), (u0 as f64 + 1.0, fu)];
        let row_taps = [(v0 as f64, 1.0 - fv), (v0 as f64 + 1.0, fv)];
        let in_cols = |c: f64| c >= 0.0 && c < self.bins as f64;
        let in_rows = |r: f64| r >= 0.0 && r < padded_rows as f64;
        // columns: a left index `left` with `left + 1` in bounds, and weights of both
        let (left, wl, wr) = match (in_cols(col_taps[0].0), in_cols(col_taps[1].0)) {
            (true, true) => (col_taps[0].0 as usize, col_taps[0].1, col_taps[1].1),
            (false, true) => (0, col_taps[1].1, 0.0), // only column 0
            (true, false) => (self.bins - 2, 0.0, col_taps[0].1), // only the last column
            (false, false) => return Tap::default(),
        };
        let polar_row = |padded: usize| -> usize {
            if !self.config.interpolate_crossover {
                padded
            } else if padded == 0 {
                self.rows - 1
            } else if padded == self.rows + 1 {
                0
            } else {
                padded - 1
            }
        };
        let row_of = |(r, wgt): (f64, f32)| -> (usize, f32) {
            if in_rows(r) {
                (polar_row(r as usize), wgt)
            } else {
                (0, 0.0)
            }
        };
        let (ra, wa) = row_of(row_taps[0]);
        let (rb, wb) = row_of(row_taps[1]);
        if wa == 0.0 && wb == 0.0 {
            return Tap::default();
        }
        Tap {
            a: (ra * self.bins + left) as u32,
            b: (rb * self.bins + left) as u32,
            w: [wa * wl, wa * wr, wb * wl, wb * wr],
        }
    }

    /// The map's fractional sample coordinates `(u, v)` for pixel (`row`, `col`), as the SDK
    /// passes them to `cv2.remap` (`v` includes the crossover padding offset). For tests
    /// and diagnostics.
    pub fn sample_uv(&self, row: usize, col: usize) -> (f32, f32) {
        let coords = self.coords();
        let (x, y) = (-coords[row], coords[col]);
        let range = (y * y + x * x).sqrt();
        let mut angle = atan2_f32(y, x);
        if angle < 0.0 {
            angle += 2.0 * std::f32::consts::PI;
        }
        let res = self.range_resolution;
        let u = ((range - res / 2.0) / res).max(0.0);
        let mut v = (angle - self.az0) / (self.az1 - self.az0);
        if self.config.interpolate_crossover {
            v += 1.0;
        }
        (u, v)
    }
}

/// `atan2` of float32 inputs, correctly rounded to float32 (computed in f64).
///
/// The SDK's NumPy uses a SIMD `arctan2` that differs from this by up to 3 ulp on some
/// pixels; the resulting `v` differs by at most 2 float32 ulp (6.1e-5 rows at v ~ 400) and
/// the image by well under 1e-5. `atan2(+0, -0) = pi`, as in the SDK.
fn atan2_f32(y: f32, x: f32) -> f32 {
    (y as f64).atan2(x as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform_azimuths(rows: usize) -> Vec<f64> {
        (0..rows)
            .map(|i| (i as f64 + 0.5) * std::f64::consts::TAU / rows as f64)
            .collect()
    }

    #[test]
    fn constant_polar_gives_constant_disc_and_zero_outside() {
        let (rows, bins) = (64, 100);
        let config = CartesianConfig {
            resolution_m: 1.0,
            width_px: 41,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        };
        let grid = CartesianGrid::new(config, &uniform_azimuths(rows), bins, 0.25).unwrap();
        let polar = vec![0.5f32; rows * bins];
        let mut out = Array2::zeros((1, 1));
        grid.convert_into(&polar, &mut out);
        assert_eq!(out.dim(), (41, 41));
        // bins cover 25 m; pixels within 24 m are fully inside, beyond 25.2 m fully outside
        for ((i, j), &v) in out.indexed_iter() {
            let (x, y) = grid.pixel_to_xy(i as f64, j as f64);
            let r = (x * x + y * y).sqrt();
            if r < 24.0 {
                assert!((v - 0.5).abs() < 1e-6, "({i},{j}) r={r} v={v}");
            } else if r > 25.2 {
                assert_eq!(v, 0.0, "({i},{j}) r={r}");
            }
        }
    }

    #[test]
    fn orientation_forward_is_up_and_right_is_right() {
        let (rows, bins) = (400, 200);
        let az = uniform_azimuths(rows);
        let config = CartesianConfig {
            resolution_m: 1.0,
            width_px: 101,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        };
        let grid = CartesianGrid::new(config, &az, bins, 0.25).unwrap();
        // a target at azimuth ~90 deg (right), range 30 m
        let mut polar = vec![0u8; rows * bins];
        let row = 100; // azimuth (100.5)/400 * 2pi = 90.45 deg
        let bin = (30.0f64 / 0.25) as usize;
        for r in row - 2..=row + 2 {
            for b in bin - 4..=bin + 4 {
                polar[r * bins + b] = 255;
            }
        }
        let mut out = Array2::zeros((101, 101));
        grid.convert_into(&polar, &mut out);
        let (pi, pj) = grid.xy_to_pixel(0.0, 30.0);
        assert!(out[(pi.round() as usize, pj.round() as usize)] > 0.9);
        let (qi, qj) = grid.xy_to_pixel(0.0, -30.0);
        assert_eq!(out[(qi.round() as usize, qj.round() as usize)], 0.0);
        assert_eq!(grid.pixel_to_xy(50.0, 50.0), (0.0, 0.0));
        assert_eq!(grid.pixel_to_xy(0.0, 100.0), (50.0, 50.0));
    }

    #[test]
    fn slant_height_places_a_raised_reflector_at_its_ground_range() {
        // a reflector 3 m above the antenna at 8 m ground range, straight ahead, is seen at
        // slant range sqrt(8^2 + 3^2) = 8.544 m
        let (rows, bins, rr) = (400, 400, 0.0438);
        let az = uniform_azimuths(rows);
        let mut polar = vec![0u8; rows * bins];
        let bin = (8f64.hypot(3.0) / rr - 0.5).round() as usize;
        for r in (0..3).chain(rows - 3..rows) {
            polar[r * bins + bin] = 255;
        }
        let peak_x = |h: f64| {
            let config = CartesianConfig {
                resolution_m: 0.05,
                width_px: 401,
                slant_height_m: h,
                ..CartesianConfig::default()
            };
            let grid = CartesianGrid::new(config, &az, bins, rr).unwrap();
            let mut out = Array2::zeros((1, 1));
            grid.convert_into(&polar, &mut out);
            let c = grid.centre_px() as usize;
            let col = out.column(c);
            let (i, _) = col
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap();
            grid.pixel_to_xy(i as f64, c as f64).0
        };
        assert!((peak_x(0.0) - 8.544).abs() < 0.06, "{}", peak_x(0.0));
        assert!((peak_x(3.0) - 8.0).abs() < 0.06, "{}", peak_x(3.0));
        let bad = CartesianConfig {
            slant_height_m: f64::NAN,
            ..CartesianConfig::default()
        };
        assert!(CartesianGrid::new(bad, &az, bins, rr).is_err());
    }

    #[test]
    fn centre_pixel_is_sampled_at_angle_pi() {
        let az = uniform_azimuths(400);
        let grid = CartesianGrid::new(CartesianConfig::default(), &az, 3768, 0.0432).unwrap();
        let (u, v) = grid.sample_uv(250, 250);
        assert_eq!(u, 0.0);
        // angle pi -> row (pi - az0) / step + 1 = 199.5 + 1
        assert!((v - 200.5).abs() < 1e-3, "{v}");
    }

    #[test]
    fn bad_arguments_are_errors() {
        let az = uniform_azimuths(10);
        let c = CartesianConfig::default();
        assert!(CartesianGrid::new(c, &az[..1], 10, 0.1).is_err());
        assert!(CartesianGrid::new(c, &az, 1, 0.1).is_err());
        assert!(CartesianGrid::new(c, &az, 10, 0.0).is_err());
        let rev: Vec<f64> = az.iter().rev().copied().collect();
        assert!(CartesianGrid::new(c, &rev, 10, 0.1).is_err());
        let zero = CartesianConfig { width_px: 0, ..c };
        assert!(CartesianGrid::new(zero, &az, 10, 0.1).is_err());
        let neg = CartesianConfig {
            resolution_m: -1.0,
            ..c
        };
        assert!(CartesianGrid::new(neg, &az, 10, 0.1).is_err());
    }
}
