//! Classical front end: no model needed.
//!
//! - **Contrast** `C = G(I, s0) - G(I, s_contrast)`: a CFAR-like local peak measure (the power
//!   above its local mean), on the Cartesian power image `I` (power / 255).
//! - **Keypoints**: the maximum of `C` in each `cell_size_m` cell inside the usable range
//!   annulus, refined to sub-pixel by a parabola, strongest `max_keypoints` kept.
//! - **Scores**: `tanh(max(C, 0) / (3 std(C)))`, in `[0, 1)`.
//! - **Descriptor** (rotation-invariant, speckle-robust): per pixel, the difference-of-Gaussian
//!   bands `G(s0) - G(s1), ..., G(s(k-1)) - G(sk)` and the coarse mean `G(sk)` of the power at
//!   `scales_m` (isotropic ring statistics), and Gaussian-pooled gradient magnitude at the same
//!   scales (`2k + 1` values); each channel standardised over the image, then the vector
//!   L2-normalised. Isotropic filters make it invariant to the scan's rotation.

use ndarray::{Array2, Array3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{KeypointError, Result};
use crate::filters::{gaussian_blur, gradient_magnitude};
use crate::frame::{l2_normalise, Frame, Keypoints};
use crate::grid::CartesianGeometry;

/// Settings of the classical detector and descriptor. All lengths are metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClassicalConfig {
    /// Side of the detection cells; one candidate per cell. Default 2.0 m.
    pub cell_size_m: f64,
    /// Keypoints kept (strongest first). Default 400.
    pub max_keypoints: usize,
    /// Keypoints closer than this to the radar are ignored (vehicle returns). Default 4.0 m.
    pub min_range_m: f64,
    /// Keypoints farther than this are ignored (also capped by the image). Default 40.0 m (leave a margin to the image edge: a search disc cut by the edge biases the soft location inwards).
    pub max_range_m: f64,
    /// Speckle smoothing sigma before detection and description. Default 0.35 m.
    pub smoothing_sigma_m: f64,
    /// Sigma of the local mean subtracted for the contrast (CFAR-like). Default 1.5 m.
    pub contrast_sigma_m: f64,
    /// Descriptor scales (Gaussian sigmas, increasing). Default [0.75, 1.5, 3, 6] m.
    pub scales_m: Vec<f64>,
}

impl Default for ClassicalConfig {
    fn default() -> Self {
        Self {
            cell_size_m: 2.0,
            max_keypoints: 400,
            min_range_m: 4.0,
            max_range_m: 40.0,
            smoothing_sigma_m: 0.35,
            contrast_sigma_m: 1.5,
            scales_m: vec![0.75, 1.5, 3.0, 6.0],
        }
    }
}

impl ClassicalConfig {
    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<()> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(KeypointError::InvalidConfig(format!(
                    "{name} must be positive, got {v}"
                )))
            }
        };
        positive("cell_size_m", self.cell_size_m)?;
        positive("smoothing_sigma_m", self.smoothing_sigma_m)?;
        positive("contrast_sigma_m", self.contrast_sigma_m)?;
        positive("max_range_m", self.max_range_m)?;
        if !(self.min_range_m >= 0.0 && self.min_range_m < self.max_range_m) {
            return Err(KeypointError::InvalidConfig(format!(
                "min_range_m must be in [0, max_range_m), got {} (max {})",
                self.min_range_m, self.max_range_m
            )));
        }
        if self.max_keypoints < 3 {
            return Err(KeypointError::InvalidConfig(format!(
                "max_keypoints must be at least 3, got {}",
                self.max_keypoints
            )));
        }
        if self.scales_m.is_empty()
            || self.scales_m.iter().any(|s| !(s.is_finite() && *s > 0.0))
            || self.scales_m.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(KeypointError::InvalidConfig(format!(
                "scales_m must be positive and increasing, got {:?}",
                self.scales_m
            )));
        }
        Ok(())
    }

    /// Descriptor length this configuration produces (`2 * scales_m.len() + 1`).
    pub fn descriptor_dim(&self) -> usize {
        2 * self.scales_m.len() + 1
    }
}

