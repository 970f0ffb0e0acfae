//! The dense correlative matcher of Masking by Moving: for every candidate yaw, rotate the
//! later image about the sensor and FFT cross-correlate it with the earlier one, then take
//! the softmax over the whole volume for the pose (soft-argmax) and its covariance.
//!
//! Pose convention: the result is `T_{k-1,k}`, the pose of the later scan in the earlier
//! scan's frame (x forward, y right, yaw positive = right turn): a static point `p` of the
//! later scan lies at `R(yaw) p + (x, y)` in the earlier one.

use std::sync::Mutex;

use nalgebra::{Matrix3, Vector2};
use ndarray::Array2;
use radar_io::Pose2;
use rayon::prelude::*;
use realfft::num_complex::Complex32;
use serde::{Deserialize, Serialize};

use crate::error::{require_non_negative, OdomError};
use crate::fft2::{Fft2, Fft2Work};
use crate::mode::{select_mode, ModeChoice, ModeSelectionConfig};
use crate::shear::{ShearScratch, SmoothRotation};
use crate::volume::{CorrelationVolume, VolumeWindow};

/// How much of the correlation volume a match computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MatchMode {
    /// Every candidate yaw over `[-theta_max, theta_max]` and every cell of the softmax:
    /// the reference.
    Exact,
    /// Candidate yaws in a window about the prior, widened until the planes at its edges
    /// carry negligible softmax weight, and only cells of non-negligible weight summed.
    /// Same estimate as `Exact` to within rounding whenever the softmax is unimodal in yaw.
    #[default]
    Fast,
}

/// Settings of the fast mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FastModeConfig {
    /// Candidate yaws evaluated first on each side of the prior (default 2, i.e. 5 planes).
    pub theta_half_window: usize,
    /// Planes and cells whose weight is below `exp(-tail)` times the peak's at the smaller
    /// of the two temperatures are neglected (default 10: 4.5e-5; the window grows until
    /// its edge planes are below this). On a 100 s simulated drive 10 instead of 30 cut the
    /// planes per match from 11.3 to 7.9 with every pose unchanged to 1e-4 and the mean
    /// Mahalanobis d^2 from 1.85 to 1.87; at 5 the covariance's yaw spread is truncated.
    pub tail: f64,
}

impl Default for FastModeConfig {
    fn default() -> Self {
        Self {
            theta_half_window: 2,
            tail: 10.0,
        }
    }
}

/// Settings of the dense matcher.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatcherConfig {
    /// Cartesian pixel size, metres (default 0.4).
    pub resolution_m: f64,
    /// Half side of the Cartesian image and of the translation search, metres (default 50:
    /// 251 x 251 px at 0.4 m/px, FFT size 256).
    pub half_extent_m: f64,
    /// Largest candidate yaw magnitude, radians (default pi/12 = 15 deg).
    pub theta_max_rad: f64,
    /// Candidate yaw spacing, radians (default pi/360 = 0.5 deg: 61 candidates).
    pub theta_step_rad: f64,
    /// Softmax temperature for the pose (dimensionless, multiplies the normalised
    /// correlation; default 400).
    pub beta: f64,
    /// Softmax temperature for the covariance (default 200: `radar-slam calibrate` found
    /// 198 on the Oxford tiny pairs and 202 on a simulated drive, from mean d^2 of 15 and 18
    /// at 400).
    pub beta_cov: f64,
    /// Exact or fast evaluation (default fast).
    pub mode: MatchMode,
    /// Fast-mode settings.
    pub fast: FastModeConfig,
    /// Gaussian smoothing of both images, standard deviation in metres (default 0.4; raised
    /// to 0.85 px when smaller). Every candidate rotation resamples the later image with
    /// this Gaussian (three shears with Gaussian kernels), so every candidate, the unrotated
    /// one included, is smoothed alike: bilinear interpolation blurs unevenly and pushed the
    /// yaw away from zero by up to 0.04 deg per scan. The smoothing also widens sharp
    /// correlation peaks so that the soft-argmax interpolates between cells instead of
    /// locking onto one.
    pub smoothing_m: f64,
    /// Masked normalised cross-correlation (default true): each translation's correlation
    /// is divided by the two images' energies inside the overlap of their supports at that
    /// shift (`sqrt(E1(s) E2(s))`, relative to zero shift), not by their whole energies.
    /// Both images are cut to the same sensor-fixed disk, so a shift moves returns of each
    /// out of the other's disk and the plain correlation falls off away from zero shift: a
    /// pull towards standing still. On two 30 s straight simulated drives without traffic
    /// the plain correlation read the motion 4.5 / 3.0 mm short per scan with the 50 m disk
    /// (15.6 / 11.1 mm with 30 m, 1.5 / 0.8 mm with 80 m); normalised 2.0 / 0.7 mm. Drift on
    /// 23 of 24 simulated drive and traffic levels better or equal. Costs two FFTs per image
    /// and two inverse FFTs per match, about 7 % of the odometry's time (README "Traffic
    /// robustness").
    pub overlap_normalisation: bool,
    /// Sub-cell refinement (default true): on each axis where the softmax at `beta` is
    /// narrower than one cell (so the soft-argmax is locked to a cell centre), the pose is
    /// the vertex of the parabola through the peak cell and its neighbours instead.
    pub subcell_refinement: bool,
    /// Standard deviation added in quadrature to x and y, metres (default 0.01): keeps the
    /// information matrix finite when the softmax collapses onto one cell.
    pub min_std_xy_m: f64,
    /// Standard deviation added in quadrature to yaw, radians (default 1e-4).
    pub min_std_yaw_rad: f64,
    /// Mode selection (TOML section `[matcher.mode_selection]`, default off): the pose and
    /// covariance about one mode of a multi-modal volume, chosen with the motion prior
    /// (see [`crate::mode`]).
    pub mode_selection: ModeSelectionConfig,
}

