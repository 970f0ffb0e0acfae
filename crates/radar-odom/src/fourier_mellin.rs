//! Fourier-Mellin registration of two Cartesian radar images for ANY relative rotation
//! (thesis section 6.1.2): the rotation from the magnitude spectra, then the translation by
//! phase correlation.
//!
//! 1. Both images are tapered by a circular Tukey window about the sensor (so the window is
//!    rotation invariant) and zero-padded to a power-of-two FFT size.
//! 2. The magnitude of the 2D spectrum does not depend on translation and rotates with the
//!    image: `|F_b(k)| = |F_a(R k)|`. It is resampled on a log-polar grid (log radius, angle
//!    over [0, pi)), where the rotation becomes a circular shift along the angle axis.
//! 3. Phase correlation along the angle axis (each radius' normalised cross-power spectrum,
//!    summed over radii: the zero-scale slice of the 2D log-polar phase correlation, since
//!    both images have the same resolution) gives the yaw modulo pi, with sub-bin parabolic
//!    refinement. The ratio of its highest peak to the next peak is the rotation confidence.
//! 4. A magnitude spectrum is symmetric (`|F(-k)| = |F(k)|` for a real image), so `yaw` and
//!    `yaw + pi` are indistinguishable there. Both are tried: image b is rotated back by each
//!    candidate and phase-correlated with a for translation; the higher correlation peak wins.
//!
//! Conventions: images are `(w, w)` in the SDK layout, pixel (row i, col j) at
//! `x = (c - i) * res` (forward, image up), `y = (j - c) * res` (right), `c = (w - 1) / 2`
//! (`w / 2` for odd widths, as radar-io's Cartesian grid). The result is `T_a_b`, the pose of
//! b's frame in a's frame (gt convention; yaw positive = right turn): a point at `p_b` in b is
//! at `R(yaw) p_b + t` in a. Translations beyond half the padded FFT size wrap around.

use std::sync::Arc;

use ndarray::Array2;
use radar_io::Pose2;
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};

/// Options of the Fourier-Mellin registration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FourierMellinConfig {
    /// Angle samples of the log-polar spectrum over [0, pi). Default 720 (0.25 deg per bin,
    /// refined to sub-bin precision).
    pub angle_bins: usize,
    /// Log-spaced radius samples of the log-polar spectrum. Default 128.
    pub radius_bins: usize,
    /// Smallest sampled spectral radius as a fraction of the Nyquist radius (skips the DC
    /// region, where sensor-fixed low-frequency structure of real scans misleads the
    /// rotation). Default 0.1.
    pub min_radius_fraction: f64,
    /// Largest sampled spectral radius as a fraction of the Nyquist radius. Default 0.5.
    pub max_radius_fraction: f64,
    /// Fraction of the image radius over which the circular Tukey window tapers to 0.
    /// Default 0.3.
    pub taper_fraction: f64,
    /// Half-width around the best rotation peak excluded when looking for the second
    /// peak, degrees. Default 3.
    pub rotation_peak_exclusion_deg: f64,
    /// Half-width around the best translation peak excluded when looking for the second
    /// peak, pixels. Default 3.
    pub translation_peak_exclusion_px: usize,
    /// First step of the yaw refinement, degrees: the translation correlation peak is
    /// evaluated at the spectral yaw +- this step and a parabola through the three heights
    /// moves the yaw (the magnitude-spectrum estimate is biased towards multiples of the
    /// azimuth spacing by the polar sampling pattern, which both images share). 0 disables
    /// the refinement. Default 0.5.
    pub refine_step_deg: f64,
    /// Refinement rounds, each halving the step. Default 2.
    pub refine_rounds: usize,
    /// The translation phase correlation only uses frequencies below this fraction of the
    /// Nyquist radius (the bilinear rotation of b attenuates the highest ones, which would
    /// favour the unrotated yaw). Default 0.5.
    pub translation_band_fraction: f64,
}

impl Default for FourierMellinConfig {
    fn default() -> Self {
        FourierMellinConfig {
            angle_bins: 720,
            radius_bins: 128,
            min_radius_fraction: 0.1,
            max_radius_fraction: 0.5,
            taper_fraction: 0.3,
            rotation_peak_exclusion_deg: 3.0,
            translation_peak_exclusion_px: 3,
            refine_step_deg: 0.5,
            refine_rounds: 2,
            translation_band_fraction: 0.5,
        }
    }
}

/// Largest peak ratio reported (when the second peak is at or below zero).
pub const MAX_PEAK_RATIO: f64 = 1000.0;

