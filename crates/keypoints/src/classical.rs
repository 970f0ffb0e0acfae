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

use std::sync::Mutex;

use ndarray::{Array2, Array3, ArrayView2};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{KeypointError, Result};
use crate::filters::{blur_transposed, gradient_magnitude_into, transpose};
use crate::frame::{Frame, Keypoints};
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
///
/// Keeps its working images between calls (no allocation per frame in steady state beyond
/// the returned [`Frame`]'s maps, which [`recycle`](Self::recycle) takes back).
pub struct ClassicalFrontEnd {
    geometry: CartesianGeometry,
    config: ClassicalConfig,
    workspace: Mutex<Workspace>,
}

/// Working images of one [`ClassicalFrontEnd::process`] call, kept for the next.
#[derive(Default)]
struct Workspace {
    /// Smoothed image, transposed.
    base_t: Vec<f32>,
    /// Smoothed image.
    base: Vec<f32>,
    /// Gradient magnitude of the smoothed image, transposed.
    gradient_t: Vec<f32>,
    /// One blurred image per job, and its scratch.
    planes: Vec<(Vec<f32>, Vec<f32>)>,
    /// Contrast image.
    contrast: Vec<f32>,
    /// Dense maps of a frame no longer needed, reused by the next one.
    spare: Option<(Array3<f32>, Array2<f32>)>,
}

impl std::fmt::Debug for ClassicalFrontEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClassicalFrontEnd")
            .field("geometry", &self.geometry)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Clone for ClassicalFrontEnd {
    fn clone(&self) -> Self {
        Self {
            geometry: self.geometry,
            config: self.config.clone(),
            workspace: Mutex::default(),
        }
    }
}

