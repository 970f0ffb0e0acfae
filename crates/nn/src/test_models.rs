//! Tiny ONNX models with known outputs, for tests here and in the crates that use radar-nn.
//!
//! They are built by `scripts/make_test_models.py` (Python `onnx` helper API, run with the
//! project's `.venv/bin/python`); its docstring lists every model and its exact formula, e.g.
//! `mask_single.onnx` computes `sigmoid(4 x - 2)` and `keypoints.onnx` gives
//! `locations = 2 x`, `scores = x - 0.5`, `descriptors[d] = (d + 1) x - 0.1 d`.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The grid the test models are built for.
#[derive(Debug, Clone, PartialEq)]
pub struct TestModelSpec {
    /// Grid width W in pixels (inputs are `[N, C, W, W]`). Default 16.
    pub width_px: usize,
    /// Grid resolution in m/px written into the metadata. Default 0.4.
    pub resolution_m: f64,
    /// Keypoint descriptor length D. Default 8.
    pub descriptor_dim: usize,
    /// Keypoint cell size in pixels. Default 4.
    pub cell_px: usize,
}

impl Default for TestModelSpec {
    fn default() -> Self {
        Self {
            width_px: 16,
            resolution_m: 0.4,
            descriptor_dim: 8,
            cell_px: 4,
        }
    }
}

/// The workspace root (where `scripts/` and `.venv/` are).
fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The generator script, `scripts/make_test_models.py`.
pub fn script() -> PathBuf {
    workspace_root().join("scripts/make_test_models.py")
}

/// The project's Python (`.venv/bin/python`), if `scripts/setup-python.sh` has made it.
pub fn python() -> Option<PathBuf> {
    let root = workspace_root();
    [".venv/bin/python", ".venv/Scripts/python.exe"]
        .iter()
        .map(|p| root.join(p))
        .find(|p| p.is_file())
}

/// Builds every test model into `dir` (plus `models.json`).
///
/// # Errors
/// Why it could not: no `.venv`, no `onnx` package, or the script failed (its stderr).
pub fn build(dir: &Path, spec: &TestModelSpec) -> Result<(), String> {
    let python = python().ok_or_else(|| {
        format!(
            "no Python environment at {}/.venv (run scripts/setup-python.sh)",
            workspace_root().display()
        )
    })?;
    let output = Command::new(&python)
        .arg(script())
        .arg(dir)
        .args(["--width", &spec.width_px.to_string()])
        .args(["--resolution", &spec.resolution_m.to_string()])
        .args(["--descriptor-dim", &spec.descriptor_dim.to_string()])
        .args(["--cell-px", &spec.cell_px.to_string()])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if output.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{} failed: {}",
            script().display(),
            String::from_utf8_lossy(&output.stderr).trim()
        ))
    }
}

/// Builds the test models into `dir` and checks that ONNX Runtime loads; returns `dir`, or
/// `None` after printing `skipped: ...` when Python, `onnx` or the runtime is missing.
///
/// # Panics
/// When something is missing and `RADAR_SLAM_REQUIRE_REAL_DATA=1` (CI), where a skip
/// would hide a broken environment.
pub fn build_or_skip(dir: &Path, spec: &TestModelSpec) -> Option<PathBuf> {
    let ready = build(dir, spec).and_then(|()| {
        crate::runtime::ensure_onnxruntime()
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    match ready {
        Ok(()) => Some(dir.to_path_buf()),
        Err(why) if std::env::var("RADAR_SLAM_REQUIRE_REAL_DATA").as_deref() == Ok("1") => {
            panic!("test models required (RADAR_SLAM_REQUIRE_REAL_DATA=1): {why}")
        }
        Err(why) => {
            eprintln!("skipped: {why}");
            None
        }
    }
}
