//! The whole pipeline (radar-slam `Slam::process` + `finish`) on a simulated drive held in
//! memory: 40 full-size CTS350-X scans per iteration, odometry, keyframes, loop detection and
//! optimisation threads included, PNG decode excluded (see the `io` bench for decode).
//! Target (issue 7): >= 100 scans/s end to end on 2 cores. The end-to-end `radar-slam run`
//! throughput with decode and every output writer is in `summary.json` (`scans_per_s`).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::PolarScan;
use radar_slam::{Slam, SlamConfig};

const SCANS: usize = 40;

fn scans() -> Vec<PolarScan> {
    let dir =
        std::env::temp_dir().join(format!("radar-slam-bench-pipeline-{}", std::process::id()));
    radar_sim::quick_dataset(&dir, SCANS as f64 / 4.0 + 1.0, 7, 4.0).expect("simulating");
    let dataset = Dataset::open(&dir).expect("opening the simulated drive");
    let scans: Vec<PolarScan> = dataset
        .stream(StreamOptions::default())
        .take(SCANS)
        .map(|(_, s)| s.expect("decoding"))
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    scans
}

fn pipeline(c: &mut Criterion) {
    let scans = scans();
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);
    g.throughput(Throughput::Elements(scans.len() as u64));
    g.bench_function("slam_40_scans_dense_default", |b| {
        b.iter(|| {
            let mut slam = Slam::new(SlamConfig::default()).unwrap();
            for s in &scans {
                slam.process(s.clone()).unwrap();
            }
            slam.finish().unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, pipeline);
criterion_main!(benches);
