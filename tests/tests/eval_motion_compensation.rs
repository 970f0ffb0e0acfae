//! The gain of motion compensation, measured with radar-eval on radar-sim drives whose
//! per-row distortion is exact (each azimuth row is seen from the pose at its own timestamp).
//!
//! Each variant converts every scan to a 0.4 m/px Cartesian image (the dense matcher's
//! default grid) and matches consecutive images with radar-odom's `DenseMatcher`:
//! - `raw`: the plain conversion (no compensation);
//! - `oracle`: compensated with the true velocity of each scan (gt `T_{k-1,k}` / dt);
//! - `causal`: compensated with the velocity of the previous estimate (constant velocity);
//! - `refined`: matched once as `causal`, then the later scan is compensated again with the
//!   velocity of that first estimate and matched again (two matches per scan).
//!
//! `cargo test -p radar-tests --test eval_motion_compensation -- --nocapture` prints the
//! table; the `--ignored` variant drives faster and longer.

use radar_eval::{evaluate, match_to_ground_truth, EvalOptions, EvaluationReport};
use radar_io::cartesian::CartesianConfig;
use radar_io::RelativePose;
use radar_odom::motion::{MotionCompensatedGrid, MotionCompensationConfig, Velocity};
use radar_odom::{DenseMatcher, MatcherConfig};
use radar_sim::{SimConfig, Simulator};

#[derive(Clone, Copy, PartialEq, Debug)]
enum Variant {
    Raw,
    Oracle,
    Causal,
    Refined,
}

fn odometry(
    scans: &[radar_sim::SimScan],
    gt: &[RelativePose],
    variant: Variant,
) -> Vec<RelativePose> {
    let matcher_config = MatcherConfig::default();
    let cartesian = CartesianConfig {
        resolution_m: matcher_config.resolution_m,
        width_px: matcher_config.width_px(),
        interpolate_crossover: true,
        slant_height_m: 0.0,
    };
    let grid = MotionCompensatedGrid::new(
        cartesian,
        MotionCompensationConfig {
            enabled: variant != Variant::Raw,
            ..Default::default()
        },
    )
    .unwrap();
    let mut matcher = DenseMatcher::new(matcher_config).unwrap();
    let mut estimate: Vec<RelativePose> = Vec::new();
    let velocity_of_scan = |k: usize, estimate: &[RelativePose]| -> Velocity {
        match variant {
            Variant::Raw => Velocity::zero(),
            Variant::Oracle => Velocity::from_relative(&gt[k.max(1) - 1]),
            Variant::Causal | Variant::Refined => estimate
                .last()
                .map(Velocity::from_relative)
                .unwrap_or_default(),
        }
    };
    let convert = |scan: &radar_io::PolarScan, velocity: &Velocity| {
        let mut image = ndarray::Array2::zeros((cartesian.width_px, cartesian.width_px));
        let polar = k_strongest(scan, K_STRONGEST);
        grid.convert_into(scan, &polar, velocity, scan.mid_timestamp(), &mut image)
            .unwrap();
        image
    };
    let mut previous = convert(&scans[0].scan, &velocity_of_scan(0, &estimate));
    for k in 1..scans.len() {
        let scan = &scans[k].scan;
        let mut image = convert(scan, &velocity_of_scan(k, &estimate));
        let prior = estimate.last().map(|r| r.pose);
        let mut m = matcher
            .match_images(&previous, &image, prior.as_ref())
            .unwrap();
        if variant == Variant::Refined {
            // second pass: compensate with the velocity of this very estimate
            let dt = (gt[k - 1].source_timestamp - gt[k - 1].destination_timestamp) as f64 * 1e-6;
            image = convert(scan, &Velocity::from_relative_pose(&m.pose, dt));
            m = matcher
                .match_images(&previous, &image, Some(&m.pose))
                .unwrap();
        }
        estimate.push(RelativePose {
            pose: m.pose,
            covariance: Some(m.covariance),
            ..gt[k - 1]
        });
        previous = image;
    }
    estimate
}

/// Bins kept per azimuth by the mask (radar-odom's classical default).
const K_STRONGEST: usize = 40;

/// The `k` strongest bins of each azimuth as `power / 255`, others 0 (a small stand-in for
/// radar-odom's classical mask, whose polar form is crate-private).
fn k_strongest(scan: &radar_io::PolarScan, k: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; scan.rows() * scan.bins];
    let mut order: Vec<usize> = Vec::with_capacity(scan.bins);
    for i in 0..scan.rows() {
        let row = scan.row(i);
        order.clear();
        order.extend(0..scan.bins);
        let k = k.min(scan.bins);
        order.select_nth_unstable_by(k.saturating_sub(1), |&a, &b| row[b].cmp(&row[a]));
        for &j in &order[..k] {
            out[i * scan.bins + j] = row[j] as f32 / 255.0;
        }
    }
    out
}

