//! What mask and keypoint models share: opening a session, reading and checking metadata and
//! the `scan` input, and running one batch.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ndarray::{Array4, ArrayView4, Ix4};
use ort::session::Session;
use ort::value::{Outlet, TensorElementType, TensorRef, ValueType};

use crate::error::{NnError, Result};
use crate::metadata::{Expectation, ModelKind, ModelMetadata, Representation};
use crate::runtime;

/// The name of every model's input (DESIGN.md section 5).
pub const INPUT_NAME: &str = "scan";

/// How to load a model.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadOptions {
    /// Properties the model must have; checked after loading. Default: no check beyond the
    /// contract.
    pub expect: Expectation,
    /// ONNX Runtime threads used inside one inference; 0 (the default) leaves ONNX
    /// Runtime's own choice (one per core).
    pub intra_threads: usize,
}

/// A dimension of a declared tensor shape: fixed, or dynamic (`-1` in ONNX Runtime).
pub(crate) fn fixed(dim: i64) -> Option<usize> {
    usize::try_from(dim).ok()
}

/// A loaded, contract-checked ONNX model.
pub(crate) struct OnnxModel {
    path: PathBuf,
    session: Mutex<Session>,
    metadata: ModelMetadata,
    /// Declared `[N, C, H, W]` of `scan`, `-1` where dynamic.
    input_shape: [i64; 4],
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel")
            .field("path", &self.path)
            .field("metadata", &self.metadata)
            .field("input_shape", &self.input_shape)
            .finish_non_exhaustive()
    }
}

/// The declared shape of a rank-4 f32 tensor, or why it is not one.
fn rank4_f32(outlet: &Outlet) -> std::result::Result<[i64; 4], String> {
    match outlet.dtype() {
        ValueType::Tensor { ty, shape, .. } => {
            if *ty != TensorElementType::Float32 {
                return Err(format!("`{}` is {ty}, expected f32", outlet.name()));
            }
            <[i64; 4]>::try_from(&shape[..]).map_err(|_| {
                format!(
                    "`{}` has shape {:?}, expected rank 4 [N, C, H, W]",
                    outlet.name(),
                    &shape[..]
                )
            })
        }
        other => Err(format!(
            "`{}` is {other:?}, expected an f32 tensor",
            outlet.name()
        )),
    }
}

impl OnnxModel {
    /// Opens `path`, parses its metadata, checks its kind, its `scan` input and the
    /// caller's expectations (`channels` is checked by the caller, who knows the kind).
    pub(crate) fn open(path: &Path, kind: ModelKind, options: &LoadOptions) -> Result<Self> {
        let environment = runtime::environment()?;
        let path = path.to_path_buf();
        let load_error = |reason: String| NnError::ModelLoad {
            path: path.clone(),
            reason,
        };
        if !path.is_file() {
            return Err(load_error("no such file".into()));
        }
        let mut builder = Session::builder(environment).map_err(|e| load_error(e.to_string()))?;
        if options.intra_threads > 0 {
            builder = builder
                .with_intra_threads(options.intra_threads)
                .map_err(|e| load_error(e.to_string()))?;
        }
        let session = builder
            .commit_from_file(&path)
            .map_err(|e| load_error(e.to_string()))?;
        let metadata = {
            let props = session.metadata().map_err(|e| load_error(e.to_string()))?;
            ModelMetadata::parse(|key| props.custom(key)).map_err(|reason| NnError::Metadata {
                path: path.clone(),
                reason,
            })?
        };
        if metadata.kind != kind {
            return Err(NnError::Mismatch {
                path,
                differences: vec![format!(
                    "kind: model is a {} model, expected a {kind} model",
                    metadata.kind
                )],
            });
        }
        let contract = |reason: String| NnError::Contract {
            path: path.clone(),
            reason,
        };
        let inputs = session.inputs();
        if inputs.len() != 1 || inputs[0].name() != INPUT_NAME {
            let names: Vec<_> = inputs.iter().map(Outlet::name).collect();
            return Err(contract(format!(
                "inputs are {names:?}, expected exactly one named `{INPUT_NAME}`"
            )));
        }
        let input_shape = rank4_f32(&inputs[0]).map_err(contract)?;
        let (h, w) = (fixed(input_shape[2]), fixed(input_shape[3]));
        let width = metadata.width_px;
        let spatial_ok = match metadata.representation {
            Representation::Cartesian => {
                h.is_none_or(|h| h == width) && w.is_none_or(|w| w == width)
            }
            Representation::Polar => w.is_none_or(|w| w == width),
        };
        if !spatial_ok {
            return Err(contract(format!(
                "`{INPUT_NAME}` has shape {input_shape:?} but the metadata says {} width_px = {width}",
                metadata.representation
            )));
        }
        let model = Self {
            session: Mutex::new(session),
            metadata,
            input_shape,
            path,
        };
        Ok(model)
    }

