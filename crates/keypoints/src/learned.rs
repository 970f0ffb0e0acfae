//! Learned front end: post-processing of a keypoint network's raw outputs (DESIGN.md
//! section 5) into a [`Frame`], and the detector that runs a `radar_nn::KeypointModel`.
//!
//! - `locations` logits `[1, 1, H, W]`: a spatial softmax inside each `cell_px x cell_px`
//!   cell gives one sub-pixel keypoint per cell (the softmax-weighted mean pixel).
//! - `scores` logits `[1, 1, H, W]`: sigmoid, sampled bilinearly at each keypoint.
//! - `descriptors` `[1, D, H, W]`: L2-normalised per pixel (the dense destination map), and
//!   sampled bilinearly then re-normalised at each keypoint.

use std::path::Path;

use ndarray::{Array2, Array3, ArrayView4};
use radar_nn::KeypointModel;

use crate::error::{KeypointError, Result};
use crate::frame::{l2_normalise, Frame, Keypoints};
use crate::grid::CartesianGeometry;

/// Turns raw network outputs into a frame.
///
/// `cell_px` is the model's cell size (metadata `cell_px`); `max_keypoints`, when given, keeps
/// only that many cells, highest score first (otherwise every cell yields one keypoint, in
/// row-major cell order). `H = W = geometry.width_px` is required. Cells at the right and
/// bottom edges may be smaller when `W` is not a multiple of `cell_px`.
pub fn postprocess(
    locations: ArrayView4<'_, f32>,
    scores: ArrayView4<'_, f32>,
    descriptors: ArrayView4<'_, f32>,
    cell_px: usize,
    geometry: CartesianGeometry,
    max_keypoints: Option<usize>,
) -> Result<Frame> {
    geometry.validate()?;
    let w = geometry.width_px;
    let (n, c, h, ww) = locations.dim();
    if (n, c, h, ww) != (1, 1, w, w) || scores.dim() != (1, 1, w, w) {
        return Err(KeypointError::InvalidInput(format!(
            "locations {:?} and scores {:?} must be [1, 1, {w}, {w}]",
            locations.dim(),
            scores.dim()
        )));
    }
    let (dn, d, dh, dw) = descriptors.dim();
    if dn != 1 || dh != w || dw != w || d == 0 {
        return Err(KeypointError::InvalidInput(format!(
            "descriptors {:?} must be [1, D, {w}, {w}] with D > 0",
            descriptors.dim()
        )));
    }
    if cell_px == 0 || cell_px > w {
        return Err(KeypointError::InvalidInput(format!(
            "cell_px must be in 1..={w}, got {cell_px}"
        )));
    }
    let finite = |a: &ArrayView4<'_, f32>| a.iter().all(|v| v.is_finite());
    if !finite(&locations) || !finite(&scores) || !finite(&descriptors) {
        return Err(KeypointError::InvalidInput(
            "network outputs hold NaN or infinite values".into(),
        ));
    }
    let score_map: Array2<f32> = scores
        .slice(ndarray::s![0, 0, .., ..])
        .mapv(|x| 1.0 / (1.0 + (-x).exp()));
    let mut dense = Array3::<f32>::zeros((w, w, d));
    for i in 0..w {
        for j in 0..w {
            let mut px = dense.slice_mut(ndarray::s![i, j, ..]);
            for k in 0..d {
                px[k] = descriptors[[0, k, i, j]];
            }
            l2_normalise(px.as_slice_mut().expect("contiguous pixel"));
        }
    }
    let logits = locations.slice(ndarray::s![0, 0, .., ..]);
    let mut cells: Vec<(f64, f64)> = Vec::new();
    for ci in (0..w).step_by(cell_px) {
        for cj in (0..w).step_by(cell_px) {
            let (hi_i, hi_j) = ((ci + cell_px).min(w), (cj + cell_px).min(w));
            let mut m = f32::NEG_INFINITY;
            for i in ci..hi_i {
                for j in cj..hi_j {
                    m = m.max(logits[[i, j]]);
                }
            }
            let (mut s, mut su, mut sv) = (0.0f64, 0.0f64, 0.0f64);
            for i in ci..hi_i {
                for j in cj..hi_j {
                    let e = ((logits[[i, j]] - m) as f64).exp();
                    s += e;
                    su += e * i as f64;
                    sv += e * j as f64;
                }
            }
            cells.push((su / s, sv / s));
        }
    }
    let empty = Keypoints {
        dim: d,
        ..Default::default()
    };
    let frame = Frame::new(geometry, dense, score_map, empty)?;
    let mut sampled: Vec<(f32, (f64, f64), Vec<f32>)> = cells
        .into_iter()
        .filter_map(|(u, v)| {
            let mut desc = vec![0.0f32; d];
            let s = frame.sample(u, v, &mut desc)?;
            Some((s, (u, v), desc))
        })
        .collect();
    if let Some(k) = max_keypoints {
        sampled.sort_by(|a, b| b.0.total_cmp(&a.0));
        sampled.truncate(k);
    }
    let mut kp = Keypoints {
        dim: d,
        ..Default::default()
    };
    for (s, (u, v), desc) in sampled {
        kp.pixels.push((u, v));
        kp.points.push(geometry.pixel_to_metric(u, v));
        kp.scores.push(s);
        kp.descriptors.extend_from_slice(&desc);
    }
    frame.with_keypoints(kp)
}

