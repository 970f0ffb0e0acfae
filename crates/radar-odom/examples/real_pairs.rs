//! Per-pair errors of the dense odometry on the real Oxford tiny pairs, for a few settings.
//! `cargo run --release -p radar-odom --example real_pairs -- [beta] [mask raw|classical|k] [res]`

use radar_io::PolarScan;
use radar_odom::{
    ClassicalMaskConfig, DenseMatcher, DenseOdometry, DenseOdometryConfig, MaskConfig, MatchMode,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let beta: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(400.0);
    let mask = args.get(2).cloned().unwrap_or_else(|| "classical".into());
    let res: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.4);
    let mode = if args.get(4).map(|s| s.as_str()) == Some("exact") {
        MatchMode::Exact
    } else {
        MatchMode::Fast
    };
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let text = std::fs::read_to_string(tiny.join("gt/pairs.csv")).unwrap();
    let mut cfg = DenseOdometryConfig::default();
    cfg.matcher.beta = beta;
    cfg.matcher.beta_cov = beta;
    cfg.matcher.resolution_m = res;
    cfg.matcher.mode = mode;
    cfg.matcher.subcell_refinement = std::env::var("NOREFINE").is_err();
    cfg.matcher.smoothing_m = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(0.4);
    cfg.mask = match mask.as_str() {
        "raw" => MaskConfig::Raw,
        "classical" => MaskConfig::default(),
        k => MaskConfig::Classical(ClassicalMaskConfig {
            k_strongest: k.parse().unwrap(),
            ..Default::default()
        }),
    };
    let mut errs = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (x, y, yaw): (f64, f64, f64) = (
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
            f[4].parse().unwrap(),
        );
        let a = PolarScan::read_png(tiny.join("radar").join(f[1])).unwrap();
        let b = PolarScan::read_png(tiny.join("radar").join(f[0])).unwrap();
        let mut odo = DenseOdometry::new(cfg.clone()).unwrap();
        odo.process(&a).unwrap();
        let t = std::time::Instant::now();
        let r = odo.process(&b).unwrap().unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let (ex, ey) = (r.pose.translation.x - x, r.pose.translation.y - y);
        let et = (r.pose.translation.vector - nalgebra::Vector2::new(x, y)).norm();
        let eyaw = (r.pose.rotation.angle() - yaw).to_degrees();
        let c = r.covariance.unwrap();
        println!(
            "{} est ({:.3},{:.3},{:.3}deg) gt ({:.3},{:.3},{:.3}deg) err {:.3} m ({ex:+.3},{ey:+.3}) {eyaw:+.3} deg  sd ({:.3},{:.3},{:.3}deg) peak {:.3} planes {} {ms:.1} ms",
            f[0], r.pose.translation.x, r.pose.translation.y, r.pose.rotation.angle().to_degrees(),
            x, y, yaw.to_degrees(), et,
            c[(0,0)].sqrt(), c[(1,1)].sqrt(), c[(2,2)].sqrt().to_degrees(),
            odo.last_match().unwrap().peak_correlation, odo.last_match().unwrap().planes_evaluated
        );
        errs.push((et, eyaw.abs()));
        if std::env::var("PLANES").is_ok() {
            let v = odo.matcher().volume();
            let g = v.max().unwrap().0;
            let mut line = String::new();
            for k in 0..v.thetas().len() {
                if let Some(p) = v.plane(k) {
                    let m: f64 = p.iter().map(|&c| (beta * (c - g) as f64).exp()).sum();
                    line += &format!(
                        " {:.2}:{:.1}/{:.3}",
                        v.thetas()[k].to_degrees(),
                        m.ln(),
                        v.plane_max(k)
                    );
                }
            }
            println!("  {line}");
        }
    }
    let mut t: Vec<f64> = errs.iter().map(|e| e.0).collect();
    let mut r: Vec<f64> = errs.iter().map(|e| e.1).collect();
    t.sort_by(f64::total_cmp);
    r.sort_by(f64::total_cmp);
    println!(
        "beta {beta} mask {mask} res {res}: median {:.3} m {:.3} deg, max {:.3} m {:.3} deg",
        (t[4] + t[5]) / 2.0,
        (r[4] + r[5]) / 2.0,
        t[9],
        r[9]
    );
    let _ = DenseMatcher::new(cfg.matcher);
}
