//! ONNX Runtime discovery, model loading and contract checks (DESIGN.md sections 5 and 6).
//!
//! - [`runtime`]: finds `libonnxruntime` at run time (`ORT_DYLIB_PATH`, next to the
//!   executable, the project `.venv`, `python3`) and initialises it once per process.
//! - [`MaskModel`]: `scan` `[N, C, H, W]` -> `mask` `[N, C, H, W]` in [0, 1], C = 1 or 2.
//! - [`KeypointModel`]: `scan` `[N, 1, H, W]` -> [`KeypointMaps`] (`locations`, `scores`,
//!   `descriptors`), the raw network outputs.
//! - [`ModelMetadata`] / [`Expectation`]: the model's `metadata_props` and what the caller
//!   needs; a model that does not fit is refused with every difference listed.
//! - [`test_models`]: tiny models with known outputs for tests.
//!
//! All geometry (softmax, sampling, matching) lives in the caller; this crate only runs the
//! network and guards its contract.

mod error;
mod keypoints;
mod mask;
mod metadata;
mod model;
pub mod runtime;
pub mod test_models;

pub use error::{NnError, Result};
pub use keypoints::{KeypointMaps, KeypointModel, KEYPOINT_OUTPUTS};
pub use mask::{MaskModel, MASK_OUTPUT};
pub use metadata::{Expectation, GatedImage, ModelKind, ModelMetadata, Representation};
pub use model::{LoadOptions, INPUT_NAME};
pub use runtime::ensure_onnxruntime;