    /// Checks the caller's expectations, given the model's input channel count.
    pub(crate) fn check(&self, channels: usize, expect: &Expectation) -> Result<()> {
        let differences = self.metadata.differences(channels, expect);
        if differences.is_empty() {
            Ok(())
        } else {
            Err(NnError::Mismatch {
                path: self.path.clone(),
                differences,
            })
        }
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    pub(crate) fn metadata(&self) -> &ModelMetadata {
        &self.metadata
    }

    pub(crate) fn input_shape(&self) -> [i64; 4] {
        self.input_shape
    }

    pub(crate) fn contract_error(&self, reason: String) -> NnError {
        NnError::Contract {
            path: self.path.clone(),
            reason,
        }
    }

    /// The declared shape of output `name`, or a contract error listing the outputs there are.
    pub(crate) fn output_shape(&self, name: &str) -> Result<[i64; 4]> {
        let session = self.session.lock().unwrap_or_else(|p| p.into_inner());
        let outputs = session.outputs();
        match outputs.iter().find(|o| o.name() == name) {
            Some(outlet) => rank4_f32(outlet).map_err(|r| self.contract_error(r)),
            None => {
                let names: Vec<_> = outputs.iter().map(Outlet::name).collect();
                Err(self
                    .contract_error(format!("no output named `{name}` (outputs are {names:?})")))
            }
        }
    }

    /// Checks `scan` against the declared input and the metadata grid.
    fn check_input(&self, scan: &ArrayView4<'_, f32>) -> Result<()> {
        let shape = scan.shape();
        let bad = |reason: String| NnError::Input {
            path: self.path.clone(),
            reason,
        };
        if shape.contains(&0) {
            return Err(bad(format!("`{INPUT_NAME}` {shape:?} is empty")));
        }
        for (axis, (&got, &declared)) in shape.iter().zip(&self.input_shape).enumerate() {
            if let Some(want) = fixed(declared).filter(|&want| want != got) {
                return Err(bad(format!(
                    "`{INPUT_NAME}` has shape {shape:?}, the model takes {:?} (axis {axis}: {got} != {want})",
                    self.input_shape
                )));
            }
        }
        let width = self.metadata.width_px;
        let fits = match self.metadata.representation {
            Representation::Cartesian => shape[2] == width && shape[3] == width,
            Representation::Polar => shape[3] == width,
        };
        if !fits {
            return Err(bad(format!(
                "`{INPUT_NAME}` has shape {shape:?}, the model's {} grid is {width} px wide",
                self.metadata.representation
            )));
        }
        Ok(())
    }

    /// Runs one batch and returns the named outputs, each checked to be rank 4 with batch N.
    pub(crate) fn run<const K: usize>(
        &self,
        scan: ArrayView4<'_, f32>,
        names: [&str; K],
    ) -> Result<[Array4<f32>; K]> {
        self.check_input(&scan)?;
        let failed = |reason: String| NnError::Inference {
            path: self.path.clone(),
            reason,
        };
        let contiguous = scan.as_standard_layout();
        let tensor = TensorRef::from_array_view(&contiguous).map_err(|e| failed(e.to_string()))?;
        let mut session = self.session.lock().unwrap_or_else(|p| p.into_inner());
        let outputs = session
            .run(ort::inputs![tensor])
            .map_err(|e| failed(e.to_string()))?;
        names
            .iter()
            .map(|&name| {
                let value = outputs
                    .get(name)
                    .ok_or_else(|| failed(format!("no output `{name}`")))?;
                let array = value
                    .try_extract_array::<f32>()
                    .map_err(|e| failed(format!("`{name}`: {e}")))?;
                let array = array
                    .into_dimensionality::<Ix4>()
                    .map_err(|_| failed(format!("`{name}` is not rank 4")))?;
                if array.shape()[0] != scan.shape()[0] {
                    return Err(failed(format!(
                        "`{name}` has batch {}, input has {}",
                        array.shape()[0],
                        scan.shape()[0]
                    )));
                }
                Ok(array.to_owned())
            })
            .collect::<Result<Vec<_>>>()?
            .try_into()
            .map_err(|_| failed("wrong number of outputs".into()))
    }
}