/// The registration of image b against image a.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FourierMellinResult {
    /// `T_a_b`: pose of b's frame in a's frame, metres and radians (yaw in (-pi, pi]).
    pub pose: Pose2,
    /// Highest / second-highest peak of the rotation correlation (>= 1; near 1 means the
    /// rotation is ambiguous; capped at [`MAX_PEAK_RATIO`]).
    pub rotation_confidence: f64,
    /// Highest / second-highest peak of the translation phase correlation at the chosen
    /// rotation (>= 1, capped at [`MAX_PEAK_RATIO`]).
    pub translation_confidence: f64,
    /// Translation correlation peak of the chosen rotation over that of the rotation 180
    /// degrees away (>= 1: how clearly the magnitude-spectrum ambiguity was resolved).
    pub flip_confidence: f64,
    /// Height of the chosen translation phase-correlation peak (about 1 for identical
    /// content, near 0 for unrelated images).
    pub translation_peak: f64,
}

/// Why two images could not be registered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FourierMellinError {
    /// The two images differ in shape.
    #[error("images differ in shape: {a:?} vs {b:?}")]
    ShapeMismatch {
        /// Shape of image a.
        a: (usize, usize),
        /// Shape of image b.
        b: (usize, usize),
    },
    /// An image is not square or is smaller than 8 x 8 pixels.
    #[error("images must be square and at least 8 x 8 pixels, got {0:?}")]
    BadShape((usize, usize)),
    /// A pixel is NaN or infinite.
    #[error("image {image} has a non-finite pixel")]
    NonFinite {
        /// "a" or "b".
        image: &'static str,
    },
    /// An image is constant (e.g. empty): there is nothing to register.
    #[error("image {image} is constant: nothing to register")]
    Featureless {
        /// "a" or "b".
        image: &'static str,
    },
    /// The resolution or a configuration value is out of range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// A Fourier-Mellin registrar for one image width: FFT plans and the window, reusable.
pub struct FourierMellin {
    config: FourierMellinConfig,
    width: usize,
    n: usize,
    fft: Arc<dyn Fft<f32>>,
    ifft: Arc<dyn Fft<f32>>,
    angle_fft: Arc<dyn Fft<f32>>,
    angle_ifft: Arc<dyn Fft<f32>>,
    /// Circular Tukey window over the `width x width` image, row-major.
    window: Vec<f32>,
}

impl std::fmt::Debug for FourierMellin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FourierMellin")
            .field("config", &self.config)
            .field("width", &self.width)
            .field("fft_size", &self.n)
            .finish()
    }
}

/// Registers `b` against `a` (same square shape, `resolution_m` metres per pixel) with the
/// default configuration. See [`FourierMellin::register`].
pub fn register(
    a: &Array2<f32>,
    b: &Array2<f32>,
    resolution_m: f64,
) -> Result<FourierMellinResult, FourierMellinError> {
    let (rows, cols) = a.dim();
    if rows != cols {
        return Err(FourierMellinError::BadShape((rows, cols)));
    }
    FourierMellin::new(FourierMellinConfig::default(), rows)?.register(a, b, resolution_m)
}

