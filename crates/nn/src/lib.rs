//! ONNX Runtime discovery, model loading and contract checks
