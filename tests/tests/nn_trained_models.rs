//! The trained models shipped in `models/` load through radar-nn and give, on a real Oxford
//! scan, what the training code gives (`models/<name>.reference.json`, written by
//! `python -m radar_slam_train reference`; its input is radar-io's SDK Cartesian image of
//! the scan on the model's grid): a mask model its mask (ONNX Runtime's output sampled every
//! `stride` px); a keypoint model, through the Rust keypoint front end
//! (`radar_keypoints::LearnedDetector`), every cell's keypoint and score and the max-pooled
//! place embedding.

use std::path::{Path, PathBuf};

use ndarray::{Array4, Axis};
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::PolarScan;
use radar_keypoints::{max_pooled_embedding, LearnedDetector};
use radar_nn::MaskModel;

/// The `kind` of a reference file (`mask` when absent: the mask references predate it).
fn kind(r: &serde_json::Value) -> &str {
    r["kind"].as_str().unwrap_or("mask")
}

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
        slant_height_m: 0.0,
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
        if kind(&r) != "mask" {
            continue;
        }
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

#[test]
fn shipped_keypoint_models_reproduce_the_training_code_on_a_real_scan() {
    let Some(tiny) = radar_tests::oxford_tiny() else {
        eprintln!("skipped: the real Oxford tiny sample is not available");
        return;
    };
    let mut checked = 0;
    for (model_path, ref_path) in references() {
        let text = std::fs::read_to_string(&ref_path).expect("reference readable");
        let r: serde_json::Value = serde_json::from_str(&text).expect("reference is JSON");
        if kind(&r) != "keypoints" {
            continue;
        }
        // every cell's keypoint (no top-k), in row-major cell order, as the reference lists them
        let detector = match LearnedDetector::load(&model_path, None) {
            Ok(d) => d,
            Err(e) if e.to_string().contains("ONNX Runtime not found") => {
                eprintln!("skipped: no ONNX Runtime (scripts/setup-python.sh): {e}");
                return;
            }
            Err(e) => panic!("{}: {e}", model_path.display()),
        };
        let g = detector.geometry();
        let name = r["scans"][0].as_str().expect("scan name");
        let image = cartesian(&tiny.join("radar").join(name), g.resolution_m, g.width_px);
        let frame = detector.process(&image).expect("keypoint front end");
        let kp = frame.keypoints();
        let want = r["keypoints"].as_array().expect("keypoints");
        assert_eq!(
            kp.len(),
            want.len(),
            "{}: one keypoint per cell",
            model_path.display()
        );
        let (mut d_px, mut d_score) = (0f64, 0f32);
        for (k, w) in want.iter().enumerate() {
            let w = w.as_array().expect("[row, col, score]");
            let (u, v, s) = (
                w[0].as_f64().expect("row"),
                w[1].as_f64().expect("col"),
                w[2].as_f64().expect("score") as f32,
            );
            d_px = d_px.max((kp.pixels[k].0 - u).abs().max((kp.pixels[k].1 - v).abs()));
            d_score = d_score.max((kp.scores[k] - s).abs());
        }
        assert!(
            d_px < 1e-3 && d_score < 1e-4,
            "{}: keypoints differ from the training code's by {d_px} px, scores by {d_score}",
            model_path.display()
        );
        let emb = max_pooled_embedding(&frame);
        let want_emb = r["embedding"].as_array().expect("embedding");
        assert_eq!(emb.len(), want_emb.len());
        let d_emb = emb
            .iter()
            .zip(want_emb)
            .map(|(a, b)| (a - b.as_f64().expect("value") as f32).abs())
            .fold(0f32, f32::max);
        assert!(
            d_emb < 1e-4,
            "{}: embedding differs by {d_emb}",
            model_path.display()
        );
        // a trained score head ranks keypoints: the scores are not all alike
        let (lo, hi) = kp
            .scores
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), &s| (l.min(s), h.max(s)));
        assert!(
            hi - lo > 0.05,
            "{}: scores {lo}..{hi}",
            model_path.display()
        );
        checked += 1;
    }
    assert!(
        checked > 0,
        "models/ should ship a keypoint model with a reference"
    );
}
