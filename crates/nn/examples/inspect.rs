//! Loads an ONNX model the way radar-slam does and prints its metadata, or exactly why it
//! does not fit the contract (DESIGN.md section 5).
//!
//! ```text
//! cargo run -p radar-nn --example inspect -- models/<name>.onnx
//! ```

use radar_nn::{KeypointModel, MaskModel, NnError};

fn main() -> std::process::ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: inspect <model.onnx>");
        return std::process::ExitCode::FAILURE;
    };
    match radar_nn::ensure_onnxruntime() {
        Ok(library) => println!("ONNX Runtime: {}", library.display()),
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::FAILURE;
        }
    }
    // Try as a mask model; a kind mismatch means it may be a keypoint model.
    let described = match MaskModel::load(&path) {
        Ok(m) => Ok(format!(
            "mask model, {} channel(s)\n{:#?}",
            m.channels(),
            m.metadata()
        )),
        Err(NnError::Mismatch { differences, .. })
            if differences.iter().any(|d| d.starts_with("kind:")) =>
        {
            KeypointModel::load(&path).map(|m| {
                format!(
                    "keypoint model, cell {} px, descriptor {}\n{:#?}",
                    m.cell_px(),
                    m.descriptor_dim(),
                    m.metadata()
                )
            })
        }
        Err(e) => Err(e),
    };
    match described {
        Ok(text) => {
            println!("{text}");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