/// A keypoint network (ONNX, through `radar_nn`) plus the post-processing above.
#[derive(Debug)]
pub struct LearnedDetector {
    model: KeypointModel,
    geometry: CartesianGeometry,
    max_keypoints: Option<usize>,
}

impl LearnedDetector {
    /// Loads the model; its metadata (`resolution_m`, `width_px`, `cell_px`,
    /// `descriptor_dim`) fixes the Cartesian geometry. Polar models are refused.
    pub fn load(path: impl AsRef<Path>, max_keypoints: Option<usize>) -> Result<Self> {
        let path = path.as_ref();
        let model = KeypointModel::load(path).map_err(|e| {
            KeypointError::InvalidInput(format!("keypoint model {}: {e}", path.display()))
        })?;
        let meta = model.metadata();
        if meta.representation != radar_nn::Representation::Cartesian {
            return Err(KeypointError::InvalidInput(format!(
                "keypoint model {} is {}: only cartesian keypoint models are supported",
                path.display(),
                meta.representation.as_str()
            )));
        }
        let geometry = CartesianGeometry {
            resolution_m: meta.resolution_m,
            width_px: meta.width_px,
        };
        geometry.validate()?;
        Ok(Self {
            model,
            geometry,
            max_keypoints,
        })
    }

    /// The image geometry the model expects.
    pub fn geometry(&self) -> CartesianGeometry {
        self.geometry
    }

