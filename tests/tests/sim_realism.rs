//! Realism of simulated scans against the real Oxford tiny scans: prints the side-by-side
//! table of raw-byte statistics (issue 3) and writes a Cartesian side-by-side PNG of a real
//! and a simulated urban scan to `$CARGO_TARGET_TMPDIR/sim_realism_side_by_side.png`.
//! The asserted statistics are those the simulator matches within 20-25%; the table shows
//! all of them, including the ones still off (see the radar-sim report).

use radar_io::PolarScan;
use radar_sim::realism::{comparison_table, side_by_side_png, ScanStatistics};
use radar_sim::{SimConfig, Simulator};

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
    // 11 consecutive scans mid-block on the default loop, with traffic (like the real set)
    let sim = Simulator::new(SimConfig::quick(104.0, 1, 4.0)).unwrap();
    let simulated: Vec<PolarScan> = sim
        .scans_parallel(400..411)
        .into_iter()
        .map(|s| s.scan)
        .collect();
    let (r, s) = (
        ScanStatistics::compute(&real),
        ScanStatistics::compute(&simulated),
    );
    eprintln!("{}", comparison_table(&r, &s));
    let png =
        std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sim_realism_side_by_side.png");
    side_by_side_png(&[&real[0], &simulated[5]], 0.2, 801, 2.0, &png).unwrap();
    eprintln!(
        "side-by-side Cartesian view (real left, simulated right): {}",
        png.display()
    );
    let close = |name: &str, real: f64, sim: f64, tol: f64| {
        let rel = (sim - real).abs() / real;
        assert!(
            rel <= tol,
            "{name}: real {real:.2}, sim {sim:.2} ({:+.0}%)",
            100.0 * (sim - real) / real
        );
    };
    close("median", r.percentiles[0], s.percentiles[0], 0.2);
    close("p99.9", r.percentiles[3], s.percentiles[3], 0.2);
    close("max", r.percentiles[4], s.percentiles[4], 0.2);
    close("zero fraction", r.zero_fraction, s.zero_fraction, 0.25);
    close("mean bins 0-30", r.band_means[0], s.band_means[0], 0.2);
    close("mean bins 30-60", r.band_means[1], s.band_means[1], 0.2);
    close("mean bins 2000-3000", r.band_means[5], s.band_means[5], 0.2);
    close("mean bins 3000-3768", r.band_means[6], s.band_means[6], 0.2);
    close(
        "far background mean",
        r.far_mean_std[0],
        s.far_mean_std[0],
        0.2,
    );
    close(
        "far background std",
        r.far_mean_std[1],
        s.far_mean_std[1],
        0.25,
    );
    // structure is there: more signal at 4-43 m than in the noise floor
    assert!(s.band_means[3] > 1.5 * s.far_mean_std[0]);
}