impl Default for MatcherConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.4,
            half_extent_m: 50.0,
            theta_max_rad: std::f64::consts::PI / 12.0,
            theta_step_rad: std::f64::consts::PI / 360.0,
            beta: 400.0,
            beta_cov: 200.0,
            mode: MatchMode::Fast,
            fast: FastModeConfig::default(),
            smoothing_m: 0.4,
            overlap_normalisation: true,
            subcell_refinement: true,
            min_std_xy_m: 0.01,
            min_std_yaw_rad: 1e-4,
            mode_selection: ModeSelectionConfig::default(),
        }
    }
}

impl MatcherConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        let pos = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(OdomError::Config(format!("{name} = {v} must be positive")))
            }
        };
        pos(self.resolution_m, "resolution_m")?;
        pos(self.half_extent_m, "half_extent_m")?;
        pos(self.theta_step_rad, "theta_step_rad")?;
        pos(self.beta, "beta")?;
        pos(self.beta_cov, "beta_cov")?;
        pos(self.fast.tail, "fast.tail")?;
        self.mode_selection.validate()?;
        if !(self.theta_max_rad.is_finite() && self.theta_max_rad >= 0.0) {
            return Err(OdomError::Config(format!(
                "theta_max_rad = {} must be >= 0",
                self.theta_max_rad
            )));
        }
        if self.theta_max_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(OdomError::Config(format!(
                "theta_max_rad = {} must be below pi/2 (use Fourier-Mellin for any rotation)",
                self.theta_max_rad
            )));
        }
        let half_px = self.half_extent_m / self.resolution_m;
        if !(2.0..=4096.0).contains(&half_px) {
            return Err(OdomError::Config(format!(
                "half_extent_m / resolution_m = {half_px:.1} px must be within 2..4096"
            )));
        }
        if self.theta_max_rad / self.theta_step_rad > 10_000.0 {
            return Err(OdomError::Config(
                "theta_max_rad / theta_step_rad exceeds 10000 candidates".into(),
            ));
        }
        require_non_negative(&[
            (self.min_std_xy_m, "min_std_xy_m"),
            (self.min_std_yaw_rad, "min_std_yaw_rad"),
            (self.smoothing_m, "smoothing_m"),
        ])?;
        Ok(())
    }

    /// Cartesian image side in pixels: `2 * round(half_extent / resolution) + 1`, the radar
    /// at the centre pixel.
    pub fn width_px(&self) -> usize {
        2 * (self.half_extent_m / self.resolution_m).round() as usize + 1
    }

    /// Candidate yaws, radians: `i * step` for `i` in `-m..=m`, `m = round(theta_max / step)`.
    pub fn thetas(&self) -> Vec<f64> {
        let m = (self.theta_max_rad / self.theta_step_rad).round() as i64;
        (-m..=m).map(|i| i as f64 * self.theta_step_rad).collect()
    }
}

