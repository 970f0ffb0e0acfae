//! The real Oxford tiny pairs (`tiny/gt/pairs.csv`): every pair within 15 cm and 0.3 deg of
//! the ground truth, median within 8 cm and 0.15 deg, and the fast mode equal to the exact
//! volume within 1 cm and 0.02 deg. Prints the per-pair table.

mod common;

use common::{gt_pairs, median};
use radar_io::PolarScan;
use radar_odom::{DenseOdometry, DenseOdometryConfig, MatchMode};

#[test]
fn real_pairs_meet_the_bar_and_fast_equals_exact() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let mut fast_cfg = DenseOdometryConfig::default();
    fast_cfg.matcher.mode = MatchMode::Fast;
    let mut exact_cfg = fast_cfg.clone();
    exact_cfg.matcher.mode = MatchMode::Exact;
    let mut fast = DenseOdometry::new(fast_cfg).unwrap();
    let mut exact = DenseOdometry::new(exact_cfg).unwrap();
    let (mut et, mut er) = (Vec::new(), Vec::new());
    println!(
        "{:<22} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>7} {:>7} | {:>7} {:>7}",
        "later scan",
        "x",
        "y",
        "yaw deg",
        "gt x",
        "gt y",
        "gt yaw",
        "err m",
        "err deg",
        "fx-ex m",
        "deg"
    );
    for p in gt_pairs(&tiny) {
        let a = PolarScan::read_png(tiny.join("radar").join(&p.dst)).unwrap();
        let b = PolarScan::read_png(tiny.join("radar").join(&p.src)).unwrap();
        // each pair on its own (no prior from the previous pair)
        fast.reset();
        exact.reset();
        fast.process(&a).unwrap();
        exact.process(&a).unwrap();
        let f = fast.process(&b).unwrap().unwrap();
        let e = exact.process(&b).unwrap().unwrap();
        let (x, y, yaw) = (
            f.pose.translation.x,
            f.pose.translation.y,
            f.pose.rotation.angle(),
        );
        let err_t = ((x - p.gt.0).powi(2) + (y - p.gt.1).powi(2)).sqrt();
        let err_r = (yaw - p.gt.2).to_degrees().abs();
        let dfe_t = (f.pose.translation.vector - e.pose.translation.vector).norm();
        let dfe_r = (f.pose.rotation.angle() - e.pose.rotation.angle())
            .to_degrees()
            .abs();
        println!(
            "{:<22} {x:>8.3} {y:>8.3} {:>8.3} | {:>8.3} {:>8.3} {:>8.3} | {err_t:>7.3} {err_r:>7.3} | {dfe_t:>7.4} {dfe_r:>7.4}",
            p.src,
            yaw.to_degrees(),
            p.gt.0,
            p.gt.1,
            p.gt.2.to_degrees()
        );
        assert!(
            err_t < 0.15 && err_r < 0.3,
            "{}: {err_t} m {err_r} deg",
            p.src
        );
        assert!(dfe_t < 0.01 && dfe_r < 0.02, "{}: fast vs exact", p.src);
        let c = f.covariance.unwrap();
        assert!(c.iter().all(|v| v.is_finite()));
        et.push(err_t);
        er.push(err_r);
    }
    let (mt, mr) = (median(et), median(er));
    println!("median {mt:.3} m {mr:.3} deg");
    assert!(mt < 0.08 && mr < 0.15, "median {mt} m {mr} deg");
}
