//! Learned masks: an ONNX mask model (DESIGN.md section 5, via `radar-nn`) applied to the
//! Cartesian image before matching.

use std::path::Path;

use ndarray::{s, Array2, Array4};
use radar_nn::{Expectation, GatedImage, LoadOptions, MaskModel, Representation};

use crate::error::OdomError;
use crate::mask::{ClassicalMaskConfig, ImageMask};

/// A Cartesian mask model: single input (`image *= model(image)`) or dual input (the
/// matched pair `(earlier, later)` in channels 0 and 1, each multiplied by its output
/// channel). A model with `gates = classical` (DESIGN.md section 5) sees the power image and
/// its mask multiplies the classical k-strongest mask's image instead
/// ([`ImageMask::apply_gate`]).
pub struct LearnedMask {
    model: MaskModel,
    input: Array4<f32>,
}

impl LearnedMask {
    /// Loads `path` and checks that it is a single- or dual-input Cartesian mask model on the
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
        let channels = model.channels();
        Ok(Self {
            model,
            input: Array4::zeros((1, channels, width_px, width_px)),
        })
    }

    /// Copies `image` (clamped to `[0, 1]`) into input channel `c`, checking its size.
    fn load_channel(&mut self, c: usize, image: &Array2<f32>) -> Result<(), OdomError> {
        let (h, w) = image.dim();
        if self.input.shape()[2..] != [h, w] {
            return Err(OdomError::InvalidInput(format!(
                "image {h} x {w} does not fit the mask model's {:?}",
                &self.input.shape()[2..]
            )));
        }
        self.input
            .slice_mut(s![0, c, .., ..])
            .zip_mut_with(image, |d, &v| *d = v.clamp(0.0, 1.0));
        Ok(())
    }

    /// Runs the model on the loaded input and multiplies each image by its output channel.
    fn run_into(&mut self, images: &mut [&mut Array2<f32>]) -> Result<(), OdomError> {
        let mask = self
            .model
            .run(&self.input)
            .map_err(|e| OdomError::Mask(e.to_string()))?;
        for (c, image) in images.iter_mut().enumerate() {
            image.zip_mut_with(&mask.slice(s![0, c, .., ..]), |v, &m| *v *= m);
        }
        Ok(())
    }
}

impl ImageMask for LearnedMask {
    fn apply(&mut self, image: &mut Array2<f32>) -> Result<(), OdomError> {
        if self.inputs() != 1 {
            return Err(OdomError::InvalidInput(
                "a dual-input mask model masks a pair of scans, not one".into(),
            ));
        }
        self.load_channel(0, image)?;
        self.run_into(&mut [image])
    }

    fn inputs(&self) -> usize {
        self.input.shape()[1]
    }

    fn gates(&self) -> Option<ClassicalMaskConfig> {
        match self.model.metadata().gates {
            GatedImage::Raw => None,
            GatedImage::Classical {
                k_strongest,
                peak_window_bins,
            } => Some(ClassicalMaskConfig {
                k_strongest,
                peak_window_bins,
                ..ClassicalMaskConfig::default()
            }),
        }
    }

    fn apply_gate(
        &mut self,
        power: &Array2<f32>,
        image: &mut Array2<f32>,
    ) -> Result<(), OdomError> {
        if self.inputs() != 1 {
            return Err(OdomError::InvalidInput(
                "a dual-input mask model gates a pair of scans, not one".into(),
            ));
        }
        self.load_channel(0, power)?;
        self.run_into(&mut [image])
    }

    fn apply_pair(
        &mut self,
        earlier: &mut Array2<f32>,
        later: &mut Array2<f32>,
    ) -> Result<(), OdomError> {
        if self.inputs() == 1 {
            self.apply(earlier)?;
            return self.apply(later);
        }
        self.load_channel(0, earlier)?;
        self.load_channel(1, later)?;
        self.run_into(&mut [earlier, later])
    }
}
