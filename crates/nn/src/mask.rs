//! Learned mask models: `scan` `[N, C, H, W]` -> `mask` `[N, C, H, W]` in [0, 1].

use std::path::Path;

use ndarray::{Array4, ArrayView4};

use crate::error::{NnError, Result};
use crate::metadata::{ModelKind, ModelMetadata};
use crate::model::{fixed, LoadOptions, OnnxModel};

/// The mask model's output name (DESIGN.md section 5).
pub const MASK_OUTPUT: &str = "mask";

/// A loaded mask model (single input C = 1, or dual C = 2: earlier, later scan), checked
/// against the contract. Safe to share between threads; runs are serialised internally.
///
/// ```no_run
/// # fn main() -> Result<(), radar_nn::NnError> {
/// let model = radar_nn::MaskModel::load("models/mask.onnx")?;
/// let w = model.metadata().width_px;
/// let scan = ndarray::Array4::<f32>::zeros((1, model.channels(), w, w));
/// let mask = model.run(&scan)?; // [1, C, w, w], values in [0, 1]
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct MaskModel {
    model: OnnxModel,
    channels: usize,
}

impl MaskModel {
    /// Loads a mask model with the contract checks only (see [`MaskModel::load_with`]).
    ///
    /// # Errors
    /// See [`MaskModel::load_with`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::load_with(path, &LoadOptions::default())
    }

    /// Loads a mask model: finds ONNX Runtime, checks `radar_slam.kind = mask`, the
    /// metadata, the `scan` input (f32 `[N, C, H, W]`, C fixed at 1 or 2, H/W matching
    /// `width_px`), the `mask` output (same shape as the input) and `options.expect`.
    ///
    /// # Errors
    /// [`NnError::RuntimeNotFound`]/[`NnError::RuntimeLoad`] without a usable runtime;
    /// [`NnError::ModelLoad`], [`NnError::Metadata`], [`NnError::Contract`] or
    /// [`NnError::Mismatch`] (every difference listed) for a model that does not fit.
    pub fn load_with(path: impl AsRef<Path>, options: &LoadOptions) -> Result<Self> {
        let model = OnnxModel::open(path.as_ref(), ModelKind::Mask, options)?;
        let input = model.input_shape();
        let channels = match fixed(input[1]) {
            Some(c @ (1 | 2)) => c,
            _ => {
                return Err(model.contract_error(format!(
                    "`scan` has shape {input:?}: channels must be fixed at 1 (single) or 2 (dual)"
                )))
            }
        };
        let output = model.output_shape(MASK_OUTPUT)?;
        let compatible = output
            .iter()
            .zip(&input)
            .all(|(&o, &i)| o < 0 || i < 0 || o == i);
        if !compatible {
            return Err(model.contract_error(format!(
                "`{MASK_OUTPUT}` has shape {output:?}, expected the input's {input:?}"
            )));
        }
        model.check(channels, &options.expect)?;
        Ok(Self { model, channels })
    }

    /// The model's metadata.
    pub fn metadata(&self) -> &ModelMetadata {
        self.model.metadata()
    }

    /// Input channels: 1 (single scan) or 2 (dual: channel 0 earlier, channel 1 later).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        self.model.path()
    }

    /// Runs the model on `scan` `[N, C, H, W]` (Cartesian power in [0, 1] on the model's
    /// grid) and returns `mask` `[N, C, H, W]`. Takes an `ArrayView4`, `&ArrayView4` or
    /// `&Array4`; any memory layout.
    ///
    /// # Errors
    /// [`NnError::Input`] when the shape does not fit the model; [`NnError::Inference`] when
    /// ONNX Runtime fails or returns a `mask` of another shape.
    pub fn run<'a>(&self, scan: impl Into<ArrayView4<'a, f32>>) -> Result<Array4<f32>> {
        let scan = scan.into();
        let shape = scan.shape().to_vec();
        let [mask] = self.model.run(scan, [MASK_OUTPUT])?;
        if mask.shape() != shape.as_slice() {
            return Err(NnError::Inference {
                path: self.path().to_path_buf(),
                reason: format!(
                    "`{MASK_OUTPUT}` has shape {:?}, input {shape:?}",
                    mask.shape()
                ),
            });
        }
        Ok(mask)
    }
}
