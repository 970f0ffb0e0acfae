//! Realism of simulated scans against the real Oxford tiny scans: prints the side-by-side
//! table of raw-byte statistics (issue 3) and writes a Cartesian side-by-side PNG of a real
//! and two simulated urban scans to `$CARGO_TARGET_TMPDIR/sim_realism_side_by_side.png`.
//!
//! The simulated sample is 22 scans spread over the first 300 s of the default urban loop
//! (every 56th scan from 20 s: straight streets, junctions, turns, stops, traffic), so
//! the comparison is with typical urban scenes rather than one street. Every statistic the
//! issue lists (percentiles, zero fraction, mean by range band, far-range background mean
//! and standard deviation) must be within 20% of the real value.

use radar_io::PolarScan;
use radar_sim::realism::{comparison_table, side_by_side_png, ScanStatistics, BANDS};
use radar_sim::{SimConfig, Simulator};

/// The simulated sample: every 56th scan of the default loop from 20 s to 320 s, seed 1,
/// 4 vehicles in range.
fn simulated_sample() -> Vec<PolarScan> {
    let sim = Simulator::new(SimConfig::quick(320.0, 1, 4.0)).unwrap();
    let picks: Vec<usize> = (80..sim.len()).step_by(56).collect();
    assert!(picks.len() >= 20, "{} scans", picks.len());
    sim.scans_parallel_at(&picks)
        .into_iter()
        .map(|s| s.scan)
        .collect()
}

#[test]
fn simulated_scans_match_real_statistics() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(tiny.join("radar"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    files.sort();
    let real: Vec<PolarScan> = files
        .iter()
        .map(|p| PolarScan::read_png(p).unwrap())
        .collect();
    let simulated = simulated_sample();
    let (r, s) = (
        ScanStatistics::compute(&real),
        ScanStatistics::compute(&simulated),
    );
    eprintln!("{}", comparison_table(&r, &s));
    let png =
        std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sim_realism_side_by_side.png");
    side_by_side_png(
        &[&real[0], &simulated[3], &simulated[12]],
        0.2,
        801,
        2.0,
        &png,
    )
    .unwrap();
    eprintln!(
        "side-by-side Cartesian view (real left, simulated right): {}",
        png.display()
    );
    let mut off = Vec::new();
    let mut close = |name: String, real: f64, sim: f64| {
        let rel = (sim - real).abs() / real;
        if rel > 0.2 {
            off.push(format!(
                "{name}: real {real:.2}, sim {sim:.2} ({:+.0}%)",
                100.0 * (sim - real) / real
            ));
        }
    };
    for (k, name) in ["median", "p90", "p99", "p99.9", "max"].iter().enumerate() {
        close(name.to_string(), r.percentiles[k], s.percentiles[k]);
    }
    close("zero fraction".into(), r.zero_fraction, s.zero_fraction);
    for (b, &(lo, hi)) in BANDS.iter().enumerate() {
        close(
            format!("mean bins {lo}-{hi}"),
            r.band_means[b],
            s.band_means[b],
        );
    }
    close(
        "far background mean".into(),
        r.far_mean_std[0],
        s.far_mean_std[0],
    );
    close(
        "far background std".into(),
        r.far_mean_std[1],
        s.far_mean_std[1],
    );
    assert!(off.is_empty(), "beyond 20% of real: {off:?}");
    // structure is there: more signal at 4-43 m than in the noise floor
    assert!(s.band_means[3] > 1.5 * s.far_mean_std[0]);
}

/// Matching must stay neither trivial nor impossible: consecutive simulated scans are
/// alike (static world, small motion) but not identical (speckle, noise, motion), as
/// consecutive real scans are.
#[test]
fn consecutive_scans_are_correlated_but_not_identical() {
    let correlation = |a: &PolarScan, b: &PolarScan| -> f64 {
        let (x, y): (Vec<f64>, Vec<f64>) = a
            .power
            .iter()
            .zip(&b.power)
            .map(|(&p, &q)| (p as f64, q as f64))
            .unzip();
        let n = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
        let cov: f64 = x.iter().zip(&y).map(|(p, q)| (p - mx) * (q - my)).sum();
        let vx: f64 = x.iter().map(|p| (p - mx).powi(2)).sum();
        let vy: f64 = y.iter().map(|q| (q - my).powi(2)).sum();
        cov / (vx * vy).sqrt()
    };
    let sim = Simulator::new(SimConfig::quick(60.0, 1, 4.0)).unwrap();
    let scans = sim.scans_parallel(160..162);
    let c = correlation(&scans[0].scan, &scans[1].scan);
    eprintln!("polar correlation of consecutive simulated scans: {c:.3}");
    let real_c = radar_io::test_data::oxford_tiny().map(|tiny| {
        let mut files: Vec<_> = std::fs::read_dir(tiny.join("radar"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        let a = PolarScan::read_png(&files[0]).unwrap();
        let b = PolarScan::read_png(&files[1]).unwrap();
        correlation(&a, &b)
    });
    if let Some(rc) = real_c {
        eprintln!("polar correlation of consecutive real scans: {rc:.3}");
    }
    assert!(c > 0.3 && c < 0.95, "correlation {c}");
}
