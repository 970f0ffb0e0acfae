//! The trained models shipped in `models/` load through radar-nn and give, on a real Oxford
//! scan, the mask the training code gives (`models/<name>.reference.json`, written by
//! `python -m radar_slam_train reference`; its input is radar-io's SDK Cartesian image of
//! the scan on the model's grid, its values ONNX Runtime's output sampled every `stride` px).

use std::path::{Path, PathBuf};

use ndarray::{Array4, Axis};
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::PolarScan;
use radar_nn::MaskModel;

/// Every `models/*.reference.json` with its model.
fn references() -> Vec<(PathBuf, PathBuf)> {
    let dir = radar_tests::workspace_root().join("models");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("models/ exists") {
        let path = entry.expect("models/ entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if let Some(stem) = name.strip_suffix(".reference.json") {
            out.push((dir.join(format!("{stem}.onnx")), path));
        }
    }
    out.sort();
    out
}

fn cartesian(scan: &Path, resolution_m: f64, width_px: usize) -> ndarray::Array2<f32> {
    let scan = PolarScan::read_png(scan).expect("real scan decodes");
    let config = CartesianConfig {
        resolution_m,
        width_px,
        interpolate_crossover: true,
    };
    CartesianGrid::for_scan(config, &scan)
        .expect("grid")
        .convert(&scan)
}

#[test]
fn shipped_mask_models_reproduce_the_training_code_on_a_real_scan() {
    let Some(tiny) = radar_tests::oxford_tiny() else {
        eprintln!("skipped: the real Oxford tiny sample is not available");
        return;
    };
    let refs = references();
    assert!(
        !refs.is_empty(),
        "models/ should ship at least one mask model with a reference"
    );
    for (model_path, ref_path) in refs {
        let text = std::fs::read_to_string(&ref_path).expect("reference readable");
        let r: serde_json::Value = serde_json::from_str(&text).expect("reference is JSON");
        let model = match MaskModel::load(&model_path) {
            Ok(m) => m,
            Err(radar_nn::NnError::RuntimeNotFound { .. }) => {
                eprintln!("skipped: no ONNX Runtime (scripts/setup-python.sh)");
                return;
            }
            Err(e) => panic!("{}: {e}", model_path.display()),
        };
        let meta = model.metadata();
        assert_eq!(meta.kind, radar_nn::ModelKind::Mask);
        let (res, w) = (meta.resolution_m, meta.width_px);
        let scans: Vec<&str> = r["scans"]
            .as_array()
            .expect("scans")
            .iter()
            .map(|s| s.as_str().expect("scan name"))
            .collect();
        assert_eq!(scans.len(), model.channels());
        let mut input = Array4::<f32>::zeros((1, model.channels(), w, w));
        for (c, name) in scans.iter().enumerate() {
            let img = cartesian(&tiny.join("radar").join(name), res, w);
            input
                .index_axis_mut(Axis(1), c)
                .index_axis_mut(Axis(0), 0)
                .assign(&img);
        }
        let mask = model.run(&input).expect("inference");
        let stride = r["stride"].as_u64().expect("stride") as usize;
        let samples = r["samples"].as_array().expect("samples");
        let mut max_diff = 0f32;
        let mut n = 0;
        for (c, plane) in samples.iter().enumerate() {
            for (a, row) in plane.as_array().expect("rows").iter().enumerate() {
                for (b, v) in row.as_array().expect("cols").iter().enumerate() {
                    let want = v.as_f64().expect("value") as f32;
                    let got = mask[[0, c, a * stride, b * stride]];
                    max_diff = max_diff.max((got - want).abs());
                    n += 1;
                }
            }
            let mean = mask.index_axis(Axis(1), c).mean().expect("mean");
            let want = r["mean"][c].as_f64().expect("mean") as f32;
            assert!(
                (mean - want).abs() < 1e-4,
                "{}: mean mask {mean} vs training code {want}",
                model_path.display()
            );
        }
        assert!(n > 100, "{}: only {n} reference values", ref_path.display());
        assert!(
            max_diff < 1e-4,
            "{}: mask differs from the training code's by {max_diff}",
            model_path.display()
        );
        // a trained mask is not constant: it keeps some returns and drops others
        let plane = mask.index_axis(Axis(0), 0);
        let (lo, hi) = plane
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        assert!(
            hi - lo > 0.2,
            "{}: mask range {lo}..{hi}",
            model_path.display()
        );
    }
}
