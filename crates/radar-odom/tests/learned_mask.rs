//! The learned-mask path with the tiny ONNX models of `scripts/make_test_models.py`.

mod common;

use common::{xyyaw, World};
use radar_io::Pose2;
use radar_nn::test_models::{build_or_skip, TestModelSpec};
use radar_odom::{DenseOdometry, DenseOdometryConfig, MaskConfig, OdomError};

#[test]
fn learned_mask_model_runs_in_the_odometry_and_misfits_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DenseOdometryConfig::default();
    let spec = TestModelSpec {
        width_px: cfg.matcher.width_px(),
        resolution_m: cfg.matcher.resolution_m,
        ..Default::default()
    };
    let Some(models) = build_or_skip(dir.path(), &spec) else {
        return;
    };
    let mut learned = cfg.clone();
    learned.mask = MaskConfig::Learned {
        model: models.join("mask_single.onnx"),
    };
    let mut odo = DenseOdometry::new(learned).unwrap();
    let world = World::random(21, 400, 60.0);
    let motion = Pose2::new(nalgebra::Vector2::new(1.7, -0.2), 1.1f64.to_radians());
    assert!(odo
        .process(&world.scan(&Pose2::identity(), 1500, 0))
        .unwrap()
        .is_none());
    let r = odo
        .process(&world.scan(&motion, 1500, 250_000))
        .unwrap()
        .unwrap();
    let (x, y, yaw) = xyyaw(&r.pose);
    println!("learned: ({x:.3}, {y:.3}, {:.3} deg)", yaw.to_degrees());
    assert!(((x - 1.7).powi(2) + (y + 0.2).powi(2)).sqrt() < 0.12);
    assert!((yaw.to_degrees() - 1.1).abs() < 0.25);

    // a model for another grid, and a dual-input model: clear errors, no panic
    let mut wrong = cfg.clone();
    wrong.mask = MaskConfig::Learned {
        model: models.join("wrong_width.onnx"),
    };
    let e = DenseOdometry::new(wrong)
        .err()
        .expect("wrong width must fail");
    println!("{e}");
    assert!(matches!(e, OdomError::Mask(_)));
    let mut dual = cfg;
    dual.mask = MaskConfig::Learned {
        model: models.join("mask_dual.onnx"),
    };
    let e = DenseOdometry::new(dual).err().expect("dual must fail");
    assert!(e.to_string().contains("dual"), "{e}");
}
