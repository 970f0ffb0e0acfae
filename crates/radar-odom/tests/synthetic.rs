//! Dense odometry on synthetic scans with exactly known motion, and on degenerate input.

mod common;

use common::{noise_scan, xyyaw, World};
use radar_io::Pose2;
use radar_odom::{DenseOdometry, DenseOdometryConfig, MaskConfig, MatchMode};

const BINS: usize = 1500;

fn config(mode: MatchMode, res: f64) -> DenseOdometryConfig {
    let mut c = DenseOdometryConfig::default();
    c.matcher.mode = mode;
    c.matcher.resolution_m = res;
    c
}

fn run_pair(cfg: &DenseOdometryConfig, world: &World, motion: &Pose2) -> radar_io::RelativePose {
    let mut odo = DenseOdometry::new(cfg.clone()).unwrap();
    let a = world.scan(&Pose2::identity(), BINS, 1_000_000);
    let b = world.scan(motion, BINS, 1_250_000);
    assert!(odo.process(&a).unwrap().is_none());
    odo.process(&b).unwrap().unwrap()
}

#[test]
fn recovers_known_motion_and_fast_equals_exact() {
    let world = World::random(7, 400, 60.0);
    for &(x, y, yaw_deg) in &[(2.3, 0.17, 1.3f64), (1.1, -0.35, -3.7), (0.0, 0.0, 0.0)] {
        let motion = Pose2::new(nalgebra::Vector2::new(x, y), yaw_deg.to_radians());
        let exact = run_pair(&config(MatchMode::Exact, 0.4), &world, &motion);
        let fast = run_pair(&config(MatchMode::Fast, 0.4), &world, &motion);
        let (ex, ey, eyaw) = xyyaw(&exact.pose);
        let (fx, fy, fyaw) = xyyaw(&fast.pose);
        println!(
            "truth ({x}, {y}, {yaw_deg} deg): exact ({ex:.3}, {ey:.3}, {:.3} deg) fast ({fx:.3}, {fy:.3}, {:.3} deg)",
            eyaw.to_degrees(),
            fyaw.to_degrees()
        );
        assert!(
            ((ex - x).powi(2) + (ey - y).powi(2)).sqrt() < 0.06,
            "translation"
        );
        assert!((eyaw.to_degrees() - yaw_deg).abs() < 0.1, "yaw");
        assert!(
            ((ex - fx).powi(2) + (ey - fy).powi(2)).sqrt() < 0.01,
            "fast vs exact xy"
        );
        assert!((eyaw - fyaw).to_degrees().abs() < 0.02, "fast vs exact yaw");
        let c = exact.covariance.unwrap();
        assert!(c.iter().all(|v| v.is_finite()));
        assert!(c.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
    }
}

#[test]
fn estimate_is_stable_across_resolutions() {
    let world = World::random(11, 400, 60.0);
    let motion = Pose2::new(nalgebra::Vector2::new(1.9, 0.12), 0.9f64.to_radians());
    let mut sds = Vec::new();
    for res in [0.2, 0.4, 0.8] {
        let r = run_pair(&config(MatchMode::Fast, res), &world, &motion);
        let (x, y, yaw) = xyyaw(&r.pose);
        let c = r.covariance.unwrap();
        let sd = [
            c[(0, 0)].sqrt(),
            c[(1, 1)].sqrt(),
            c[(2, 2)].sqrt().to_degrees(),
        ];
        println!(
            "res {res}: ({x:.3}, {y:.3}, {:.3} deg), sd {sd:.3?}",
            yaw.to_degrees()
        );
        let tol = 0.1 * res / 0.4 + 0.03;
        let err = ((x - 1.9).powi(2) + (y - 0.12).powi(2)).sqrt();
        assert!(err < tol, "res {res}");
        assert!(
            (yaw.to_degrees() - 0.9).abs() < 0.1 * res / 0.4 + 0.1,
            "res {res}"
        );
        sds.push(sd);
    }
    // one beta gives a similar spread at 0.2 and 0.4 m/px (normalised correlation)
    for a in [0, 2] {
        let ratio = sds[0][a] / sds[1][a];
        assert!((1.0 / 3.0..3.0).contains(&ratio), "axis {a}: {sds:?}");
    }
}

#[test]
fn empty_scans_give_a_finite_estimate_with_a_huge_covariance() {
    let empty = World { points: vec![] };
    for mode in [MatchMode::Exact, MatchMode::Fast] {
        for mask in [MaskConfig::Raw, MaskConfig::default()] {
            let mut cfg = config(mode, 0.4);
            cfg.mask = mask;
            let r = run_pair(&cfg, &empty, &Pose2::identity());
            let c = r.covariance.unwrap();
            let (x, y, yaw) = xyyaw(&r.pose);
            assert!(x.is_finite() && y.is_finite() && yaw.is_finite());
            assert!(c.iter().all(|v| v.is_finite()));
            assert!(c[(0, 0)] > 100.0 && c[(1, 1)] > 100.0, "{c}");
        }
    }
}

#[test]
fn pure_noise_is_far_less_certain_than_structure() {
    let cfg = config(MatchMode::Fast, 0.4);
    let mut odo = DenseOdometry::new(cfg.clone()).unwrap();
    odo.process(&noise_scan(1, BINS, 0)).unwrap();
    let r = odo.process(&noise_scan(2, BINS, 250_000)).unwrap().unwrap();
    let cn = r.covariance.unwrap();
    assert!(cn.iter().all(|v| v.is_finite()));
    let world = World::random(3, 400, 60.0);
    let good = run_pair(
        &cfg,
        &world,
        &Pose2::new(nalgebra::Vector2::new(2.0, 0.0), 0.0),
    );
    let cg = good.covariance.unwrap();
    println!(
        "noise cov diag {:?}, structure {:?}",
        cn.diagonal(),
        cg.diagonal()
    );
    assert!(cn.trace() > 10.0 * cg.trace());
}

#[test]
fn corridor_is_uncertain_along_its_axis_only() {
    let world = World::corridor(6.0, 400.0);
    let motion = Pose2::new(nalgebra::Vector2::new(2.0, 0.3), 0.0);
    for mode in [MatchMode::Exact, MatchMode::Fast] {
        let r = run_pair(&config(mode, 0.4), &world, &motion);
        let c = r.covariance.unwrap();
        let (x, y, yaw) = xyyaw(&r.pose);
        println!(
            "corridor {mode:?}: ({x:.3}, {y:.3}, {:.3} deg) sd x {:.3} y {:.3}",
            yaw.to_degrees(),
            c[(0, 0)].sqrt(),
            c[(1, 1)].sqrt()
        );
        assert!(x.is_finite() && c.iter().all(|v| v.is_finite()));
        assert!((y - 0.3).abs() < 0.1, "lateral offset is observed");
        assert!(c[(0, 0)] > 10.0 * c[(1, 1)], "{c}");
        assert!(c[(0, 0)] > 0.1, "{c}");
    }
}

#[test]
fn odometry_rejects_a_scan_layout_it_cannot_convert_and_recovers() {
    let cfg = config(MatchMode::Fast, 0.4);
    let mut odo = DenseOdometry::new(cfg).unwrap();
    let world = World::random(5, 200, 60.0);
    let mut bad = world.scan(&Pose2::identity(), BINS, 0);
    bad.encoders[1] = bad.encoders[0]; // zero azimuth step
    assert!(odo.process(&bad).is_err());
    assert!(odo
        .process(&world.scan(&Pose2::identity(), BINS, 0))
        .unwrap()
        .is_none());
}

#[test]
fn motion_compensated_path_matches_a_static_pair() {
    // no motion within the scans' rows here (synthetic scans are instantaneous), so the
    // compensated conversion must give the same motion as the plain one
    let world = World::random(9, 400, 60.0);
    let motion = Pose2::new(nalgebra::Vector2::new(1.5, 0.1), 0.7f64.to_radians());
    let mut cfg = config(MatchMode::Fast, 0.4);
    cfg.motion_compensation = Some(Default::default());
    let mut odo = DenseOdometry::new(cfg).unwrap();
    for k in 0..3 {
        let pose = (0..k).fold(Pose2::identity(), |p, _| p * motion);
        let r = odo.process(&world.scan(&pose, BINS, k * 250_000)).unwrap();
        if let Some(r) = r {
            let (x, y, yaw) = xyyaw(&r.pose);
            println!("compensated: ({x:.3}, {y:.3}, {:.3} deg)", yaw.to_degrees());
            if k == 1 {
                // first pair: no velocity estimate yet, so no compensation
                assert!(((x - 1.5).powi(2) + (y - 0.1).powi(2)).sqrt() < 0.05);
                assert!((yaw.to_degrees() - 0.7).abs() < 0.1);
            } else {
                // compensated with the first estimate's velocity, which the instantaneous
                // synthetic scans do not have: finite, roughly right
                assert!(x.is_finite() && y.is_finite() && yaw.is_finite());
                assert!(((x - 1.5).powi(2) + (y - 0.1).powi(2)).sqrt() < 0.5);
            }
        }
    }
}

#[test]
fn overlap_normalisation_removes_the_pull_of_the_image_disk_towards_standing_still() {
    // returns fill the whole sensor range, beyond the matcher's 50 m disk: moving 2.5 m
    // forward takes some out of the disk in front... and brings others in behind, which
    // the plain correlation, falling off away from zero shift, reads as a shorter step
    let motion = Pose2::new(nalgebra::Vector2::new(2.5, 0.0), 0.0);
    let bias = |normalised: bool| {
        let mut cfg = config(MatchMode::Fast, 0.4);
        cfg.matcher.overlap_normalisation = normalised;
        let errors: Vec<f64> = (0..6)
            .map(|seed| {
                let world = World::random(100 + seed, 4000, 64.0);
                xyyaw(&run_pair(&cfg, &world, &motion).pose).0 - 2.5
            })
            .collect();
        errors.iter().sum::<f64>() / errors.len() as f64
    };
    let (plain, normalised) = (bias(false), bias(true));
    println!(
        "mean x error over 6 worlds: plain {plain:+.4} m, overlap-normalised {normalised:+.4} m"
    );
    assert!(
        plain < 0.0,
        "the plain correlation reads short: {plain:+.4}"
    );
    assert!(
        normalised.abs() < 0.5 * plain.abs(),
        "plain {plain:+.4}, normalised {normalised:+.4}"
    );
}