impl ClassicalFrontEnd {
    /// Validates the configuration and geometry.
    pub fn new(geometry: CartesianGeometry, config: ClassicalConfig) -> Result<Self> {
        geometry.validate()?;
        config.validate()?;
        Ok(Self {
            geometry,
            config,
            workspace: Mutex::default(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &ClassicalConfig {
        &self.config
    }

    /// Hands back a frame that is no longer needed so that the next
    /// [`process`](Self::process) reuses its dense maps instead of allocating.
    pub fn recycle(&self, frame: Frame) {
        let (descriptors, scores) = frame.into_maps();
        let w = self.geometry.width_px;
        if descriptors.dim() == (w, w, self.config.descriptor_dim()) && scores.dim() == (w, w) {
            self.lock().spare = Some((descriptors, scores));
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Workspace> {
        // A panic elsewhere cannot leave the scratch images inconsistent: they are
        // overwritten before use.
        self.workspace
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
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
        let image = image.as_standard_layout();
        let image = image.as_slice().expect("standard layout");
        let mut guard = self.lock();
        let ws = &mut *guard;
        // Everything is computed from the transposed smoothed image: the blurs are
        // isotropic, so blurring a transposed image and transposing once gives the blur in
        // the normal layout (one transpose per blur instead of two).
        let mut scratch = std::mem::take(&mut ws.contrast);
        blur_transposed(
            image,
            w,
            w,
            px(self.config.smoothing_sigma_m),
            &mut ws.base_t,
            &mut scratch,
        );
        ws.base.resize(w * w, 0.0);
        transpose(&ws.base_t, &mut ws.base, w, w);
        gradient_magnitude_into(&ws.base_t, w, w, &mut ws.gradient_t);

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
        ws.planes.resize_with(jobs.len(), Default::default);
        let (base_t, gradient_t) = (&ws.base_t, &ws.gradient_t);
        ws.planes
            .par_iter_mut()
            .zip(jobs.par_iter())
            .for_each(|((out, scratch), &(grad, s))| {
                let src = if grad { gradient_t } else { base_t };
                blur_transposed(src, w, w, s, out, scratch);
            });
        let base = &ws.base[..];
        let planes: Vec<&[f32]> = ws.planes.iter().map(|(p, _)| &p[..]).collect();
        scratch.clear();
        scratch.extend(
            base.iter()
                .zip(planes[contrast_index])
                .map(|(&b, &g)| b - g),
        );
        let contrast = scratch;
        let intensity = &planes[..k];
        let pooled_gradient = &planes[k..2 * k];
        // Channels: base - G1, G1 - G2, ..., G(k-1) - Gk, Gk, then pooled gradients.
        let mut bands: Vec<(&[f32], Option<&[f32]>)> = Vec::with_capacity(2 * k + 1);
        bands.push((base, Some(intensity[0])));
        for s in 1..k {
            bands.push((intensity[s - 1], Some(intensity[s])));
        }
        bands.push((intensity[k - 1], None));
        bands.extend(pooled_gradient.iter().map(|g| (*g, None)));
        let dim = bands.len();
        let (mut descriptors, mut scores) = match ws.spare.take() {
            Some((d, s)) if d.dim() == (w, w, dim) && s.dim() == (w, w) => (d, s),
            _ => (Array3::zeros((w, w, dim)), Array2::zeros((w, w))),
        };
        stack_standardised(&bands, w, &mut descriptors);

        let spread = std_dev(&contrast).max(1e-6);
        let gain = 1.0 / (3.0 * spread);
        scores
            .as_slice_mut()
            .expect("standard layout")
            .iter_mut()
            .zip(&contrast)
            .for_each(|(s, &c)| {
                *s = if c > 0.0 {
                    tanh_positive(c * gain)
                } else {
                    0.0
                }
            });
        let empty = Keypoints {
            dim,
            ..Default::default()
        };
        let frame = Frame::new(self.geometry, descriptors, scores, empty);
        let contrast_view = ArrayView2::from_shape((w, w), &contrast[..]).expect("shape");
        let frame = frame.map(|f| {
            let keypoints = self.detect(&contrast_view, &f);
            (f, keypoints)
        });
        ws.contrast = contrast;
        let (frame, keypoints) = frame?;
        frame.with_keypoints(keypoints)
    }

    /// Cell maxima of the contrast, sub-pixel refined, strongest first.
    fn detect(&self, contrast: &ArrayView2<f32>, frame: &Frame) -> Keypoints {
        let g = &self.geometry;
        let w = g.width_px;
        let cell = ((self.config.cell_size_m / g.resolution_m).round() as usize).max(2);
        let c = g.centre();
        let r_min = self.config.min_range_m / g.resolution_m;
        let r_max = (self.config.max_range_m / g.resolution_m).min(c - 2.0);
        let (r2_min, r2_max) = (r_min * r_min, r_max * r_max);
        let mut candidates: Vec<(f32, usize, usize)> = Vec::new();
        for ci in (1..w - 1).step_by(cell) {
            for cj in (1..w - 1).step_by(cell) {
                let mut best: Option<(f32, usize, usize)> = None;
                for i in ci..(ci + cell).min(w - 1) {
                    let di = i as f64 - c;
                    for j in cj..(cj + cell).min(w - 1) {
                        let dj = j as f64 - c;
                        let r2 = di * di + dj * dj;
                        if r2 < r2_min || r2 > r2_max {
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

fn std_dev(values: &[f32]) -> f32 {
    let n = values.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (mut s, mut s2) = (0.0f64, 0.0f64);
    for chunk in values.chunks(256) {
        let (a, b) = sum_and_squares(chunk);
        s += a as f64;
        s2 += b as f64;
    }
    let mean = s / n;
    ((s2 / n - mean * mean).max(0.0)).sqrt() as f32
}

/// Sum and sum of squares of `values` in eight independent lanes (vectorises; keep the
/// slices short, e.g. one image row, for f32 accuracy).
fn sum_and_squares(values: &[f32]) -> (f32, f32) {
    let (mut s, mut s2) = ([0.0f32; 8], [0.0f32; 8]);
    let chunks = values.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            s[l] += c[l];
            s2[l] += c[l] * c[l];
        }
    }
    let (mut a, mut b) = (s.iter().sum::<f32>(), s2.iter().sum::<f32>());
    for &v in tail {
        a += v;
        b += v * v;
    }
    (a, b)
}

/// `tanh(x)` for `x >= 0` by a rational approximation (Eigen's float `ptanh`; absolute
/// error below 1e-6), branch-free so that image-wide loops vectorise.
pub(crate) fn tanh_positive(x: f32) -> f32 {
    let x = x.min(9.0);
    let x2 = x * x;
    let p = x2 * -2.760_768_5e-16 + 2.000_188e-13;
    let p = x2 * p - 8.604_672e-11;
    let p = x2 * p + 5.122_297e-8;
    let p = x2 * p + 1.485_722_4e-5;
    let p = x2 * p + 6.372_619_3e-4;
    let p = x2 * p + 4.893_524_6e-3;
    let q = x2 * 1.198_258_4e-6 + 1.185_347e-4;
    let q = x2 * q + 2.268_434_6e-3;
    let q = x2 * q + 4.893_525e-3;
    (x * p / q).min(1.0)
}

/// Stacks channels (`a - b`, or `a` alone) into `(w, w, d)`, standardising each channel over
/// the image and L2-normalising each pixel's vector.
fn stack_standardised(bands: &[(&[f32], Option<&[f32]>)], w: usize, out: &mut Array3<f32>) {
    let d = bands.len();
    let slices = bands;
    // Channel k of row i into `out` (w values).
    let channel_row = |k: usize, i: usize, out: &mut [f32]| {
        let (a, b) = slices[k];
        let a = &a[i * w..(i + 1) * w];
        match b {
            Some(b) => {
                let b = &b[i * w..(i + 1) * w];
                out.iter_mut()
                    .zip(a.iter().zip(b))
                    .for_each(|(o, (&x, &y))| *o = x - y);
            }
            None => out.copy_from_slice(a),
        }
    };
    let stats: Vec<(f32, f32)> = (0..d)
        .into_par_iter()
        .map_init(
            || vec![0.0f32; w],
            |row, k| {
                let (mut s, mut s2) = (0.0f64, 0.0f64);
                for i in 0..w {
                    channel_row(k, i, row);
                    let (a, b) = sum_and_squares(row);
                    s += a as f64;
                    s2 += b as f64;
                }
                let n = (w * w) as f64;
                let mean = s / n;
                let sd = (s2 / n - mean * mean).max(0.0).sqrt().max(1e-9);
                (mean as f32, (1.0 / sd) as f32)
            },
        )
        .collect();
    let flat = out.as_slice_mut().expect("standard layout");
    flat.par_chunks_mut(w * d).enumerate().for_each_init(
        || (vec![0.0f32; w * d], vec![0.0f32; w]),
        |(planes, norm2), (i, row)| {
            norm2.iter_mut().for_each(|v| *v = 0.0);
            for (k, &(m, inv)) in stats.iter().enumerate() {
                let plane = &mut planes[k * w..(k + 1) * w];
                channel_row(k, i, plane);
                plane.iter_mut().zip(norm2.iter_mut()).for_each(|(v, n2)| {
                    *v = (*v - m) * inv;
                    *n2 += *v * *v;
                });
            }
            // Unit length (an all-zero vector stays as is, as `l2_normalise`).
            norm2.iter_mut().for_each(|n2| {
                let n = n2.sqrt();
                *n2 = if n > 1e-12 { 1.0 / n } else { 1.0 };
            });
            for (k, plane) in planes.chunks_exact(w).enumerate() {
                for ((px, &p), &scale) in row.chunks_exact_mut(d).zip(plane).zip(norm2.iter()) {
                    if let Some(v) = px.get_mut(k) {
                        *v = p * scale;
                    }
                }
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_matches_the_library_tanh() {
        let mut worst = 0.0f32;
        for i in 0..20_000 {
            let x = i as f32 * 1e-3;
            worst = worst.max((tanh_positive(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-6, "worst error {worst}");
        assert_eq!(tanh_positive(0.0), 0.0);
        assert!(tanh_positive(f32::MAX) <= 1.0);
    }
}