fn report(gt: &[RelativePose], est: &[RelativePose]) -> EvaluationReport {
    let m = match_to_ground_truth(gt, est);
    assert_eq!(m.unmatched_estimates, 0);
    evaluate(&m.sequences, &EvalOptions::default()).unwrap()
}

/// Runs the three variants on a simulated drive; returns (variant, report) rows.
///
/// Only the `window` consecutive scans with the most turning are synthesised.
fn measure(config: SimConfig, window: usize) -> Vec<(Variant, EvaluationReport)> {
    let sim = Simulator::new(config).unwrap();
    let all_gt = sim.ground_truth();
    let window = window.min(sim.len());
    let turning = |start: usize| -> f64 {
        all_gt[start..start + window - 1]
            .iter()
            .map(|r| r.pose.rotation.angle().abs())
            .sum()
    };
    let start = (0..=sim.len() - window)
        .max_by(|&a, &b| turning(a).total_cmp(&turning(b)))
        .unwrap_or(0);
    let scans = sim.scans_parallel(start..start + window);
    let gt = all_gt[start..start + window - 1].to_vec();
    let speeds: Vec<f64> = gt
        .iter()
        .map(|r| Velocity::from_relative(r).speed())
        .collect();
    let yaw_rates: Vec<f64> = gt
        .iter()
        .map(|r| Velocity::from_relative(r).yaw_rate.abs())
        .collect();
    let length: f64 = gt.iter().map(|r| r.pose.translation.vector.norm()).sum();
    eprintln!(
        "{} scans, {length:.0} m, max speed {:.1} m/s, max yaw rate {:.2} rad/s",
        scans.len(),
        speeds.iter().cloned().fold(0.0, f64::max),
        yaw_rates.iter().cloned().fold(0.0, f64::max)
    );
    eprintln!("variant | {}", radar_eval::EvaluationReport::TABLE_HEADER);
    let mut rows = Vec::new();
    for variant in [
        Variant::Raw,
        Variant::Oracle,
        Variant::Causal,
        Variant::Refined,
    ] {
        let est = odometry(&scans, &gt, variant);
        let r = report(&gt, &est);
        eprintln!("{variant:?} | {}", r.table_row());
        rows.push((variant, r));
    }
    rows
}

fn fast_turning_drive(seconds: f64, cruise_mps: f64) -> SimConfig {
    let mut config = SimConfig::quick(seconds, 5, 0.0);
    config.route.cruise_speed_mps = cruise_mps;
    config.route.lateral_accel_mps2 = 4.0;
    config.route.stop_probability = 0.0;
    config
}

#[test]
fn compensation_reduces_per_frame_error_on_a_fast_drive() {
    let rows = measure(fast_turning_drive(120.0, 12.0), 32);
    let rmse = |k: usize| {
        let r: &EvaluationReport = &rows[k].1;
        (
            r.rpe.translation_m.unwrap().rmse,
            r.rpe.rotation_deg.unwrap().rmse,
        )
    };
    let (raw, oracle, refined) = (rmse(0), rmse(1), rmse(3));
    // measured on these 32 scans (up to 12 m/s and 0.61 rad/s) with the current matcher
    // (smoothed images, sub-cell refinement), per-frame rmse: raw 0.084 m / 0.231 deg, oracle
    // 0.041 m / 0.157 deg, causal 0.139 m / 0.187 deg, refined 0.070 m / 0.171 deg
    assert!(
        oracle.0 < 0.8 * raw.0 && oracle.1 < 0.8 * raw.1,
        "oracle {oracle:?} vs raw {raw:?}"
    );
    assert!(
        refined.1 < 0.8 * raw.1,
        "refined {refined:?} vs raw {raw:?}"
    );
}

#[test]
#[ignore = "a longer drive (about a minute of CPU): cargo test -- --ignored"]
fn compensation_gain_over_a_long_fast_drive() {
    let rows = measure(fast_turning_drive(300.0, 14.0), 240);
    let raw = rows[0].1.drift.pooled.unwrap().translation_pct;
    let oracle = rows[1].1.drift.pooled.unwrap().translation_pct;
    let refined = rows[3].1.drift.pooled.unwrap().translation_pct;
    // measured (240 scans, up to 14 m/s and 0.68 rad/s), KITTI drift: raw 5.99 % / 3.59
    // deg/100 m, oracle 0.47 % / 0.23, causal 0.70 % / 0.33, refined 0.44 % / 0.24
    assert!(oracle < 0.5 * raw, "oracle {oracle} % vs raw {raw} %");
    assert!(refined < 0.5 * raw, "refined {refined} % vs raw {raw} %");
}
