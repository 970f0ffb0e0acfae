//! Typed errors of radar-nn. Every model error names the model file.

use std::path::PathBuf;

/// Everything that can go wrong finding ONNX Runtime, loading a model or running it.
#[derive(Debug, Clone, thiserror::Error)]
pub enum NnError {
    /// No ONNX Runtime library was found in any of the places searched.
    #[error(
        "ONNX Runtime not found (searched: {}). Install it with `scripts/setup-python.sh` \
         (creates .venv with the onnxruntime wheel), or `pip install onnxruntime`, or set \
         ORT_DYLIB_PATH to the full path of libonnxruntime.so",
        searched.join("; ")
    )]
    RuntimeNotFound {
        /// The places looked at, in order, each with why it did not give a library.
        searched: Vec<String>,
    },
    /// A library was found but could not be loaded or initialised.
    #[error("could not initialise ONNX Runtime from {}: {reason}", path.display())]
    RuntimeLoad {
        /// The library file.
        path: PathBuf,
        /// What ONNX Runtime or the loader said.
        reason: String,
    },
    /// ONNX Runtime could not open or parse the model file.
    #[error("{}: cannot load ONNX model: {reason}", path.display())]
    ModelLoad {
        /// The model file.
        path: PathBuf,
        /// What ONNX Runtime said.
        reason: String,
    },
    /// The model's `metadata_props` are missing a key or hold a value that does not parse.
    #[error("{}: bad model metadata: {reason}", path.display())]
    Metadata {
        /// The model file.
        path: PathBuf,
        /// Which key and what is wrong with it.
        reason: String,
    },
    /// The model's metadata disagrees with what the caller expects.
    #[error("{}: model does not fit: {}", path.display(), differences.join("; "))]
    Mismatch {
        /// The model file.
        path: PathBuf,
        /// One line per differing property: `name: model has X, expected Y`.
        differences: Vec<String>,
    },
    /// The model's inputs or outputs break the DESIGN.md section 5 contract.
    #[error("{}: model breaks the radar-slam ONNX contract: {reason}", path.display())]
    Contract {
        /// The model file.
        path: PathBuf,
        /// Which input/output and how it differs from the contract.
        reason: String,
    },
    /// The array passed to `run` does not fit the model.
    #[error("{}: bad input: {reason}", path.display())]
    Input {
        /// The model file.
        path: PathBuf,
        /// How the input differs from what the model takes.
        reason: String,
    },
    /// ONNX Runtime failed while running the model, or it returned outputs that break the contract.
    #[error("{}: inference failed: {reason}", path.display())]
    Inference {
        /// The model file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// Result with [`NnError`].
pub type Result<T, E = NnError> = std::result::Result<T, E>;
