//! Learned keypoint models: `scan` `[N, 1, H, W]` -> `locations`, `scores` (logits,
//! `[N, 1, H, W]`) and `descriptors` (`[N, D, H, W]`). Post-processing (cell softmax,
//! sampling, normalisation) belongs to radar-keypoints.

use std::path::Path;

use ndarray::{Array4, ArrayView4};

use crate::error::{NnError, Result};
use crate::metadata::{ModelKind, ModelMetadata};
use crate::model::{fixed, LoadOptions, OnnxModel};

/// Output names of a keypoint model, in the order of [`KeypointMaps`] (DESIGN.md section 5).
pub const KEYPOINT_OUTPUTS: [&str; 3] = ["locations", "scores", "descriptors"];

/// The raw outputs of a keypoint model for one batch.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointMaps {
    /// Keypoint location logits `[N, 1, H, W]` (per-cell spatial softmax is the caller's).
    pub locations: Array4<f32>,
    /// Keypoint score logits `[N, 1, H, W]` (sigmoid is the caller's).
    pub scores: Array4<f32>,
    /// Dense descriptors `[N, D, H, W]`, not normalised.
    pub descriptors: Array4<f32>,
}

/// A loaded keypoint model, checked against the contract. Safe to share between threads;
/// runs are serialised internally.
#[derive(Debug)]
pub struct KeypointModel {
    model: OnnxModel,
    cell_px: usize,
    descriptor_dim: usize,
}

impl KeypointModel {
    /// Loads a keypoint model with the contract checks only (see [`KeypointModel::load_with`]).
    ///
    /// # Errors
    /// See [`KeypointModel::load_with`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::load_with(path, &LoadOptions::default())
    }

    /// Loads a keypoint model: finds ONNX Runtime, checks `radar_slam.kind = keypoints`, the
    /// metadata (including `cell_px`, `descriptor_dim`), the `scan` input (f32
    /// `[N, 1, H, W]`), the three outputs (rank 4; `descriptors` with D = `descriptor_dim`
    /// channels) and `options.expect`.
    ///
    /// # Errors
    /// As [`crate::MaskModel::load_with`].
    pub fn load_with(path: impl AsRef<Path>, options: &LoadOptions) -> Result<Self> {
        let model = OnnxModel::open(path.as_ref(), ModelKind::Keypoints, options)?;
        let input = model.input_shape();
        if fixed(input[1]) != Some(1) {
            return Err(model.contract_error(format!(
                "`scan` has shape {input:?}, expected one channel [N, 1, H, W]"
            )));
        }
        let meta = model.metadata();
        let (cell_px, descriptor_dim) = match (meta.cell_px, meta.descriptor_dim) {
            (Some(c), Some(d)) => (c, d),
            (c, _) => {
                let key = if c.is_none() {
                    "cell_px"
                } else {
                    "descriptor_dim"
                };
                return Err(NnError::Metadata {
                    path: model.path().to_path_buf(),
                    reason: format!("missing key `{key}` (required for keypoint models)"),
                });
            }
        };
        for (name, channels) in KEYPOINT_OUTPUTS.iter().zip([1, 1, descriptor_dim]) {
            let shape = model.output_shape(name)?;
            let spatial_ok = shape[2..]
                .iter()
                .zip(&input[2..])
                .all(|(&o, &i)| o < 0 || i < 0 || o == i);
            if fixed(shape[1]).is_some_and(|c| c != channels) || !spatial_ok {
                return Err(model.contract_error(format!(
                    "`{name}` has shape {shape:?}, expected [N, {channels}, H, W] with the input's H, W \
                     (input {input:?}, descriptor_dim = {descriptor_dim})"
                )));
            }
        }
        model.check(1, &options.expect)?;
        Ok(Self {
            model,
            cell_px,
            descriptor_dim,
        })
    }

    /// The model's metadata.
    pub fn metadata(&self) -> &ModelMetadata {
        self.model.metadata()
    }

    /// Keypoint cell size in pixels (one keypoint per cell).
    pub fn cell_px(&self) -> usize {
        self.cell_px
    }

    /// Descriptor length D.
    pub fn descriptor_dim(&self) -> usize {
        self.descriptor_dim
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        self.model.path()
    }

    /// Runs the model on `scan` `[N, 1, H, W]` (Cartesian power in [0, 1] on the model's grid).
    ///
    /// # Errors
    /// [`NnError::Input`] when the shape does not fit; [`NnError::Inference`] when ONNX
    /// Runtime fails or an output has another shape than the contract says.
    pub fn run<'a>(&self, scan: impl Into<ArrayView4<'a, f32>>) -> Result<KeypointMaps> {
        let scan = scan.into();
        let (n, h, w) = (scan.shape()[0], scan.shape()[2], scan.shape()[3]);
        let [locations, scores, descriptors] = self.model.run(scan, KEYPOINT_OUTPUTS)?;
        for ((name, array), channels) in KEYPOINT_OUTPUTS
            .iter()
            .zip([&locations, &scores, &descriptors])
            .zip([1, 1, self.descriptor_dim])
        {
            if array.shape() != [n, channels, h, w] {
                return Err(NnError::Inference {
                    path: self.path().to_path_buf(),
                    reason: format!(
                        "`{name}` has shape {:?}, expected {:?}",
                        array.shape(),
                        [n, channels, h, w]
                    ),
                });
            }
        }
        Ok(KeypointMaps {
            locations,
            scores,
            descriptors,
        })
    }
}