impl FourierMellin {
    /// Plans the transforms for `(width, width)` images.
    pub fn new(config: FourierMellinConfig, width: usize) -> Result<Self, FourierMellinError> {
        let bad = |s: String| Err(FourierMellinError::InvalidArgument(s));
        if width < 8 {
            return Err(FourierMellinError::BadShape((width, width)));
        }
        if config.angle_bins < 16 || config.radius_bins < 4 {
            return bad(format!(
                "angle_bins {} must be >= 16 and radius_bins {} >= 4",
                config.angle_bins, config.radius_bins
            ));
        }
        let (lo, hi) = (config.min_radius_fraction, config.max_radius_fraction);
        if !(lo > 0.0 && lo < hi && hi <= 1.0) {
            return bad(format!(
                "radius fractions must satisfy 0 < min ({lo}) < max ({hi}) <= 1"
            ));
        }
        if !(0.0..=1.0).contains(&config.taper_fraction) {
            return bad(format!(
                "taper_fraction {} must be in [0, 1]",
                config.taper_fraction
            ));
        }
        if !(config.translation_band_fraction > 0.0 && config.translation_band_fraction <= 1.5) {
            return bad(format!(
                "translation_band_fraction {} must be in (0, 1.5]",
                config.translation_band_fraction
            ));
        }
        if !(config.refine_step_deg.is_finite() && (0.0..=10.0).contains(&config.refine_step_deg)) {
            return bad(format!(
                "refine_step_deg {} must be in [0, 10]",
                config.refine_step_deg
            ));
        }
        if !(config.rotation_peak_exclusion_deg >= 0.0 && config.rotation_peak_exclusion_deg < 45.0)
        {
            return bad(format!(
                "rotation_peak_exclusion_deg {} must be in [0, 45)",
                config.rotation_peak_exclusion_deg
            ));
        }
        let n = width.next_power_of_two();
        let mut planner = FftPlanner::<f32>::new();
        let window = circular_tukey(width, config.taper_fraction);
        Ok(FourierMellin {
            fft: planner.plan_fft_forward(n),
            ifft: planner.plan_fft_inverse(n),
            angle_fft: planner.plan_fft_forward(config.angle_bins),
            angle_ifft: planner.plan_fft_inverse(config.angle_bins),
            config,
            width,
            n,
            window,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FourierMellinConfig {
        &self.config
    }

    /// Registers image `b` against image `a`: returns `T_a_b` (see the module doc) with
    /// confidences. `resolution_m` is the pixel size of both images, metres.
    pub fn register(
        &self,
        a: &Array2<f32>,
        b: &Array2<f32>,
        resolution_m: f64,
    ) -> Result<FourierMellinResult, FourierMellinError> {
        self.check(a, b, resolution_m)?;
        let a = standard_layout(a);
        let b = standard_layout(b);

        // rotation modulo pi from the log-polar magnitude spectra
        let spectrum_a = self.windowed_spectrum(&a);
        let spectrum_b = self.windowed_spectrum(&b);
        let polar_a = self.log_polar_magnitude(&spectrum_a);
        let polar_b = self.log_polar_magnitude(&spectrum_b);
        let profile = self.angular_phase_correlation(&polar_a, &polar_b);
        let bins = self.config.angle_bins;
        let (peak_bin, peak_offset) = circular_peak(&profile);
        let exclusion =
            (self.config.rotation_peak_exclusion_deg / 180.0 * bins as f64).round() as usize;
        let rotation_confidence = peak_ratio_1d(&profile, peak_bin, exclusion);
        let yaw_mod_pi = (peak_bin as f64 + peak_offset) * std::f64::consts::PI / bins as f64;

        // the 180-degree ambiguity: translation phase correlation at both candidates
        let candidates = [
            wrap_angle(yaw_mod_pi),
            wrap_angle(yaw_mod_pi - std::f64::consts::PI),
        ];
        let mut trials: Vec<TranslationPeak> = candidates
            .par_iter()
            .map(|&yaw| self.translation_at(&spectrum_a, &b, yaw))
            .collect();
        let (best, other) = if trials[0].height >= trials[1].height {
            (0, 1)
        } else {
            (1, 0)
        };
        let flip_confidence = ratio(trials[best].height, trials[other].height);
        let (yaw, chosen) =
            self.refine_yaw(&spectrum_a, &b, candidates[best], trials.swap_remove(best));
        // J[i, j] = A[i + di, j + dj] with J = b rotated back: t = (-di, dj) * res
        let t = nalgebra::Vector2::new(-chosen.di * resolution_m, chosen.dj * resolution_m);
        Ok(FourierMellinResult {
            pose: Pose2::new(t, yaw),
            rotation_confidence,
            translation_confidence: chosen.ratio,
            flip_confidence,
            translation_peak: chosen.height,
        })
    }

    fn check(
        &self,
        a: &Array2<f32>,
        b: &Array2<f32>,
        resolution_m: f64,
    ) -> Result<(), FourierMellinError> {
        if a.dim() != b.dim() {
            return Err(FourierMellinError::ShapeMismatch {
                a: a.dim(),
                b: b.dim(),
            });
        }
        if a.dim() != (self.width, self.width) {
            return Err(FourierMellinError::BadShape(a.dim()));
        }
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(FourierMellinError::InvalidArgument(format!(
                "resolution {resolution_m} m must be finite and positive"
            )));
        }
        for (image, name) in [(a, "a"), (b, "b")] {
            if image.iter().any(|v| !v.is_finite()) {
                return Err(FourierMellinError::NonFinite { image: name });
            }
            let first = image[[0, 0]];
            if image.iter().all(|&v| v == first) {
                return Err(FourierMellinError::Featureless { image: name });
            }
        }
        Ok(())
    }

    /// FFT of the windowed, zero-padded image (row-major `n x n`, unnormalised).
    fn windowed_spectrum(&self, image: &[f32]) -> Vec<Complex32> {
        let (w, n) = (self.width, self.n);
        let mut buf = vec![Complex32::new(0.0, 0.0); n * n];
        for i in 0..w {
            for j in 0..w {
                buf[i * n + j].re = image[i * w + j] * self.window[i * w + j];
            }
        }
        self.fft2(&mut buf, &self.fft);
        buf
    }

    /// In-place 2D FFT of a row-major `n x n` buffer with the given 1D plan.
    fn fft2(&self, buf: &mut [Complex32], plan: &Arc<dyn Fft<f32>>) {
        let n = self.n;
        // rows in parallel, in blocks of 16 rows (one scratch allocation per block)
        let rows = |buf: &mut [Complex32]| {
            buf.par_chunks_mut(16 * n)
                .for_each(|block| plan.process(block));
        };
        rows(buf);
        transpose_square(buf, n);
        rows(buf);
        transpose_square(buf, n);
    }

    /// `log(1 + |F|)` resampled (bilinear) at log-spaced radii and angles over [0, pi):
    /// `radius_bins x angle_bins`, row-major, each row with its mean removed.
    ///
    /// The spectral angle `phi` is measured in the (x, y) sensor frame: frequency index
    /// `u` (rows) runs along -x and `v` (cols) along +y, so `(u, v) = rho (-cos phi, sin phi)`.
    fn log_polar_magnitude(&self, spectrum: &[Complex32]) -> Vec<f32> {
        let n = self.n;
        let nyquist = n as f64 / 2.0;
        let (r0, r1) = (
            self.config.min_radius_fraction * nyquist,
            self.config.max_radius_fraction * nyquist,
        );
        let (rb, ab) = (self.config.radius_bins, self.config.angle_bins);
        let magnitude: Vec<f32> = spectrum.iter().map(|c| c.norm().ln_1p()).collect();
        let at = |u: i64, v: i64| -> f32 {
            let (u, v) = (
                u.rem_euclid(n as i64) as usize,
                v.rem_euclid(n as i64) as usize,
            );
            magnitude[u * n + v]
        };
        let mut out = vec![0.0f32; rb * ab];
        for r in 0..rb {
            let rho = r0 * (r1 / r0).powf(r as f64 / (rb - 1) as f64);
            let row = &mut out[r * ab..(r + 1) * ab];
            for (m, value) in row.iter_mut().enumerate() {
                let phi = std::f64::consts::PI * m as f64 / ab as f64;
                let (u, v) = (-rho * phi.cos(), rho * phi.sin());
                let (u0, v0) = (u.floor(), v.floor());
                let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
                let (u0, v0) = (u0 as i64, v0 as i64);
                *value = (1.0 - fu) * ((1.0 - fv) * at(u0, v0) + fv * at(u0, v0 + 1))
                    + fu * ((1.0 - fv) * at(u0 + 1, v0) + fv * at(u0 + 1, v0 + 1));
            }
            let mean = row.iter().sum::<f32>() / ab as f32;
            row.iter_mut().for_each(|v| *v -= mean);
        }
        out
    }

    /// Phase correlation along the angle axis, summed over radii: a real profile over
    /// `angle_bins` whose peak at `d` means `polar_b[m] = polar_a[m + d]`, i.e. yaw
    /// `= d * pi / angle_bins` (modulo pi), since `|F_b(phi)| = |F_a(phi + yaw)|`.
    fn angular_phase_correlation(&self, polar_a: &[f32], polar_b: &[f32]) -> Vec<f64> {
        let ab = self.config.angle_bins;
        let to_complex =
            |v: &[f32]| -> Vec<Complex32> { v.iter().map(|&x| Complex32::new(x, 0.0)).collect() };
        let mut fa = to_complex(polar_a);
        let mut fb = to_complex(polar_b);
        self.angle_fft.process(&mut fa);
        self.angle_fft.process(&mut fb);
        let mut cross = vec![Complex32::new(0.0, 0.0); ab];
        for (row_a, row_b) in fa.chunks_exact(ab).zip(fb.chunks_exact(ab)) {
            for (k, c) in cross.iter_mut().enumerate() {
                *c += normalised_cross(row_a[k], row_b[k]);
            }
        }
        cross[0] = Complex32::new(0.0, 0.0);
        self.angle_ifft.process(&mut cross);
        cross.iter().map(|c| c.re as f64).collect()
    }

    /// Moves `yaw` to the vertex of the parabola through the translation peak heights at
    /// `yaw - step, yaw, yaw + step`, for `refine_rounds` rounds of halving steps; returns
    /// the refined yaw and its translation peak.
    fn refine_yaw(
        &self,
        spectrum_a: &[Complex32],
        b: &[f32],
        mut yaw: f64,
        mut peak: TranslationPeak,
    ) -> (f64, TranslationPeak) {
        let mut step = self.config.refine_step_deg.to_radians();
        if step == 0.0 {
            return (yaw, peak);
        }
        for _ in 0..self.config.refine_rounds {
            let (left, right) = rayon::join(
                || self.translation_at(spectrum_a, b, yaw - step),
                || self.translation_at(spectrum_a, b, yaw + step),
            );
            let offset = parabolic_offset(left.height, peak.height, right.height);
            let (candidate_yaw, candidate) = if offset.abs() < 1e-9 {
                (yaw, None)
            } else {
                let y = yaw + offset * step;
                (y, Some(self.translation_at(spectrum_a, b, y)))
            };
            // keep the best of the evaluated yaws
            let mut options = vec![(yaw - step, left), (yaw + step, right)];
            if let Some(c) = candidate {
                options.push((candidate_yaw, c));
            }
            for (y, p) in options {
                if p.height > peak.height {
                    yaw = y;
                    peak = p;
                }
            }
            step *= 0.5;
        }
        (wrap_angle(yaw), peak)
    }

    /// Rotates b back by `yaw` and phase-correlates it with a for the translation.
    fn translation_at(&self, spectrum_a: &[Complex32], b: &[f32], yaw: f64) -> TranslationPeak {
        let derotated = rotate_about_centre(b, self.width, yaw);
        let spectrum_j = self.windowed_spectrum(&derotated);
        let n = self.n;
        let band = self.config.translation_band_fraction * n as f64 / 2.0;
        let band2 = band * band;
        let freq = |k: usize| {
            if k > n / 2 {
                k as f64 - n as f64
            } else {
                k as f64
            }
        };
        let mut cross: Vec<Complex32> = spectrum_a
            .iter()
            .zip(&spectrum_j)
            .enumerate()
            .map(|(k, (&fa, &fj))| {
                let (u, v) = (freq(k / n), freq(k % n));
                if u * u + v * v <= band2 {
                    normalised_cross(fa, fj)
                } else {
                    Complex32::new(0.0, 0.0)
                }
            })
            .collect();
        self.fft2(&mut cross, &self.ifft);
        let scale = 1.0 / (n * n) as f32;
        let surface: Vec<f32> = cross.iter().map(|c| c.re * scale).collect();
        let (mut best, mut best_value) = (0, f32::NEG_INFINITY);
        for (k, &v) in surface.iter().enumerate() {
            if v > best_value {
                best = k;
                best_value = v;
            }
        }
        let (pi, pj) = (best / n, best % n);
        let get = |i: i64, j: i64| -> f64 {
            let (i, j) = (
                i.rem_euclid(n as i64) as usize,
                j.rem_euclid(n as i64) as usize,
            );
            surface[i * n + j] as f64
        };
        let (ip, jp) = (pi as i64, pj as i64);
        let di = parabolic_offset(get(ip - 1, jp), get(ip, jp), get(ip + 1, jp));
        let dj = parabolic_offset(get(ip, jp - 1), get(ip, jp), get(ip, jp + 1));
        let signed = |k: usize| {
            if k > n / 2 {
                k as f64 - n as f64
            } else {
                k as f64
            }
        };
        let ex = self.config.translation_peak_exclusion_px as i64;
        let mut second = f64::NEG_INFINITY;
        for i in 0..n as i64 {
            for j in 0..n as i64 {
                let circular = |d: i64| d.rem_euclid(n as i64).min((-d).rem_euclid(n as i64));
                if circular(i - ip) <= ex && circular(j - jp) <= ex {
                    continue;
                }
                second = second.max(surface[i as usize * n + j as usize] as f64);
            }
        }
        TranslationPeak {
            di: signed(pi) + di,
            dj: signed(pj) + dj,
            height: best_value as f64,
            ratio: ratio(best_value as f64, second),
        }
    }
}

/// The best translation phase-correlation peak of one rotation candidate.
struct TranslationPeak {
    /// Row shift (pixels) with sub-pixel refinement.
    di: f64,
    /// Column shift (pixels).
    dj: f64,
    /// Peak height.
    height: f64,
    /// Peak over the second peak.
    ratio: f64,
}

/// `x conj(y) / |x conj(y)|` (0 where the product vanishes).
fn normalised_cross(x: Complex32, y: Complex32) -> Complex32 {
    let c = x * y.conj();
    let m = c.norm();
    if m > 1e-20 {
        c / m
    } else {
        Complex32::new(0.0, 0.0)
    }
}

/// `peak / second`, clamped into [1, MAX_PEAK_RATIO] (second <= 0 gives the maximum).
fn ratio(peak: f64, second: f64) -> f64 {
    if peak.is_nan() || peak <= 0.0 {
        return 1.0;
    }
    if second <= peak / MAX_PEAK_RATIO {
        return MAX_PEAK_RATIO;
    }
    (peak / second).clamp(1.0, MAX_PEAK_RATIO)
}

/// Highest / second-highest value of a circular profile, the second searched outside
/// `+-exclusion` bins of `peak`.
fn peak_ratio_1d(profile: &[f64], peak: usize, exclusion: usize) -> f64 {
    let n = profile.len();
    let second = (0..n)
        .filter(|&k| {
            let d = (k + n - peak) % n;
            d.min(n - d) > exclusion
        })
        .map(|k| profile[k])
        .fold(f64::NEG_INFINITY, f64::max);
    ratio(profile[peak], second)
}

/// Index of the maximum of a circular profile and its parabolic sub-bin offset in [-0.5, 0.5].
fn circular_peak(profile: &[f64]) -> (usize, f64) {
    let n = profile.len();
    let mut best = 0;
    for (k, &v) in profile.iter().enumerate() {
        if v > profile[best] {
            best = k;
        }
    }
    let offset = parabolic_offset(
        profile[(best + n - 1) % n],
        profile[best],
        profile[(best + 1) % n],
    );
    (best, offset)
}

/// Vertex offset of the parabola through (-1, l), (0, c), (1, r), clamped to [-0.5, 0.5].
fn parabolic_offset(l: f64, c: f64, r: f64) -> f64 {
    let denominator = l - 2.0 * c + r;
    if denominator.abs() < 1e-12 || !denominator.is_finite() {
        return 0.0;
    }
    (0.5 * (l - r) / denominator).clamp(-0.5, 0.5)
}

/// `angle` wrapped into (-pi, pi].
fn wrap_angle(angle: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let a = (angle + pi).rem_euclid(2.0 * pi) - pi;
    if a <= -pi {
        a + 2.0 * pi
    } else {
        a
    }
}

/// The image as a contiguous row-major vector.
fn standard_layout(image: &Array2<f32>) -> Vec<f32> {
    image.iter().copied().collect()
}

/// Circular Tukey window over a `w x w` image centred on the sensor pixel `(w - 1) / 2`:
/// 1 inside `(1 - taper) R`, a raised-cosine fall to 0 at `R = w / 2`.
fn circular_tukey(w: usize, taper: f64) -> Vec<f32> {
    let c = (w as f64 - 1.0) / 2.0;
    let radius = w as f64 / 2.0;
    let flat = (1.0 - taper) * radius;
    let mut out = vec![0.0f32; w * w];
    for i in 0..w {
        for j in 0..w {
            let r = ((i as f64 - c).powi(2) + (j as f64 - c).powi(2)).sqrt();
            out[i * w + j] = if r <= flat {
                1.0
            } else if r >= radius {
                0.0
            } else {
                (0.5 * (1.0 + (std::f64::consts::PI * (r - flat) / (radius - flat)).cos())) as f32
            };
        }
    }
    out
}

/// `J(q) = I(R(yaw)^T q)` about the sensor pixel (bilinear, 0 outside): the image of a frame
/// rotated by `-yaw`. For `I_b(p) = I_a(R p + t)`, `J(q) = I_a(q + t)`.
pub(crate) fn rotate_about_centre(image: &[f32], w: usize, yaw: f64) -> Vec<f32> {
    let c = (w as f64 - 1.0) / 2.0;
    let (s, co) = yaw.sin_cos();
    let mut out = vec![0.0f32; w * w];
    for i in 0..w {
        let x = c - i as f64;
        for j in 0..w {
            let y = j as f64 - c;
            // p = R^T q
            let (px, py) = (co * x + s * y, -s * x + co * y);
            let (si, sj) = (c - px, c + py);
            out[i * w + j] = bilinear(image, w, si, sj);
        }
    }
    out
}

/// Bilinear sample of a `w x w` image at fractional (row, col); 0 outside.
fn bilinear(image: &[f32], w: usize, row: f64, col: f64) -> f32 {
    let (r0, c0) = (row.floor(), col.floor());
    if r0 < 0.0 || c0 < 0.0 || r0 + 1.0 > (w - 1) as f64 || c0 + 1.0 > (w - 1) as f64 {
        // edge: nearest valid taps only
        let inside =
            |r: f64, c: f64| r >= 0.0 && c >= 0.0 && r <= (w - 1) as f64 && c <= (w - 1) as f64;
        if !inside(row.round(), col.round()) {
            return 0.0;
        }
        return image[row.round() as usize * w + col.round() as usize];
    }
    let (fr, fc) = ((row - r0) as f32, (col - c0) as f32);
    let (r0, c0) = (r0 as usize, c0 as usize);
    let p = |r: usize, c: usize| image[r * w + c];
    (1.0 - fr) * ((1.0 - fc) * p(r0, c0) + fc * p(r0, c0 + 1))
        + fr * ((1.0 - fc) * p(r0 + 1, c0) + fc * p(r0 + 1, c0 + 1))
}

/// In-place transpose of a row-major `n x n` buffer.
fn transpose_square(buf: &mut [Complex32], n: usize) {
    for i in 0..n {
        for j in i + 1..n {
            buf.swap(i * n + j, j * n + i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use rand::{Rng, SeedableRng};

    /// A scene of Gaussian blobs and line segments in frame a (metres).
    struct Scene {
        blobs: Vec<(Vector2<f64>, f64, f64)>,
    }

    impl Scene {
        fn random(seed: u64) -> Self {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let mut blobs = Vec::new();
            for _ in 0..60 {
                let p = Vector2::new(rng.gen_range(-40.0..40.0), rng.gen_range(-40.0..40.0));
                blobs.push((p, rng.gen_range(0.5..1.5), rng.gen_range(0.3..1.0)));
            }
            // a few walls: rows of small blobs
            for _ in 0..6 {
                let start = Vector2::new(rng.gen_range(-40.0..40.0), rng.gen_range(-40.0..40.0));
                let dir =
                    Vector2::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)).normalize();
                for k in 0..40 {
                    blobs.push((start + dir * (0.6 * k as f64), 0.4, 0.8));
                }
            }
            Scene { blobs }
        }

        /// The image seen from frame b at `T_a_b` (w x w, res m/px).
        fn render(&self, t_a_b: &Pose2, w: usize, res: f64) -> Array2<f32> {
            let c = (w as f64 - 1.0) / 2.0;
            Array2::from_shape_fn((w, w), |(i, j)| {
                let p_b = Vector2::new((c - i as f64) * res, (j as f64 - c) * res);
                let p_a = t_a_b * nalgebra::Point2::from(p_b);
                let mut v = 0.0;
                for (q, sigma, amp) in &self.blobs {
                    let d2 = (p_a.coords - q).norm_squared();
                    if d2 < 16.0 * sigma * sigma {
                        v += amp * (-0.5 * d2 / (sigma * sigma)).exp();
                    }
                }
                v as f32
            })
        }
    }

    fn check(yaw_deg: f64, t: (f64, f64)) {
        let (w, res) = (201, 0.5);
        let scene = Scene::random(3);
        let truth = Pose2::new(Vector2::new(t.0, t.1), yaw_deg.to_radians());
        let a = scene.render(&Pose2::identity(), w, res);
        let b = scene.render(&truth, w, res);
        let r = register(&a, &b, res).unwrap();
        let dyaw = wrap_angle(r.pose.rotation.angle() - truth.rotation.angle()).to_degrees();
        let dt = (r.pose.translation.vector - truth.translation.vector).norm();
        assert!(
            dyaw.abs() < 0.15 && dt < 0.2 * res,
            "yaw {yaw_deg}: got {:?}, yaw error {dyaw} deg, translation error {dt} m, {r:?}",
            r.pose
        );
        assert!(r.rotation_confidence > 1.2, "{r:?}");
        assert!(r.flip_confidence > 1.5, "{r:?}");
    }

    #[test]
    fn recovers_any_rotation() {
        check(0.0, (0.0, 0.0));
        check(30.0, (3.0, -2.0));
        check(90.0, (-4.0, 1.5));
        check(180.0, (2.0, 2.0));
        check(-135.0, (0.0, -3.0));
    }

    /// The scan with its power rows rolled by `shift` rows: every return moves by
    /// `shift` azimuth steps (positive = towards +y), an exact rotation of the sensor frame
    /// for uniformly spaced azimuths. Returns the scan and the rotation angle (radians).
    fn rolled(scan: &radar_io::PolarScan, shift: usize) -> (radar_io::PolarScan, f64) {
        let (rows, bins) = (scan.rows(), scan.bins);
        let mut out = scan.clone();
        for i in 0..rows {
            let src = (i + rows - shift % rows) % rows;
            out.power[i * bins..(i + 1) * bins].copy_from_slice(scan.row(src));
        }
        let step = std::f64::consts::TAU / rows as f64;
        (out, shift as f64 * step)
    }

    #[test]
    fn real_pairs_at_any_rotation() {
        let Some(tiny) = radar_io::test_data::oxford_tiny() else {
            return;
        };
        let pairs = std::fs::read_to_string(tiny.join("gt/pairs.csv")).unwrap();
        let config = radar_io::CartesianConfig::default();
        let res = config.resolution_m;
        let registrar =
            FourierMellin::new(FourierMellinConfig::default(), config.width_px).unwrap();
        let mut worst: (f64, f64) = (0.0, 0.0);
        eprintln!("pair  rolled_deg  dx_m  dy_m  dyaw_deg  rot_conf  flip_conf");
        for (k, line) in pairs.lines().skip(1).take(4).enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            let b_scan = radar_io::PolarScan::read_png(tiny.join("radar").join(f[0])).unwrap();
            let a_scan = radar_io::PolarScan::read_png(tiny.join("radar").join(f[1])).unwrap();
            let gt: Vec<f64> = f[2..5].iter().map(|v| v.parse().unwrap()).collect();
            let gt = Pose2::new(Vector2::new(gt[0], gt[1]), gt[2]);
            let grid = radar_io::CartesianGrid::for_scan(config, &a_scan).unwrap();
            let a = grid.convert(&a_scan);
            for shift in [0usize, 33, 100, 200] {
                let (b_rot, alpha) = rolled(&b_scan, shift);
                let b = grid.convert(&b_rot);
                // p_b' = R(alpha) p_b, so T_a_b' = T_a_b * R(-alpha)
                let truth = gt * Pose2::rotation(-alpha);
                let r = registrar.register(&a, &b, res).unwrap();
                let e = truth.inverse() * r.pose;
                let (dt, dyaw) = (e.translation.vector.norm(), e.rotation.angle().to_degrees());
                eprintln!(
                    "{k} {:7.2} {:7.3} {:7.3} {:7.3} {:8.2} {:6.2}",
                    alpha.to_degrees(),
                    e.translation.x,
                    e.translation.y,
                    dyaw,
                    r.rotation_confidence,
                    r.flip_confidence
                );
                worst = (worst.0.max(dt), worst.1.max(dyaw.abs()));
            }
        }
        eprintln!("worst: {:.3} m, {:.3} deg", worst.0, worst.1);
        // measured: worst 0.15 m, 0.28 deg (the gt is good to ~0.1 m)
        assert!(worst.0 < 0.25 && worst.1 < 0.45, "{worst:?}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = Array2::<f32>::zeros((32, 32));
        let mut b = Array2::<f32>::zeros((32, 32));
        b[[3, 4]] = 1.0;
        assert!(matches!(
            register(&a, &b, 0.5),
            Err(FourierMellinError::Featureless { image: "a" })
        ));
        assert!(matches!(
            register(&b, &Array2::zeros((30, 30)), 0.5),
            Err(FourierMellinError::ShapeMismatch { .. })
        ));
        let mut nan = b.clone();
        nan[[0, 0]] = f32::NAN;
        assert!(matches!(
            register(&b, &nan, 0.5),
            Err(FourierMellinError::NonFinite { image: "b" })
        ));
        assert!(register(&b, &b, 0.0).is_err());
        assert!(register(&Array2::zeros((4, 4)), &Array2::zeros((4, 4)), 0.5).is_err());
        // noise against noise: finite numbers, low confidence
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let n1 = Array2::from_shape_fn((64, 64), |_| rng.gen::<f32>());
        let n2 = Array2::from_shape_fn((64, 64), |_| rng.gen::<f32>());
        let r = register(&n1, &n2, 0.5).unwrap();
        assert!(r.pose.translation.vector.iter().all(|v| v.is_finite()));
        assert!(r.translation_peak < 0.2, "{r:?}");
    }
}