/// The classical detector and descriptor for one image geometry.
#[derive(Debug, Clone)]
pub struct ClassicalFrontEnd {
    geometry: CartesianGeometry,
    config: ClassicalConfig,
}

impl ClassicalFrontEnd {
    /// Validates the configuration and geometry.
    pub fn new(geometry: CartesianGeometry, config: ClassicalConfig) -> Result<Self> {
        geometry.validate()?;
        config.validate()?;
        Ok(Self { geometry, config })
    }

    /// The configuration in use.
    pub fn config(&self) -> &ClassicalConfig {
        &self.config
    }

    /// Detects and describes keypoints in a Cartesian power image (`width x width`, values
    /// power / 255 as produced by the polar -> Cartesian conversion).
    pub fn process(&self, image: &Array2<f32>) -> Result<Frame> {
        let w = self.geometry.width_px;
        if image.dim() != (w, w) {
            return Err(KeypointError::InvalidInput(format!(
                "Cartesian image is {:?}, expected {w} x {w}",
                image.dim()
            )));
        }
        if image.iter().any(|v| !v.is_finite()) {
            return Err(KeypointError::InvalidInput(
                "Cartesian image holds NaN or infinite values".into(),
            ));
        }
        let res = self.geometry.resolution_m;
        let px = |m: f64| (m / res) as f32;
        let base = gaussian_blur(image, px(self.config.smoothing_sigma_m));
        let gradient = gradient_magnitude(&base);

        // Every blur is independent: run them in parallel (the contrast blur is shared with
        // a descriptor scale when the sigmas agree).
        let k = self.config.scales_m.len();
        let mut jobs: Vec<(bool, f32)> = Vec::with_capacity(2 * k + 1);
        for &s in &self.config.scales_m {
            jobs.push((false, px(s)));
        }
        for &s in &self.config.scales_m {
            jobs.push((true, px(s)));
        }
        let contrast_job = (false, px(self.config.contrast_sigma_m));
        let contrast_index = jobs
            .iter()
            .position(|&j| j == contrast_job)
            .unwrap_or_else(|| {
                jobs.push(contrast_job);
                jobs.len() - 1
            });
        let blurred: Vec<Array2<f32>> = jobs
            .par_iter()
            .map(|&(grad, s)| gaussian_blur(if grad { &gradient } else { &base }, s))
            .collect();
        let contrast = &base - &blurred[contrast_index];
        let intensity = &blurred[..k];
        let pooled_gradient = &blurred[k..2 * k];
        // Channels: base - G1, G1 - G2, ..., G(k-1) - Gk, Gk, then pooled gradients.
        let mut bands: Vec<(&Array2<f32>, Option<&Array2<f32>>)> = Vec::with_capacity(2 * k + 1);
        bands.push((&base, Some(&intensity[0])));
        for s in 1..k {
            bands.push((&intensity[s - 1], Some(&intensity[s])));
        }
        bands.push((&intensity[k - 1], None));
        bands.extend(pooled_gradient.iter().map(|g| (g, None)));
        let descriptors = stack_standardised(&bands, w);
        let dim = bands.len();

        let spread = std_dev(contrast.iter().copied()).max(1e-6);
        let scores = contrast.mapv(|c| (c.max(0.0) / (3.0 * spread)).tanh());
        let empty = Keypoints {
            dim,
            ..Default::default()
        };
        let frame = Frame::new(self.geometry, descriptors, scores, empty)?;
        let keypoints = self.detect(&contrast, &frame);
        frame.with_keypoints(keypoints)
    }

