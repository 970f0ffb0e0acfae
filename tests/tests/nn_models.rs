//! radar-nn against tiny ONNX models with known outputs (scripts/make_test_models.py):
//! numerical outputs, and the errors for models that do not fit.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ndarray::{Array4, Axis};
use radar_nn::test_models::{build_or_skip, TestModelSpec};
use radar_nn::{
    Expectation, KeypointModel, LoadOptions, MaskModel, ModelKind, NnError, Representation,
};

const W: usize = 16;

/// The models, built once per test binary into a temp dir (None: skipped, reason printed).
fn models() -> Option<&'static Path> {
    static DIR: OnceLock<Option<(tempfile::TempDir, PathBuf)>> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let spec = TestModelSpec {
            width_px: W,
            ..TestModelSpec::default()
        };
        build_or_skip(dir.path(), &spec).map(|p| (dir, p))
    })
    .as_ref()
    .map(|(_, p)| p.as_path())
}

fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + (-z).exp())
}

/// A deterministic input in [0, 1] with every pixel different.
fn ramp(n: usize, c: usize, h: usize, w: usize) -> Array4<f32> {
    Array4::from_shape_fn((n, c, h, w), |(b, k, i, j)| {
        ((b * 7919 + k * 104729 + i * 31 + j * 17) % 257) as f32 / 256.0
    })
}

fn assert_close(a: f32, b: f32, what: &str) {
    assert!((a - b).abs() <= 1e-5, "{what}: {a} != {b}");
}

#[test]
fn single_mask_model_computes_its_formula() {
    let Some(dir) = models() else { return };
    let model = MaskModel::load(dir.join("mask_single.onnx")).unwrap();
    let meta = model.metadata();
    assert_eq!(meta.kind, ModelKind::Mask);
    assert_eq!((meta.width_px, meta.resolution_m), (W, 0.4));
    assert_eq!(meta.representation, Representation::Cartesian);
    assert!(meta.trained_on.as_deref().unwrap().contains("hand-made"));
    assert_eq!(model.channels(), 1);
    let x = ramp(3, 1, W, W);
    let mask = model.run(&x).unwrap();
    assert_eq!(mask.shape(), x.shape());
    for (got, &xi) in mask.iter().zip(x.iter()) {
        assert_close(*got, sigmoid(4.0 * xi - 2.0), "sigmoid(4x-2)");
    }
}

#[test]
// `run(&view)` is borrowed on purpose: CONTRACTS.md spells the call `.run(&ArrayView4)`.
#[allow(clippy::needless_borrows_for_generic_args)]
fn any_memory_layout_and_view_is_accepted() {
    let Some(dir) = models() else { return };
    let model = MaskModel::load(dir.join("mask_single.onnx")).unwrap();
    let x = ramp(1, 1, W, W);
    let mut transposed = x.clone();
    transposed.swap_axes(2, 3); // not standard layout
    let a = model.run(transposed.view()).unwrap();
    let mut expected = model
        .run(&transposed.as_standard_layout().to_owned())
        .unwrap();
    assert_eq!(a, expected);
    expected.swap_axes(2, 3);
    assert_eq!(expected, model.run(&x.view()).unwrap());
}

#[test]
fn dual_mask_model_mixes_channels() {
    let Some(dir) = models() else { return };
    let model = MaskModel::load(dir.join("mask_dual.onnx")).unwrap();
    assert_eq!(model.channels(), 2);
    let x = ramp(2, 2, W, W);
    let mask = model.run(x.view()).unwrap();
    assert_eq!(mask.shape(), &[2, 2, W, W]);
    for b in 0..2 {
        for i in 0..W {
            for j in 0..W {
                let (x0, x1) = (x[[b, 0, i, j]], x[[b, 1, i, j]]);
                assert_close(mask[[b, 0, i, j]], sigmoid(3.0 * x0 - x1 + 0.5), "mask 0");
                assert_close(
                    mask[[b, 1, i, j]],
                    sigmoid(-2.0 * x0 + 5.0 * x1 - 1.0),
                    "mask 1",
                );
            }
        }
    }
}

#[test]
fn keypoint_model_returns_raw_maps() {
    let Some(dir) = models() else { return };
    let model = KeypointModel::load(dir.join("keypoints.onnx")).unwrap();
    assert_eq!((model.cell_px(), model.descriptor_dim()), (4, 8));
    let x = ramp(2, 1, W, W);
    let maps = model.run(&x).unwrap();
    assert_eq!(maps.locations.shape(), &[2, 1, W, W]);
    assert_eq!(maps.scores.shape(), &[2, 1, W, W]);
    assert_eq!(maps.descriptors.shape(), &[2, 8, W, W]);
    for ((l, s), xi) in maps.locations.iter().zip(&maps.scores).zip(&x) {
        assert_close(*l, 2.0 * xi, "locations = 2x");
        assert_close(*s, xi - 0.5, "scores = x - 0.5");
    }
    for (d, channel) in maps.descriptors.axis_iter(Axis(1)).enumerate() {
        let (gain, offset) = (d as f32 + 1.0, -0.1 * d as f32);
        for (got, xi) in channel.iter().zip(x.index_axis(Axis(1), 0).iter()) {
            assert_close(*got, gain * xi + offset, "descriptors");
        }
    }
}

