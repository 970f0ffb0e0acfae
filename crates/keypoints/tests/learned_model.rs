//! The learned front end end-to-end through ONNX Runtime with the tiny known-answer model of
//! `scripts/make_test_models.py`: `locations = 2 x`, `scores = x - 0.5`,
//! `descriptors[d] = (d + 1) x - 0.1 d` on a 16 x 16 grid at 0.4 m, cells of 4 px, D = 8.

use ndarray::Array2;
use radar_keypoints::{max_pooled_embedding, LearnedDetector};
use radar_nn::test_models::{build_or_skip, TestModelSpec};

#[test]
fn learned_detector_gives_the_known_softmax_keypoints() {
    let dir = tempfile::tempdir().unwrap();
    let spec = TestModelSpec::default();
    let Some(models) = build_or_skip(dir.path(), &spec) else {
        return;
    };
    let det = LearnedDetector::load(models.join("keypoints.onnx"), None).unwrap();
    assert_eq!(det.geometry().width_px, 16);
    assert!((det.geometry().resolution_m - 0.4).abs() < 1e-12);
    // One bright pixel per 4 x 4 cell, at (row, col) offset (1, 2) inside the cell.
    let mut img = Array2::<f32>::zeros((16, 16));
    for ci in 0..4 {
        for cj in 0..4 {
            img[[4 * ci + 1, 4 * cj + 2]] = 1.0;
        }
    }
    let frame = det.process(&img).unwrap();
    let kp = frame.keypoints();
    assert_eq!(kp.len(), 16, "one keypoint per cell");
    // Softmax of logits 2 (peak) and 0 (15 others) inside a cell.
    let e2 = 2f64.exp();
    let z = e2 + 15.0;
    let sum_rows: f64 = (0..4).map(|i| 4.0 * i as f64).sum::<f64>(); // each row index 4 times
    let u = (e2 * 1.0 + (sum_rows - 1.0)) / z;
    let v = (e2 * 2.0 + (sum_rows - 2.0)) / z;
    for (k, &(pu, pv)) in kp.pixels.iter().enumerate() {
        let (ci, cj) = (k / 4, k % 4);
        assert!(
            (pu - (4 * ci) as f64 - u).abs() < 1e-5,
            "cell {k}: row {pu} vs {u}"
        );
        assert!(
            (pv - (4 * cj) as f64 - v).abs() < 1e-5,
            "cell {k}: col {pv} vs {v}"
        );
        // Scores: sigmoid(x - 0.5) between sigmoid(-0.5) and sigmoid(0.5).
        let s = kp.scores[k];
        assert!(s > 0.3775 && s < 0.6225, "score {s}");
        let norm: f32 = kp.descriptor(k).iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5);
    }
    // Dense descriptor at a bright pixel: (d + 1) - 0.1 d, normalised.
    let mut want: Vec<f32> = (0..8).map(|d| (d as f32 + 1.0) - 0.1 * d as f32).collect();
    let n: f32 = want.iter().map(|x| x * x).sum::<f32>().sqrt();
    want.iter_mut().for_each(|x| *x /= n);
    let got = frame.descriptor_at(1, 2);
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-5, "{got:?} vs {want:?}");
    }
    let emb = max_pooled_embedding(&frame);
    assert_eq!(emb.len(), 8);
    assert!((emb.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-5);
}

#[test]
fn a_mask_model_is_refused_as_a_keypoint_model() {
    let dir = tempfile::tempdir().unwrap();
    let Some(models) = build_or_skip(dir.path(), &TestModelSpec::default()) else {
        return;
    };
    let err = LearnedDetector::load(models.join("mask_single.onnx"), None).unwrap_err();
    assert!(err.to_string().contains("keypoint model"), "{err}");
}