    /// Cell maxima of the contrast, sub-pixel refined, strongest first.
    fn detect(&self, contrast: &Array2<f32>, frame: &Frame) -> Keypoints {
        let g = &self.geometry;
        let w = g.width_px;
        let cell = ((self.config.cell_size_m / g.resolution_m).round() as usize).max(2);
        let c = g.centre();
        let r_min = self.config.min_range_m / g.resolution_m;
        let r_max = (self.config.max_range_m / g.resolution_m).min(c - 2.0);
        let mut candidates: Vec<(f32, usize, usize)> = Vec::new();
        for ci in (1..w - 1).step_by(cell) {
            for cj in (1..w - 1).step_by(cell) {
                let mut best: Option<(f32, usize, usize)> = None;
                for i in ci..(ci + cell).min(w - 1) {
                    let di = i as f64 - c;
                    for j in cj..(cj + cell).min(w - 1) {
                        let dj = j as f64 - c;
                        let r = (di * di + dj * dj).sqrt();
                        if r < r_min || r > r_max {
                            continue;
                        }
                        let v = contrast[[i, j]];
                        if v > 0.0 && best.is_none_or(|b| v > b.0) {
                            best = Some((v, i, j));
                        }
                    }
                }
                if let Some(b) = best {
                    candidates.push(b);
                }
            }
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        candidates.truncate(self.config.max_keypoints);
        let d = frame.dim();
        let mut kp = Keypoints {
            dim: d,
            ..Default::default()
        };
        let mut desc = vec![0.0f32; d];
        for (_, i, j) in candidates {
            let du = parabola_offset(contrast[[i - 1, j]], contrast[[i, j]], contrast[[i + 1, j]]);
            let dv = parabola_offset(contrast[[i, j - 1]], contrast[[i, j]], contrast[[i, j + 1]]);
            let (u, v) = (i as f64 + du, j as f64 + dv);
            let score = frame.sample(u, v, &mut desc).unwrap_or(0.0);
            kp.pixels.push((u, v));
            kp.points.push(g.pixel_to_metric(u, v));
            kp.scores.push(score.clamp(0.0, 1.0));
            kp.descriptors.extend_from_slice(&desc);
        }
        kp
    }
}

/// Sub-pixel offset of the peak of a parabola through three samples, in `[-0.5, 0.5]`.
fn parabola_offset(a: f32, b: f32, c: f32) -> f64 {
    let den = a - 2.0 * b + c;
    if den >= 0.0 {
        return 0.0;
    }
    (0.5 * (a - c) / den).clamp(-0.5, 0.5) as f64
}

fn std_dev(values: impl Iterator<Item = f32> + Clone) -> f32 {
    let (mut n, mut s, mut s2) = (0.0f64, 0.0f64, 0.0f64);
    for v in values {
        n += 1.0;
        s += v as f64;
        s2 += (v as f64) * (v as f64);
    }
    if n < 2.0 {
        return 0.0;
    }
    let mean = s / n;
    ((s2 / n - mean * mean).max(0.0)).sqrt() as f32
}

/// Stacks channels (`a - b`, or `a` alone) into `(w, w, d)`, standardising each channel over
/// the image and L2-normalising each pixel's vector.
fn stack_standardised(bands: &[(&Array2<f32>, Option<&Array2<f32>>)], w: usize) -> Array3<f32> {
    let d = bands.len();
    let slices: Vec<(&[f32], Option<&[f32]>)> = bands
        .iter()
        .map(|(a, b)| {
            (
                a.as_slice().expect("standard layout"),
                b.map(|b| b.as_slice().expect("standard layout")),
            )
        })
        .collect();
    let value = |k: usize, idx: usize| -> f32 {
        let (a, b) = slices[k];
        match b {
            Some(b) => a[idx] - b[idx],
            None => a[idx],
        }
    };
    let stats: Vec<(f32, f32)> = (0..d)
        .into_par_iter()
        .map(|k| {
            let (mut s, mut s2) = (0.0f64, 0.0f64);
            for idx in 0..w * w {
                let v = value(k, idx) as f64;
                s += v;
                s2 += v * v;
            }
            let n = (w * w) as f64;
            let mean = s / n;
            let sd = (s2 / n - mean * mean).max(0.0).sqrt().max(1e-9);
            (mean as f32, (1.0 / sd) as f32)
        })
        .collect();
    let mut out = Array3::<f32>::zeros((w, w, d));
    let flat = out.as_slice_mut().expect("standard layout");
    flat.par_chunks_mut(w * d).enumerate().for_each(|(i, row)| {
        for (k, &(m, inv)) in stats.iter().enumerate() {
            for j in 0..w {
                row[j * d + k] = (value(k, i * w + j) - m) * inv;
            }
        }
        row.chunks_exact_mut(d).for_each(l2_normalise);
    });
    out
}
