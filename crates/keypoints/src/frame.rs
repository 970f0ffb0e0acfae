//! A scan prepared for matching: dense descriptor and score maps plus sparse keypoints.
//!
//! Both front ends (classical and learned) produce a [`Frame`]; matching and pose estimation
//! only ever see frames. Maps are on a Cartesian grid ([`CartesianGeometry`]); keypoints carry
//! both their fractional pixel and their sensor-frame position in metres (pix2world).

use nalgebra::Point2;
use ndarray::{Array2, Array3};

use crate::error::{KeypointError, Result};
use crate::filters::bilinear_corner;
use crate::grid::CartesianGeometry;

/// Sparse keypoints of one scan.
#[derive(Debug, Clone, Default)]
pub struct Keypoints {
    /// Fractional pixel `(row, column)` of each keypoint.
    pub pixels: Vec<(f64, f64)>,
    /// Sensor-frame position of each keypoint, metres (x forward, y right).
    pub points: Vec<Point2<f64>>,
    /// Detection score of each keypoint, in `[0, 1]`.
    pub scores: Vec<f32>,
    /// L2-normalised descriptors, `len() * dim` values, keypoint-major.
    pub descriptors: Vec<f32>,
    /// Descriptor length.
    pub dim: usize,
}

impl Keypoints {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no keypoints.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Descriptor of keypoint `i` (L2-normalised).
    pub fn descriptor(&self, i: usize) -> &[f32] {
        &self.descriptors[i * self.dim..(i + 1) * self.dim]
    }
}

/// One scan ready to be a source or destination of matching.
#[derive(Debug, Clone)]
pub struct Frame {
    geometry: CartesianGeometry,
    /// Dense L2-normalised descriptors, shape `(height, width, dim)`.
    descriptors: Array3<f32>,
    /// Dense detection scores in `[0, 1]`, shape `(height, width)`.
    scores: Array2<f32>,
    keypoints: Keypoints,
}

impl Frame {
    /// Assembles a frame from dense maps and keypoints, checking that the shapes agree.
    ///
    /// `descriptors` must be `(width, width, dim)` and L2-normalised per pixel, `scores`
    /// `(width, width)`, with `width = geometry.width_px`.
    pub fn new(
        geometry: CartesianGeometry,
        descriptors: Array3<f32>,
        scores: Array2<f32>,
        keypoints: Keypoints,
    ) -> Result<Self> {
        let w = geometry.width_px;
        let (h, ww, d) = descriptors.dim();
        if h != w || ww != w || scores.dim() != (w, w) {
            return Err(KeypointError::InvalidInput(format!(
                "frame maps must be {w} x {w}: descriptors {h} x {ww}, scores {:?}",
                scores.dim()
            )));
        }
        if d == 0 {
            return Err(KeypointError::InvalidInput(
                "descriptor length must be positive".into(),
            ));
        }
        let descriptors = if descriptors.is_standard_layout() {
            descriptors
        } else {
            descriptors.as_standard_layout().into_owned()
        };
        let frame = Self {
            geometry,
            descriptors,
            scores,
            keypoints: Keypoints {
                dim: d,
                ..Default::default()
            },
        };
        frame.with_keypoints(keypoints)
    }

    /// Replaces the keypoints (same descriptor length required).
    pub fn with_keypoints(mut self, keypoints: Keypoints) -> Result<Self> {
        let d = self.dim();
        if keypoints.dim != d
            || keypoints.descriptors.len() != keypoints.len() * d
            || keypoints.scores.len() != keypoints.len()
            || keypoints.pixels.len() != keypoints.len()
        {
            return Err(KeypointError::InvalidInput(format!(
                "keypoints do not fit the frame: descriptor length {} vs {d}, {} points, {} scores, {} pixels, {} descriptor values",
                keypoints.dim,
                keypoints.len(),
                keypoints.scores.len(),
                keypoints.pixels.len(),
                keypoints.descriptors.len()
            )));
        }
        self.keypoints = keypoints;
        Ok(self)
    }

    /// The image geometry of the maps.
    pub fn geometry(&self) -> &CartesianGeometry {
        &self.geometry
    }

    /// The sparse keypoints.
    pub fn keypoints(&self) -> &Keypoints {
        &self.keypoints
    }

    /// Dense descriptors, `(height, width, dim)`.
    pub fn descriptors(&self) -> &Array3<f32> {
        &self.descriptors
    }

    /// Dense scores, `(height, width)`.
    pub fn scores(&self) -> &Array2<f32> {
        &self.scores
    }

    /// Descriptor length.
    pub fn dim(&self) -> usize {
        self.descriptors.dim().2
    }

    /// The dense maps `(descriptors, scores)`, for reuse by a front end.
    pub(crate) fn into_maps(self) -> (Array3<f32>, Array2<f32>) {
        (self.descriptors, self.scores)
    }

    /// Descriptor of integer pixel `(i, j)` (L2-normalised).
    pub fn descriptor_at(&self, i: usize, j: usize) -> &[f32] {
        let (_, w, d) = self.descriptors.dim();
        let flat = self.descriptors.as_slice().expect("standard layout");
        &flat[(i * w + j) * d..(i * w + j + 1) * d]
    }

    /// Bilinearly sampled, re-normalised descriptor and bilinear score at fractional pixel
    /// `(u, v)`; `None` outside the map.
    pub fn sample(&self, u: f64, v: f64, out: &mut [f32]) -> Option<f32> {
        let (h, w, d) = self.descriptors.dim();
        let (i, j, fu, fv) = bilinear_corner(u, v, h, w)?;
        let weights = [
            (i, j, (1.0 - fu) * (1.0 - fv)),
            (i, j + 1, (1.0 - fu) * fv),
            (i + 1, j, fu * (1.0 - fv)),
            (i + 1, j + 1, fu * fv),
        ];
        out[..d].iter_mut().for_each(|o| *o = 0.0);
        let mut score = 0.0;
        for (a, b, wt) in weights {
            let desc = self.descriptor_at(a, b);
            out[..d]
                .iter_mut()
                .zip(desc)
                .for_each(|(o, &x)| *o += wt * x);
            score += wt * self.scores[[a, b]];
        }
        l2_normalise(&mut out[..d]);
        Some(score)
    }
}

/// Scales `v` to unit L2 norm (leaves an all-zero vector as is).
pub fn l2_normalise(v: &mut [f32]) {
    let n: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 1e-12 {
        v.iter_mut().for_each(|x| *x /= n);
    }
}