    /// Runs the network on a Cartesian power image (`width x width`) and post-processes.
    pub fn process(&self, image: &Array2<f32>) -> Result<Frame> {
        let w = self.geometry.width_px;
        if image.dim() != (w, w) {
            return Err(KeypointError::InvalidInput(format!(
                "Cartesian image is {:?}, the model expects {w} x {w}",
                image.dim()
            )));
        }
        let input = image
            .view()
            .into_shape_with_order((1, 1, w, w))
            .map_err(|e| KeypointError::InvalidInput(format!("image layout: {e}")))?;
        let maps = self
            .model
            .run(input)
            .map_err(|e| KeypointError::InvalidInput(format!("keypoint model: {e}")))?;
        postprocess(
            maps.locations.view(),
            maps.scores.view(),
            maps.descriptors.view(),
            self.model.cell_px(),
            self.geometry,
            self.max_keypoints,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array4;

    fn geometry(w: usize) -> CartesianGeometry {
        CartesianGeometry {
            resolution_m: 0.5,
            width_px: w,
        }
    }

    #[test]
    fn one_subpixel_keypoint_per_cell_at_the_softmax_mean() {
        let w = 8;
        let mut loc = Array4::<f32>::from_elem((1, 1, w, w), -50.0);
        // Cell (0,0): two equal peaks at (1,1) and (1,2) -> mean (1, 1.5).
        loc[[0, 0, 1, 1]] = 10.0;
        loc[[0, 0, 1, 2]] = 10.0;
        // Cell (0,1): single peak at (2, 6).
        loc[[0, 0, 2, 6]] = 10.0;
        // Cell (1,0): logits ln(1) and ln(3) at (5,0) and (5,2) -> v = (0*1 + 2*3)/4 = 1.5.
        loc[[0, 0, 5, 0]] = 0.0;
        loc[[0, 0, 5, 2]] = 3f32.ln();
        for i in 4..8 {
            for j in 0..4 {
                if (i, j) != (5, 0) && (i, j) != (5, 2) {
                    loc[[0, 0, i, j]] = -100.0;
                }
            }
        }
        // Cell (1,1): uniform -> the cell centre (5.5, 5.5).
        for i in 4..8 {
            for j in 4..8 {
                loc[[0, 0, i, j]] = 0.0;
            }
        }
        let scores = Array4::<f32>::zeros((1, 1, w, w)); // sigmoid(0) = 0.5
        let mut desc = Array4::<f32>::zeros((1, 2, w, w));
        for i in 0..w {
            for j in 0..w {
                desc[[0, 0, i, j]] = 3.0;
                desc[[0, 1, i, j]] = 4.0 * (j as f32 + 1.0);
            }
        }
        let f = postprocess(loc.view(), scores.view(), desc.view(), 4, geometry(w), None).unwrap();
        let kp = f.keypoints();
        assert_eq!(kp.len(), 4);
        let expect = [(1.0, 1.5), (2.0, 6.0), (5.0, 1.5), (5.5, 5.5)];
        for (got, want) in kp.pixels.iter().zip(expect) {
            assert!(
                (got.0 - want.0).abs() < 1e-6 && (got.1 - want.1).abs() < 1e-6,
                "{got:?} vs {want:?}"
            );
        }
        for &s in &kp.scores {
            assert!((s - 0.5).abs() < 1e-6);
        }
        // Dense map normalised: pixel (0, 0) = (3, 4) / 5.
        let d0 = f.descriptor_at(0, 0);
        assert!((d0[0] - 0.6).abs() < 1e-6 && (d0[1] - 0.8).abs() < 1e-6);
        // Keypoint 0 at column 1.5: bilinear of normalised (3,8)/|.| and (3,12)/|.|, renormalised.
        let a = [3.0 / 73f32.sqrt(), 8.0 / 73f32.sqrt()];
        let b = [3.0 / 153f32.sqrt(), 12.0 / 153f32.sqrt()];
        let mut m = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        l2_normalise(&mut m);
        let d = kp.descriptor(0);
        assert!((d[0] - m[0]).abs() < 1e-6 && (d[1] - m[1]).abs() < 1e-6);
        // pix2world: (1, 1.5) with centre 3.5 at 0.5 m/px -> x = 1.25, y = -1.0.
        assert!((kp.points[0].x - 1.25).abs() < 1e-9 && (kp.points[0].y + 1.0).abs() < 1e-9);
    }

    #[test]
    fn scores_are_sigmoid_sampled_and_top_k_keeps_the_best() {
        let w = 4;
        let loc = Array4::<f32>::zeros((1, 1, w, w)); // uniform: keypoints at (0.5,0.5), (0.5,2.5)...
        let mut sc = Array4::<f32>::zeros((1, 1, w, w));
        sc[[0, 0, 2, 2]] = 2.0; // only the bottom-right cell's 2x2 block differs
        sc[[0, 0, 2, 3]] = 2.0;
        sc[[0, 0, 3, 2]] = 2.0;
        sc[[0, 0, 3, 3]] = 2.0;
        let desc = Array4::<f32>::ones((1, 3, w, w));
        let f = postprocess(loc.view(), sc.view(), desc.view(), 2, geometry(w), Some(1)).unwrap();
        let kp = f.keypoints();
        assert_eq!(kp.len(), 1);
        assert_eq!(kp.pixels[0], (2.5, 2.5));
        let sig = 1.0 / (1.0 + (-2.0f32).exp());
        assert!((kp.scores[0] - sig).abs() < 1e-6);
        let inv = 1.0 / 3f32.sqrt();
        assert!(kp.descriptor(0).iter().all(|v| (v - inv).abs() < 1e-6));
    }

    #[test]
    fn bad_shapes_and_values_are_refused() {
        let g = geometry(4);
        let ok = Array4::<f32>::zeros((1, 1, 4, 4));
        let desc = Array4::<f32>::zeros((1, 2, 4, 4));
        let wrong = Array4::<f32>::zeros((1, 1, 4, 5));
        assert!(postprocess(wrong.view(), ok.view(), desc.view(), 2, g, None).is_err());
        assert!(postprocess(ok.view(), ok.view(), wrong.view(), 2, g, None).is_err());
        assert!(postprocess(ok.view(), ok.view(), desc.view(), 0, g, None).is_err());
        let mut nan = ok.clone();
        nan[[0, 0, 1, 1]] = f32::NAN;
        assert!(postprocess(nan.view(), ok.view(), desc.view(), 2, g, None).is_err());
    }
}
