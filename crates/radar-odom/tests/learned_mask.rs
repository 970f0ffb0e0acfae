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
    dual_mask_sees_the_pair(&cfg, &models.join("mask_dual.onnx"));
}

/// The dual test model (`scripts/make_test_models.py`) masks the later image with
/// `sigmoid(-2 x0 + 5 x1 - 1)`, `x0` the earlier image and `x1` the later one: the odometry
/// must feed it the matched pair in that order, and still find the motion.
fn dual_mask_sees_the_pair(cfg: &DenseOdometryConfig, model: &std::path::Path) {
    // without motion compensation, so that the raw reference run's images are the same
    // (compensation would use each run's own velocity estimate)
    let cfg = &DenseOdometryConfig {
        motion_compensation: None,
        ..cfg.clone()
    };
    let mut dual = cfg.clone();
    dual.mask = MaskConfig::Learned {
        model: model.to_path_buf(),
    };
    let mut odo = DenseOdometry::new(dual).unwrap();
    let mut raw = DenseOdometry::new(DenseOdometryConfig {
        mask: MaskConfig::Raw,
        ..cfg.clone()
    })
    .unwrap();
    let world = World::random(22, 400, 60.0);
    let poses = [
        Pose2::identity(),
        Pose2::new(nalgebra::Vector2::new(1.5, 0.1), (-0.8f64).to_radians()),
        Pose2::new(nalgebra::Vector2::new(3.1, 0.1), (-1.4f64).to_radians()),
    ];
    let mut earlier: Option<ndarray::Array2<f32>> = None;
    for (k, pose) in poses.iter().enumerate() {
        let scan = world.scan(pose, 1500, 250_000 * k as i64);
        let r = odo.process(&scan).unwrap();
        raw.process(&scan).unwrap();
        let later = raw.last_image().clone();
        if let (Some(x0), Some(r)) = (earlier.as_ref(), r) {
            let mut worst = 0.0f32;
            for ((&a, &b), &got) in x0.iter().zip(&later).zip(odo.last_image()) {
                let (a, b) = (a.clamp(0.0, 1.0), b.clamp(0.0, 1.0));
                let want = later_value(a, b);
                worst = worst.max((got - want).abs());
            }
            assert!(worst < 1e-5, "scan {k}: dual mask off by {worst}");
            let truth = poses[k - 1].inverse() * pose;
            let (x, y, yaw) = xyyaw(&r.pose);
            let (tx, ty, tyaw) = xyyaw(&truth);
            println!(
                "dual: ({x:.3}, {y:.3}, {:.3} deg) vs ({tx:.3}, {ty:.3}, {:.3} deg)",
                yaw.to_degrees(),
                tyaw.to_degrees()
            );
            assert!(((x - tx).powi(2) + (y - ty).powi(2)).sqrt() < 0.12);
            assert!((yaw - tyaw).to_degrees().abs() < 0.25);
        } else {
            assert!(r.is_none());
        }
        earlier = Some(later);
    }
}

/// The later image's value after the dual test model: `x1 * sigmoid(-2 x0 + 5 x1 - 1)`.
fn later_value(x0: f32, x1: f32) -> f32 {
    x1 / (1.0 + (-(-2.0 * x0 + 5.0 * x1 - 1.0)).exp())
}

/// A mask that gates the classical image: keeps the classical returns where the power image
/// is bright, computed from what the odometry hands it.
struct BrightGate {
    /// (non-zero power pixels, non-zero classical pixels) of the last call.
    seen: std::sync::Arc<std::sync::Mutex<(usize, usize)>>,
}

impl radar_odom::ImageMask for BrightGate {
    fn apply(&mut self, _: &mut ndarray::Array2<f32>) -> Result<(), OdomError> {
        panic!("a gating mask is applied through apply_gate");
    }

    fn gates(&self) -> Option<radar_odom::ClassicalMaskConfig> {
        Some(radar_odom::ClassicalMaskConfig {
            k_strongest: 5,
            ..Default::default()
        })
    }

    fn apply_gate(
        &mut self,
        power: &ndarray::Array2<f32>,
        image: &mut ndarray::Array2<f32>,
    ) -> Result<(), OdomError> {
        let count = |a: &ndarray::Array2<f32>| a.iter().filter(|&&v| v > 0.0).count();
        *self.seen.lock().unwrap() = (count(power), count(image));
        image.zip_mut_with(power, |v, &p| *v *= if p > 0.4 { 1.0 } else { 0.0 });
        Ok(())
    }
}

