//! Simulated datasets: the Oxford layout reads back through radar-io without problems, the
//! ground truth refers to the scans exactly as the real files do, and the same seed gives a
//! byte-identical dataset.

use radar_io::dataset::{Dataset, Severity};
use radar_io::mid_timestamp;
use std::collections::BTreeMap;
use std::path::Path;

/// Every file under `dir` (relative path -> bytes).
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn quick_dataset_reads_back_with_consistent_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let summary = radar_sim::quick_dataset(dir.path(), 2.6, 11, 3.0).unwrap();
    assert_eq!(summary.scans, 10);
    let ds = Dataset::open(dir.path()).unwrap();
    let warnings: Vec<String> = ds
        .problems()
        .iter()
        .filter(|p| p.severity >= Severity::Warning)
        .map(|p| p.to_string())
        .collect();
    assert!(warnings.is_empty(), "problems: {warnings:?}");
    assert_eq!(ds.len(), summary.scans);
    let gt = ds.ground_truth().expect("gt present");
    assert_eq!(gt.len(), summary.scans - 1);
    let mut prev: Option<radar_io::PolarScan> = None;
    for i in 0..ds.len() {
        let scan = ds.read_scan(i).unwrap();
        assert_eq!((scan.rows(), scan.bins), (400, 3768));
        assert_eq!(scan.first_timestamp(), ds.scans()[i].radar_timestamp);
        assert_eq!(scan.encoders[0], 13);
        assert_eq!(scan.encoders[399], 5599);
        // bursty timing: 25 packet gaps of ~8 ms
        let gaps = scan
            .timestamps
            .windows(2)
            .filter(|w| w[1] - w[0] > 5000)
            .count();
        assert_eq!(gaps, 25);
        if let Some(p) = &prev {
            let g = &gt[i - 1];
            assert_eq!(g.source_radar_timestamp, scan.first_timestamp());
            assert_eq!(g.destination_radar_timestamp, p.first_timestamp());
            assert_eq!(
                g.source_timestamp,
                mid_timestamp(scan.first_timestamp(), scan.last_timestamp())
            );
            assert_eq!(g.destination_timestamp, p.mid_timestamp());
            // the loop starts with the vehicle pulling away: forward motion, a few m/s at most
            let v = g.pose.translation.vector;
            assert!(v.x >= -1e-6 && v.x < 3.5 && v.y.abs() < 0.5, "step {v:?}");
        }
        prev = Some(scan);
    }
    // sim.json carries the absolute poses and the config
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("sim.json")).unwrap()).unwrap();
    assert_eq!(json["scans"].as_array().unwrap().len(), summary.scans);
    assert_eq!(json["config"]["seed"], 11);
}

#[test]
fn same_seed_gives_a_byte_identical_dataset() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let c = tempfile::tempdir().unwrap();
    radar_sim::quick_dataset(a.path(), 1.6, 5, 6.0).unwrap();
    radar_sim::quick_dataset(b.path(), 1.6, 5, 6.0).unwrap();
    radar_sim::quick_dataset(c.path(), 1.6, 6, 6.0).unwrap();
    let (fa, fb, fc) = (files(a.path()), files(b.path()), files(c.path()));
    assert!(fa.len() >= 8, "{} files", fa.len());
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (name, bytes) in &fa {
        assert!(
            bytes == &fb[name],
            "{name} differs between two runs with the same seed"
        );
    }
    // another seed: other timing (so other names) and other bytes
    let pa: Vec<&Vec<u8>> = fa
        .iter()
        .filter(|(k, _)| k.starts_with("radar/"))
        .map(|(_, v)| v)
        .collect();
    let pc: Vec<&Vec<u8>> = fc
        .iter()
        .filter(|(k, _)| k.starts_with("radar/"))
        .map(|(_, v)| v)
        .collect();
    assert!(pa.iter().zip(&pc).all(|(x, y)| x != y));
}
