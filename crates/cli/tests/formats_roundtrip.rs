//! Boreas and MulRan round trip on a simulated drive: simulate (Oxford layout, 0.0596 m
//! bins) -> `radar_io::write_layout` -> `radar-slam info` says the format -> `Dataset::open`
//! gives the same gt chain -> `radar-slam odometry` on the converted folder -> `radar-slam
//! eval` against the gt the reader built.

use std::path::Path;
use std::process::{Command, Output};

use radar_io::gt::write_odometry_csv;
use radar_io::se2::pose_to_xyyaw;
use radar_io::{write_layout, Dataset, DatasetFormat, LayoutOptions};

fn radar_slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(args)
        .output()
        .expect("the radar-slam binary runs")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = radar_slam(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn simulate(dir: &Path) {
    let mut config = radar_sim::SimConfig::quick(6.0, 17, 2.0);
    config.sensor.range_resolution_m = 0.0596;
    config.sensor.bins = 3360;
    radar_sim::simulate(&config, dir).unwrap();
}

#[test]
fn boreas_and_mulran_round_trip_through_odometry_and_eval() {
    let tmp = tempfile::tempdir().unwrap();
    let oxford = tmp.path().join("oxford");
    simulate(&oxford);
    let mut source = Dataset::open(&oxford).unwrap();
    source.set_range_resolution(0.0596).unwrap();
    let want = source.gt_pairs_present();
    assert!(want.len() >= 20, "{} pairs", want.len());
    let options = LayoutOptions {
        east_m: 6.3e5,
        north_m: 4.8e6,
        heading_rad: 1.0,
        source_range_resolution_m: Some(0.0596),
    };
    for format in [DatasetFormat::Boreas, DatasetFormat::Mulran] {
        let dst = tmp.path().join(format.name());
        write_layout(&oxford, &dst, format, &options).unwrap();
        let d = dst.to_str().unwrap();
        let ds = Dataset::open(&dst).unwrap();
        assert!(ds.problems().is_empty(), "{format}: {:?}", ds.problems());

        let info = json(&["info", d, "--json"]);
        assert_eq!(info["format"], format.name());
        assert_eq!(info["format_source"], "detected");
        assert_eq!(info["range_resolution_m"], 0.0596);
        assert_eq!(info["bins"], 3360);
        assert_eq!(info["rows"], 400);
        assert_eq!(info["readable_scans"], info["scans"]);
        assert_eq!(info["gt_pairs_present"], want.len());

        let got = ds.gt_pairs_present();
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.source_radar_timestamp, w.source_radar_timestamp);
            let (a, b) = (pose_to_xyyaw(&g.pose), pose_to_xyyaw(&w.pose));
            assert!(
                (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
                "{a:?} {b:?}"
            );
            assert!((a[2] - b[2]).abs() < 1e-9, "{a:?} {b:?}");
        }

        let gt = tmp.path().join(format!("{format}_gt.csv"));
        write_odometry_csv(&gt, &got, false).unwrap();
        let odom = tmp.path().join(format!("{format}_odometry.csv"));
        let out = radar_slam(&["odometry", d, "-o", odom.to_str().unwrap(), "-q"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let eval = json(&[
            "eval",
            gt.to_str().unwrap(),
            odom.to_str().unwrap(),
            "--json",
        ]);
        let seq = &eval["report"]["sequences"][0];
        eprintln!("{format}: {seq}");
        assert_eq!(seq["frames"], want.len() + 1, "{seq}");
        let ate = seq["ate"]["translation_m"]["rmse"]
            .as_f64()
            .expect("ATE RMSE");
        // a wrong sign or scale of the converted frames gives metres of error over ~40 m
        assert!(ate < 0.5, "{format}: ATE {ate} m");
    }
}

/// `simulate --layout` writes a Boreas / MulRan folder directly, and `eval` reads its ground
/// truth from the folder (the absolute poses converted by radar-io), so the odometry of the
/// folder evaluates without an intermediate CSV.
#[test]
fn simulate_writes_each_layout_and_eval_reads_its_poses() {
    let tmp = tempfile::tempdir().unwrap();
    for format in ["boreas", "mulran"] {
        let dir = tmp.path().join(format);
        let d = dir.to_str().unwrap();
        let sim = json(&[
            "simulate",
            "-o",
            d,
            "--duration",
            "5",
            "--seed",
            "23",
            "--layout",
            format,
            "--json",
        ]);
        assert!(sim["scans"].as_u64().unwrap() >= 19, "{sim}");
        // only the requested layout is left behind
        let left: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.contains("oxford-tmp"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        let info = json(&["info", d, "--json"]);
        assert_eq!(info["format"], format);
        assert_eq!(info["bins"], 3360);
        let odom = dir.join("odometry.csv");
        let out = radar_slam(&["odometry", d, "-o", odom.to_str().unwrap(), "-q"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let eval = json(&["eval", d, odom.to_str().unwrap(), "--json"]);
        let seq = &eval["report"]["sequences"][0];
        assert_eq!(seq["frames"], sim["scans"], "{seq}");
        let ate = seq["ate"]["translation_m"]["rmse"].as_f64().expect("ATE");
        assert!(ate < 0.5, "{format}: ATE {ate} m");
    }
}