/// The Cartesian image the odometry builds from `scan` with `mask` in `cfg`.
fn first_image(
    cfg: &DenseOdometryConfig,
    mask: MaskConfig,
    scan: &radar_io::PolarScan,
) -> ndarray::Array2<f32> {
    let mut c = cfg.clone();
    c.mask = mask;
    let mut odo = DenseOdometry::new(c).unwrap();
    odo.process(scan).unwrap();
    odo.last_image().clone()
}

/// The classical mask the gates below ask for.
fn five_strongest() -> MaskConfig {
    MaskConfig::Classical(radar_odom::ClassicalMaskConfig {
        k_strongest: 5,
        ..Default::default()
    })
}

#[test]
fn a_gating_mask_sees_the_power_and_multiplies_the_classical_image_it_asks_for() {
    // no motion compensation: the same conversion in every run below
    let cfg = DenseOdometryConfig {
        motion_compensation: None,
        ..Default::default()
    };
    let world = World::random(23, 400, 60.0);
    let scan = world.scan(&Pose2::identity(), 1500, 0);
    let image_with = |mask: MaskConfig| first_image(&cfg, mask, &scan);
    let power = image_with(MaskConfig::Raw);
    let classical = image_with(five_strongest());
    let seen = std::sync::Arc::new(std::sync::Mutex::new((0, 0)));
    // the configured polar mask (raw here) is replaced by the classical one the gate asks for
    let mut c = cfg.clone();
    c.mask = MaskConfig::Raw;
    let mut odo =
        DenseOdometry::with_image_mask(c, Box::new(BrightGate { seen: seen.clone() })).unwrap();
    odo.process(&scan).unwrap();
    let gated = odo.last_image();
    let (n_power, n_classical) = *seen.lock().unwrap();
    println!("gate saw {n_power} power pixels and {n_classical} classical ones");
    assert!(n_power > 2 * n_classical && n_classical > 100);
    let expected = &classical * &power.mapv(|p| if p > 0.4 { 1.0 } else { 0.0 });
    let kept = expected.iter().filter(|&&v| v > 0.0).count();
    assert!(kept > 50 && kept < n_classical, "{kept} of {n_classical}");
    let diff = (gated - &expected)
        .mapv(f32::abs)
        .fold(0.0f32, |m, &v| m.max(v));
    assert!(
        diff < 1e-6,
        "gated image differs from classical x gate(power) by {diff}"
    );
}

/// `mask_gate.onnx` (sigmoid(4 x - 2), `gates = classical`, `k_strongest = 5`) loaded through
/// the configuration: the odometry's image is the 5-strongest image times the model's mask of
/// the power image.
#[test]
fn a_model_that_gates_the_classical_image_says_so_in_its_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DenseOdometryConfig {
        motion_compensation: None,
        ..Default::default()
    };
    let spec = TestModelSpec {
        width_px: cfg.matcher.width_px(),
        resolution_m: cfg.matcher.resolution_m,
        ..Default::default()
    };
    let Some(models) = build_or_skip(dir.path(), &spec) else {
        return;
    };
    let scan = World::random(29, 400, 60.0).scan(&Pose2::identity(), 1500, 0);
    let image_with = |mask: MaskConfig| first_image(&cfg, mask, &scan);
    let power = image_with(MaskConfig::Raw);
    let classical = image_with(five_strongest());
    let gated = image_with(MaskConfig::Learned {
        model: models.join("mask_gate.onnx"),
    });
    let expected =
        &classical * &power.mapv(|x| 1.0 / (1.0 + (-(4.0 * x.clamp(0.0, 1.0) - 2.0)).exp()));
    let diff = (&gated - &expected)
        .mapv(f32::abs)
        .fold(0.0f32, |m, &v| m.max(v));
    let on = |a: &ndarray::Array2<f32>| a.iter().filter(|&&v| v > 0.0).count();
    println!(
        "{} power pixels, {} classical, {} gated; max diff {diff}",
        on(&power),
        on(&classical),
        on(&gated)
    );
    assert_eq!(on(&gated), on(&classical));
    assert!(on(&power) > 2 * on(&classical));
    assert!(diff < 1e-5, "{diff}");
}