#[test]
fn dynamic_and_polar_grids_follow_the_metadata() {
    let Some(dir) = models() else { return };
    let dynamic = MaskModel::load(dir.join("mask_dynamic.onnx")).unwrap();
    assert_eq!(
        dynamic.run(&ramp(1, 1, W, W)).unwrap().shape(),
        &[1, 1, W, W]
    );
    let err = dynamic.run(&ramp(1, 1, W + 2, W + 2)).unwrap_err();
    assert!(matches!(err, NnError::Input { .. }), "{err}");
    assert!(err.to_string().contains("16 px wide"), "{err}");

    let polar = MaskModel::load(dir.join("mask_polar.onnx")).unwrap();
    assert_eq!(polar.metadata().representation, Representation::Polar);
    assert_eq!(polar.run(&ramp(1, 1, 8, W)).unwrap().shape(), &[1, 1, 8, W]);
}

#[test]
fn wrong_input_shape_is_an_input_error_naming_the_model() {
    let Some(dir) = models() else { return };
    let path = dir.join("mask_single.onnx");
    let model = MaskModel::load(&path).unwrap();
    for bad in [ramp(1, 2, W, W), ramp(1, 1, W, W - 1), ramp(0, 1, W, W)] {
        let err = model.run(&bad).unwrap_err();
        assert!(matches!(err, NnError::Input { .. }), "{err}");
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "{err}"
        );
    }
}

#[test]
fn expectations_are_checked_with_every_difference_listed() {
    let Some(dir) = models() else { return };
    let path = dir.join("mask_single.onnx");
    let fits = LoadOptions {
        expect: Expectation {
            resolution_m: Some(0.4),
            width_px: Some(W),
            representation: Some(Representation::Cartesian),
            channels: Some(1),
            ..Expectation::default()
        },
        intra_threads: 1,
    };
    MaskModel::load_with(&path, &fits).unwrap();
    let wrong = LoadOptions {
        expect: Expectation {
            resolution_m: Some(0.25),
            width_px: Some(501),
            channels: Some(2),
            ..fits.expect.clone()
        },
        ..fits
    };
    let err = MaskModel::load_with(&path, &wrong).unwrap_err();
    let message = err.to_string();
    assert!(matches!(err, NnError::Mismatch { .. }), "{message}");
    for needle in [
        "mask_single.onnx",
        "resolution_m: model has 0.4, expected 0.25",
        "width_px: model has 16, expected 501",
        "channels: model has 1, expected 2",
    ] {
        assert!(message.contains(needle), "missing {needle:?} in {message}");
    }
}

/// Loads `file` as a mask or keypoint model and returns the error message.
fn load_error(file: &str, keypoints: bool) -> (NnError, String) {
    let path = models().unwrap().join(file);
    let err = if keypoints {
        KeypointModel::load(&path).unwrap_err()
    } else {
        MaskModel::load(&path).unwrap_err()
    };
    let message = err.to_string();
    assert!(
        message.contains(file),
        "{file}: message does not name the file: {message}"
    );
    (err, message)
}

#[test]
fn models_that_do_not_fit_are_refused_with_a_clear_message() {
    if models().is_none() {
        return;
    }
    let cases: &[(&str, bool, &str)] = &[
        (
            "wrong_kind.onnx",
            false,
            "model is a keypoints model, expected a mask model",
        ),
        ("wrong_width.onnx", false, "width_px = 17"),
        (
            "wrong_output_name.onnx",
            false,
            "no output named `mask` (outputs are [\"out\"])",
        ),
        (
            "wrong_channels.onnx",
            false,
            "channels must be fixed at 1 (single) or 2 (dual)",
        ),
        ("missing_kind.onnx", false, "missing key `radar_slam.kind`"),
        (
            "bad_resolution.onnx",
            false,
            "`resolution_m` = \"fine\" is not a number",
        ),
        ("wrong_descriptor_dim.onnx", true, "descriptor_dim = 9"),
        (
            "missing_descriptors.onnx",
            true,
            "no output named `descriptors`",
        ),
        (
            "mask_single.onnx",
            true,
            "model is a mask model, expected a keypoints model",
        ),
        (
            "keypoints_no_cell.onnx",
            true,
            "missing key `cell_px` (required for keypoint models)",
        ),
        ("not_a_model.onnx", false, "cannot load ONNX model"),
        ("does_not_exist.onnx", false, "no such file"),
    ];
    for &(file, keypoints, needle) in cases {
        let (_, message) = load_error(file, keypoints);
        assert!(
            message.contains(needle),
            "{file}: expected {needle:?} in: {message}"
        );
    }
    assert!(matches!(
        load_error("wrong_kind.onnx", false).0,
        NnError::Mismatch { .. }
    ));
    assert!(matches!(
        load_error("missing_kind.onnx", false).0,
        NnError::Metadata { .. }
    ));
    assert!(matches!(
        load_error("wrong_width.onnx", false).0,
        NnError::Contract { .. }
    ));
}

#[test]
fn runtime_is_initialised_once_and_reports_its_library() {
    if models().is_none() {
        return;
    }
    let first = radar_nn::ensure_onnxruntime().unwrap();
    assert!(first.is_file(), "{}", first.display());
    assert_eq!(radar_nn::ensure_onnxruntime().unwrap(), first);
}

#[test]
fn a_model_is_shared_between_threads() {
    let Some(dir) = models() else { return };
    let model = MaskModel::load(dir.join("mask_single.onnx")).unwrap();
    let x = ramp(1, 1, W, W);
    let expected = model.run(&x).unwrap();
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| assert_eq!(model.run(&x).unwrap(), expected));
        }
    });
}
