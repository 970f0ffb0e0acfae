//! Learned masks: an ONNX mask model (DESIGN.md section 5, via `radar-nn`) applied to the
//! Cartesian image before matching.

use std::path::Path;

use ndarray::{s, Array2, Array4};
use radar_nn::{Expectation, LoadOptions, MaskModel, Representation};

use crate::error::OdomError;
use crate::mask::ImageMask;

/// A single-input Cartesian mask model: `image *= model(image)`.
pub struct LearnedMask {
    model: MaskModel,
    input: Array4<f32>,
}

impl LearnedMask {
    /// Loads `path` and checks that it is a single-input Cartesian mask model on the
    /// matcher's grid (`resolution_m`, `width_px`); the error says what differs. ONNX
    /// Runtime is located as `radar_nn::ensure_onnxruntime` describes.
    pub fn load(path: &Path, resolution_m: f64, width_px: usize) -> Result<Self, OdomError> {
        let options = LoadOptions {
            expect: Expectation {
                resolution_m: Some(resolution_m),
                width_px: Some(width_px),
                representation: Some(Representation::Cartesian),
                ..Default::default()
            },
            ..Default::default()
        };
        let model =
            MaskModel::load_with(path, &options).map_err(|e| OdomError::Mask(e.to_string()))?;
        if model.channels() != 1 {
            return Err(OdomError::Unsupported(format!(
                "{}: dual-input (C = {}) mask models are not supported by the dense odometry; \
                 export a single-input model",
                path.display(),
                model.channels()
            )));
        }
        Ok(Self {
            model,
            input: Array4::zeros((1, 1, width_px, width_px)),
        })
    }
}

impl ImageMask for LearnedMask {
    fn apply(&mut self, image: &mut Array2<f32>) -> Result<(), OdomError> {
        let (h, w) = image.dim();
        if self.input.shape()[2..] != [h, w] {
            return Err(OdomError::InvalidInput(format!(
                "image {h} x {w} does not fit the mask model's {:?}",
                &self.input.shape()[2..]
            )));
        }
        self.input
            .slice_mut(s![0, 0, .., ..])
            .zip_mut_with(image, |d, &v| *d = v.clamp(0.0, 1.0));
        let mask = self
            .model
            .run(&self.input)
            .map_err(|e| OdomError::Mask(e.to_string()))?;
        image.zip_mut_with(&mask.slice(s![0, 0, .., ..]), |v, &m| *v *= m);
        Ok(())
    }
}