/// The outcome of one match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchResult {
    /// `T_{k-1,k}` (soft-argmax at `beta`), metres and radians.
    pub pose: Pose2,
    /// Covariance of `(x, y, yaw)`: softmax spread at `beta_cov` about `pose`, plus the
    /// configured floors.
    pub covariance: Matrix3<f64>,
    /// Largest normalised correlation in the volume (0 for empty images).
    pub peak_correlation: f64,
    /// Candidate yaws computed (all of them in exact mode).
    pub planes_evaluated: usize,
}

/// Which spectrum [`DenseMatcher::load_into`] fills.
#[derive(Clone, Copy)]
enum Target {
    Reference,
    Next,
}

/// The spectrum and energy of a disk-masked image.
#[derive(Clone)]
struct Reference {
    spectrum: Vec<Complex32>,
    energy: f64,
    loaded: bool,
    /// Spectrum of the squared smoothed image (overlap normalisation), or empty.
    squared: Vec<Complex32>,
}

/// Per-thread buffers.
struct Workspace {
    fft: Fft2Work,
    shear: ShearScratch,
    image: Vec<f32>,
    spectrum: Vec<Complex32>,
}

/// A copy of one image's spectrum as the matcher's reference (see
/// [`DenseMatcher::reference_spectrum`]): lets a caller match one scan against several
/// earlier images without recomputing their spectra.
#[derive(Clone)]
pub struct ReferenceSpectrum(Reference);

/// What a match changes in a [`DenseMatcher`]: its reference spectra and last volume.
/// [`DenseMatcher::save_state`] before trial matches (e.g. a wide search) and
/// [`DenseMatcher::restore_state`] after make them leave no trace.
#[derive(Clone)]
pub struct MatcherState {
    reference: Reference,
    next_reference: Reference,
    volume: CorrelationVolume,
    selected: Vec<bool>,
}

/// FFT correlative matcher for one grid geometry; plans and buffers are made once and
/// reused (no allocation per match).
pub struct DenseMatcher {
    config: MatcherConfig,
    fft: Fft2,
    reference: Reference,
    next_reference: Reference,
    padded: Vec<f32>,
    volume: CorrelationVolume,
    workspaces: Vec<Mutex<Workspace>>,
    selected: Vec<bool>,
    thetas: Vec<f64>,
    /// Smoothing and rotation of the later image per candidate yaw (and of the reference,
    /// unrotated).
    rotation: SmoothRotation,
    /// Overlap normalisation buffers, when it is on.
    overlap: Option<OverlapNormalisation>,
}

/// The overlap normalisation of [`MatcherConfig::overlap_normalisation`]: the spectrum of
/// the smoothed support disk, and per match the factor of every correlation cell.
struct OverlapNormalisation {
    disk: Vec<Complex32>,
    product: Vec<Complex32>,
    e1: Vec<f32>,
    e2: Vec<f32>,
    /// `sqrt(E1(0) E2(0) / (E1(s) E2(s)))` per cell of the current match; empty when the
    /// reference has no squared spectrum.
    factor: Vec<f32>,
}

/// The overlap energy below which a shift's normalisation stops growing, as a share of the
/// zero-shift overlap (so a shift with little overlap is amplified at most twice).
const MIN_OVERLAP_SHARE: f64 = 0.25;

impl DenseMatcher {
    /// Plans FFTs and allocates buffers for `config`'s grid.
    pub fn new(config: MatcherConfig) -> Result<Self, OdomError> {
        config.validate()?;
        let w = config.width_px();
        let n = w.next_power_of_two().max(4);
        let fft = Fft2::new(n);
        let thetas = config.thetas();
        let k = thetas.len();
        let make_ref = || Reference {
            spectrum: vec![Complex32::new(0.0, 0.0); fft.spectrum_len()],
            energy: 0.0,
            loaded: false,
            squared: Vec::new(),
        };
        let rotation = SmoothRotation::new(w, config.smoothing_m / config.resolution_m);
        let workspaces = (0..rayon::current_num_threads() + 1)
            .map(|_| {
                Mutex::new(Workspace {
                    fft: fft.workspace(),
                    shear: rotation.scratch(),
                    image: vec![0.0; n * n],
                    spectrum: vec![Complex32::new(0.0, 0.0); fft.spectrum_len()],
                })
            })
            .collect();
        let overlap = if config.overlap_normalisation {
            // the support as the images see it: the disk, smoothed alike
            let ones = vec![1f32; w * w];
            let mut padded = vec![0f32; n * n];
            rotation.rotate_into(&ones, 0.0, &mut rotation.scratch(), &mut padded, n);
            let mut disk = vec![Complex32::new(0.0, 0.0); fft.spectrum_len()];
            fft.forward(&padded, &mut fft.workspace(), &mut disk)?;
            Some(OverlapNormalisation {
                product: disk.clone(),
                disk,
                e1: vec![0.0; n * n],
                e2: vec![0.0; n * n],
                factor: Vec::new(),
            })
        } else {
            None
        };
        Ok(Self {
            config,
            overlap,
            rotation,
            reference: make_ref(),
            next_reference: make_ref(),
            padded: vec![0.0; n * n],
            volume: CorrelationVolume::new(n, config.resolution_m, thetas.clone()),
            thetas,
            workspaces,
            selected: vec![false; k],
            fft,
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &MatcherConfig {
        &self.config
    }

    /// Side of the square Cartesian images this matcher takes, pixels.
    pub fn width_px(&self) -> usize {
        self.rotation.width()
    }

    /// The correlation volume of the last match (for calibration and inspection).
    pub fn volume(&self) -> &CorrelationVolume {
        &self.volume
    }

    /// Replaces the temperatures (e.g. after calibration); the grid is unchanged.
    pub fn set_temperatures(&mut self, beta: f64, beta_cov: f64) -> Result<(), OdomError> {
        let mut c = self.config;
        c.beta = beta;
        c.beta_cov = beta_cov;
        c.validate()?;
        self.config = c;
        Ok(())
    }

    fn check_image(&self, image: &Array2<f32>, what: &str) -> Result<(), OdomError> {
        let w = self.width_px();
        if image.dim() != (w, w) {
            return Err(OdomError::InvalidInput(format!(
                "{what} image is {:?}, the matcher expects {w} x {w} px",
                image.dim()
            )));
        }
        if image.iter().any(|v| !v.is_finite()) {
            return Err(OdomError::InvalidInput(format!(
                "{what} image holds NaN or infinite values"
            )));
        }
        Ok(())
    }

    /// The overlap normalisation's factors of the match between the reference and the
    /// already loaded `next_reference` (empty when either lacks its squared spectrum):
    /// `E1(s)` is the reference's energy inside the later image's support shifted by `s`,
    /// `E2(s)` the later image's energy inside the reference's support, both correlations
    /// in the convention of the planes.
    fn overlap_factors(&mut self) -> Result<(), OdomError> {
        let Some(o) = self.overlap.as_mut() else {
            return Ok(());
        };
        o.factor.clear();
        let (r2, l2) = (&self.reference.squared, &self.next_reference.squared);
        if r2.len() != o.disk.len() || l2.len() != o.disk.len() {
            return Ok(());
        }
        let mut guard = self.workspaces[0]
            .lock()
            .map_err(|_| OdomError::InvalidInput("matcher workspace poisoned".into()))?;
        let ws = &mut *guard;
        for (p, (r, d)) in o.product.iter_mut().zip(r2.iter().zip(&o.disk)) {
            *p = r * d.conj();
        }
        self.fft.inverse(&mut o.product, &mut ws.fft, &mut o.e1)?;
        for (p, (d, l)) in o.product.iter_mut().zip(o.disk.iter().zip(l2)) {
            *p = d * l.conj();
        }
        self.fft.inverse(&mut o.product, &mut ws.fft, &mut o.e2)?;
        let zero = (o.e1[0] as f64 * o.e2[0] as f64).max(1e-30);
        o.factor.extend(o.e1.iter().zip(&o.e2).map(|(a, b)| {
            (zero / (*a as f64 * *b as f64).max(MIN_OVERLAP_SHARE * zero)).sqrt() as f32
        }));
        Ok(())
    }

    /// Smooths `image` (unrotated, like every candidate) into `target`'s spectrum.
    fn load_into(&mut self, image: &Array2<f32>, target: Target) -> Result<(), OdomError> {
        let flat = image
            .as_slice()
            .ok_or_else(|| OdomError::InvalidInput("image is not in standard layout".into()))?;
        let mut guard = self.workspaces[0]
            .lock()
            .map_err(|_| OdomError::InvalidInput("matcher workspace poisoned".into()))?;
        let ws = &mut *guard;
        let target = match target {
            Target::Reference => &mut self.reference,
            Target::Next => &mut self.next_reference,
        };
        let n = self.fft.n();
        target.energy = self
            .rotation
            .rotate_into(flat, 0.0, &mut ws.shear, &mut self.padded, n);
        self.fft
            .forward(&self.padded, &mut ws.fft, &mut target.spectrum)?;
        target.loaded = true;
        target.squared.clear();
        if self.overlap.is_some() {
            // the squared image's spectrum: its energy inside another support, per shift
            for v in self.padded.iter_mut() {
                *v *= *v;
            }
            // reuses the buffer: one per reference, not one per scan
            target
                .squared
                .resize(self.fft.spectrum_len(), Complex32::new(0.0, 0.0));
            self.fft
                .forward(&self.padded, &mut ws.fft, &mut target.squared)?;
        }
        Ok(())
    }

    /// Makes `image` the earlier (fixed) image of the next [`Self::match_next`].
    pub fn set_reference(&mut self, image: &Array2<f32>) -> Result<(), OdomError> {
        self.check_image(image, "reference")?;
        self.next_reference.loaded = false;
        self.load_into(image, Target::Reference)
    }

    /// Matches two images: `earlier` (scan k-1) and `later` (scan k), both `w x w` Cartesian
    /// images in the SDK layout (row 0 forward), pixel values >= 0. `prior` centres the fast
    /// mode's yaw window (e.g. a constant-velocity prediction); it does not bias the result.
    pub fn match_images(
        &mut self,
        earlier: &Array2<f32>,
        later: &Array2<f32>,
        prior: Option<&Pose2>,
    ) -> Result<MatchResult, OdomError> {
        self.set_reference(earlier)?;
        self.match_next(later, prior)
    }

    /// Matches `later` against the current reference, then makes `later` the reference for
    /// the next call (its spectrum is computed once and reused: the streaming path).
    pub fn match_next(
        &mut self,
        later: &Array2<f32>,
        prior: Option<&Pose2>,
    ) -> Result<MatchResult, OdomError> {
        let m = self.match_to_reference(later, prior)?;
        self.promote_later();
        Ok(m)
    }

    /// A copy of the reference spectra and the last volume (see [`MatcherState`]).
    pub fn save_state(&self) -> MatcherState {
        MatcherState {
            reference: self.reference.clone(),
            next_reference: self.next_reference.clone(),
            volume: self.volume.clone(),
            selected: self.selected.clone(),
        }
    }

    /// Puts back what [`Self::save_state`] copied: the next match and [`Self::volume`] are as
    /// if no match had run since.
    pub fn restore_state(&mut self, state: MatcherState) {
        self.reference = state.reference;
        self.next_reference = state.next_reference;
        self.volume = state.volume;
        self.selected = state.selected;
    }

    /// A copy of the current reference's spectrum (`None` before any reference is set).
    pub fn reference_spectrum(&self) -> Option<ReferenceSpectrum> {
        self.reference
            .loaded
            .then(|| ReferenceSpectrum(self.reference.clone()))
    }

    /// A copy of the spectrum of the `later` image of the last match, as a reference
    /// (`None` when there is none, e.g. after [`Self::promote_later`]).
    pub fn later_spectrum(&self) -> Option<ReferenceSpectrum> {
        self.next_reference
            .loaded
            .then(|| ReferenceSpectrum(self.next_reference.clone()))
    }

    /// Makes `spectrum` the reference of the next [`Self::match_to_reference`] (a copy: no
    /// FFT). Errors when it was made by a matcher of another grid.
    pub fn use_reference(&mut self, spectrum: &ReferenceSpectrum) -> Result<(), OdomError> {
        if spectrum.0.spectrum.len() != self.reference.spectrum.len() {
            return Err(OdomError::InvalidInput(format!(
                "reference spectrum of {} bins, the matcher's grid has {}",
                spectrum.0.spectrum.len(),
                self.reference.spectrum.len()
            )));
        }
        self.reference
            .spectrum
            .copy_from_slice(&spectrum.0.spectrum);
        self.reference.energy = spectrum.0.energy;
        self.reference.loaded = spectrum.0.loaded;
        self.reference.squared.clone_from(&spectrum.0.squared);
        Ok(())
    }

    /// Makes the `later` image of the last [`Self::match_to_reference`] the reference (its
    /// spectrum is already computed); does nothing when there is none.
    pub fn promote_later(&mut self) {
        if self.next_reference.loaded {
            std::mem::swap(&mut self.reference, &mut self.next_reference);
            self.next_reference.loaded = false;
        }
    }

    /// Matches `later` against the current reference, which stays the reference (e.g. a
    /// keyframe); [`Self::promote_later`] makes `later` the reference instead.
    pub fn match_to_reference(
        &mut self,
        later: &Array2<f32>,
        prior: Option<&Pose2>,
    ) -> Result<MatchResult, OdomError> {
        self.check_image(later, "later")?;
        if !self.reference.loaded {
            return Err(OdomError::InvalidInput(
                "no reference image: call set_reference first".into(),
            ));
        }
        self.match_later(later, prior)
    }

    fn match_later(
        &mut self,
        later: &Array2<f32>,
        prior: Option<&Pose2>,
    ) -> Result<MatchResult, OdomError> {
        let flat = later
            .as_slice()
            .ok_or_else(|| OdomError::InvalidInput("image is not in standard layout".into()))?;
        let k = self.volume.thetas().len();
        let normalised = self.overlap.is_some();
        if normalised {
            // the later image's spectra first: its squared one gives the overlaps
            self.load_into(later, Target::Next)?;
            self.overlap_factors()?;
        }
        self.volume.begin();
        self.selected.fill(false);
        let beta_min = self.config.beta.min(self.config.beta_cov);
        let tail = self.config.fast.tail;
        match self.config.mode {
            MatchMode::Exact => {
                self.selected.fill(true);
                self.compute_planes(flat)?;
            }
            MatchMode::Fast => {
                let prior_yaw = prior.map(|p| p.rotation.angle()).unwrap_or(0.0);
                let m = (k / 2) as i64;
                let centre = ((prior_yaw / self.config.theta_step_rad).round() as i64 + m)
                    .clamp(0, k as i64 - 1) as usize;
                let hw = self.config.fast.theta_half_window.max(1);
                let (mut lo, mut hi) = (centre.saturating_sub(hw), (centre + hw).min(k - 1));
                for i in lo..=hi {
                    self.selected[i] = true;
                }
                self.compute_planes(flat)?;
                loop {
                    let gmax = self.volume.max().map(|(g, _)| g as f64).unwrap_or(0.0);
                    let heavy = |i: usize, v: &CorrelationVolume| {
                        beta_min * (gmax - v.plane_max(i) as f64) < tail
                    };
                    let grow_lo = lo > 0 && heavy(lo, &self.volume);
                    let grow_hi = hi + 1 < k && heavy(hi, &self.volume);
                    if !grow_lo && !grow_hi {
                        break;
                    }
                    self.selected.fill(false);
                    if grow_lo {
                        let nlo = lo.saturating_sub(hw);
                        self.selected[nlo..lo].fill(true);
                        lo = nlo;
                    }
                    if grow_hi {
                        let nhi = (hi + hw).min(k - 1);
                        self.selected[hi + 1..=nhi].fill(true);
                        hi = nhi;
                    }
                    self.compute_planes(flat)?;
                }
            }
        }
        let gate = match self.config.mode {
            MatchMode::Exact => None,
            MatchMode::Fast => Some(tail),
        };
        let choice = if self.config.mode_selection.enabled {
            select_mode(
                &self.volume,
                &self.config.mode_selection,
                self.config.beta,
                prior,
            )
        } else {
            None
        };
        let m = self.estimate(gate, choice.as_ref().map(|c| &c.window), choice.as_ref())?;

        // the later image's unrotated spectrum, for [`Self::promote_later`]
        if !normalised {
            self.load_into(later, Target::Next)?;
        }
        Ok(m)
    }

    /// The pose and covariance of the last match about the strongest peak of the volume
    /// inside `window` (e.g. what the vehicle can have reached since the prediction) that
    /// no cell within `radius_m` (and the window's yaw half-width) of it exceeds: the
    /// soft-argmax at `beta` and the spread at `beta_cov` over those cells, sub-cell
    /// refined only when the peak is the volume's maximum. `peak_correlation` stays the
    /// whole volume's. `None` when the window holds no peak of its own (only the flank of
    /// one outside it).
    pub fn estimate_within(&self, window: &VolumeWindow, radius_m: f64) -> Option<MatchResult> {
        let gate = match self.config.mode {
            MatchMode::Exact => None,
            MatchMode::Fast => Some(self.config.fast.tail),
        };
        let about = VolumeWindow {
            centre: self.volume.peak_within(window, radius_m)?,
            radius_m,
            radius_rad: window.radius_rad,
        };
        self.estimate(gate, Some(&about), None).ok()
    }

    /// The match's estimate from the volume: the softmax moments within `window` (all of
    /// the volume without one), the other modes' share of `choice` added to the covariance.
    fn estimate(
        &self,
        gate: Option<f64>,
        window: Option<&VolumeWindow>,
        choice: Option<&ModeChoice>,
    ) -> Result<MatchResult, OdomError> {
        let peak = self.volume.max().map(|(g, _)| g as f64).unwrap_or(0.0);
        let empty = || OdomError::InvalidInput("empty correlation volume".into());
        let pose_m = self
            .volume
            .softmax_moments_within(self.config.beta, gate, window)
            .ok_or_else(empty)?;
        let cov_m = self
            .volume
            .softmax_moments_within(self.config.beta_cov, gate, window)
            .ok_or_else(empty)?;
        let mut p = pose_m.mean;
        // the refined peak is the global maximum's: only used when it is inside the window
        // (always without one, or when mode selection chose the strongest mode)
        let global_inside = match (choice, window) {
            (Some(c), _) => c.chosen == 0,
            (None, None) => true,
            (None, Some(w)) => self.volume.max_pose().is_some_and(|g| w.contains(&g)),
        };
        if self.config.subcell_refinement && global_inside {
            // where the softmax has collapsed below the grid, the soft-argmax is locked to a
            // cell centre: take the parabolic sub-cell peak on those axes instead
            if let Some(r) = self.volume.refined_peak() {
                let spread = pose_m.spread_about(&p);
                let cells = [
                    self.config.resolution_m,
                    self.config.resolution_m,
                    self.config.theta_step_rad,
                ];
                for a in 0..3 {
                    if spread[(a, a)].max(0.0).sqrt() < cells[a] && (r[a] - p[a]).abs() < cells[a] {
                        p[a] = r[a];
                    }
                }
            }
        }
        let mut covariance = cov_m.spread_about(&p);
        if let Some(c) = choice {
            covariance += c.ambiguity(self.config.beta_cov, &p);
        }
        let fxy = self.config.min_std_xy_m.powi(2);
        let fyaw = self.config.min_std_yaw_rad.powi(2);
        covariance[(0, 0)] += fxy;
        covariance[(1, 1)] += fxy;
        covariance[(2, 2)] += fyaw;
        Ok(MatchResult {
            pose: Pose2::new(Vector2::new(p.x, p.y), p.z),
            covariance,
            peak_correlation: peak,
            planes_evaluated: self.volume.evaluated_count(),
        })
    }

    /// Computes the selected planes that are not yet evaluated, in parallel.
    fn compute_planes(&mut self, later: &[f32]) -> Result<(), OdomError> {
        let n = self.fft.n();
        let scale = 1.0 / (n as f64 * n as f64);
        let fft = &self.fft;
        let rotation = &self.rotation;
        let reference = &self.reference;
        let workspaces = &self.workspaces;
        let selected = &self.selected;
        let thetas = &self.thetas;
        let overlap: &[f32] = self.overlap.as_ref().map_or(&[], |o| &o.factor);
        self.volume
            .planes_mut()
            .filter(|(k, _)| selected[*k])
            .try_for_each(|(k, (plane, (pmax, parg)))| {
                let slot = rayon::current_thread_index()
                    .map(|i| i.min(workspaces.len() - 1))
                    .unwrap_or(workspaces.len() - 1);
                let mut guard = workspaces[slot]
                    .lock()
                    .map_err(|_| OdomError::InvalidInput("matcher workspace poisoned".into()))?;
                let ws = &mut *guard;
                {
                    let e2 =
                        rotation.rotate_into(later, thetas[k], &mut ws.shear, &mut ws.image, n);
                    fft.forward(&ws.image, &mut ws.fft, &mut ws.spectrum)?;
                    for (b, a) in ws.spectrum.iter_mut().zip(&reference.spectrum) {
                        *b = a * b.conj();
                    }
                    fft.inverse(&mut ws.spectrum, &mut ws.fft, plane)?;
                    let denom = (reference.energy * e2).sqrt();
                    let s = if denom > 1e-20 {
                        (scale / denom) as f32
                    } else {
                        0.0
                    };
                    let (mut m, mut arg) = (f32::NEG_INFINITY, 0usize);
                    for (i, v) in plane.iter_mut().enumerate() {
                        *v *= s * overlap.get(i).copied().unwrap_or(1.0);
                        if *v > m {
                            m = *v;
                            arg = i;
                        }
                    }
                    *pmax = m;
                    *parg = arg as u32;
                }
                Ok::<(), OdomError>(())
            })?;
        for k in 0..self.selected.len() {
            if self.selected[k] {
                self.volume.mark_evaluated(k);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod timing {
    use super::*;

    #[test]
    #[ignore]
    fn stage_timing() {
        let n = 256;
        let fft = Fft2::new(n);
        let mut work = fft.workspace();
        let w = 251;
        let img: Vec<f32> = (0..w * w)
            .map(|i| ((i * 7919) % 97) as f32 / 97.0)
            .collect();
        let rotation = SmoothRotation::new(w, 1.0);
        let mut shear = rotation.scratch();
        let mut buf = vec![0.0f32; n * n];
        let mut spec = vec![Complex32::new(0.0, 0.0); fft.spectrum_len()];
        let reps = 200;
        let t = std::time::Instant::now();
        for i in 0..reps {
            // candidate yaws of a fast-mode window: within 3 deg
            let theta = ((i % 13) as f64 - 6.0) * 0.5f64.to_radians();
            rotation.rotate_into(&img, theta, &mut shear, &mut buf, n);
        }
        println!(
            "rotate {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / reps as f64
        );
        let t = std::time::Instant::now();
        for _ in 0..reps {
            fft.forward(&buf, &mut work, &mut spec).unwrap();
        }
        println!(
            "forward {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / reps as f64
        );
        let t = std::time::Instant::now();
        for _ in 0..reps {
            fft.inverse(&mut spec, &mut work, &mut buf).unwrap();
        }
        println!(
            "inverse {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / reps as f64
        );
        let mut vol = CorrelationVolume::new(n, 0.4, vec![0.0; 5]);
        for k in 0..5 {
            vol.mark_evaluated(k);
        }
        vol.plane_max.fill(1.0);
        let t = std::time::Instant::now();
        for _ in 0..20 {
            vol.softmax_moments(100.0, None);
        }
        println!(
            "softmax exact per plane {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / 100.0
        );
        let t = std::time::Instant::now();
        for _ in 0..20 {
            vol.softmax_moments(100.0, Some(30.0));
        }
        println!(
            "softmax gated per plane {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / 100.0
        );
    }
}
