//! radar-sim benchmarks: synthesising one full-size CTS350-X scan (400 x 3768, default urban
//! loop with traffic), with and without its PNG encoding, and a batch of scans generated in
//! parallel as `radar-slam simulate` does. Target (issue 3): >= 20 scans/s on 2 cores.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use radar_sim::{SimConfig, Simulator};

fn simulator() -> Simulator {
    Simulator::new(SimConfig::quick(60.0, 1, 4.0)).expect("default simulation")
}

fn scan(c: &mut Criterion) {
    let sim = simulator();
    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements(1));
    let mut k = 0usize;
    g.bench_function("scan", |b| {
        b.iter(|| {
            k = (k + 1) % sim.len();
            sim.scan(k)
        })
    });
    g.bench_function("scan_and_png", |b| {
        b.iter(|| {
            k = (k + 1) % sim.len();
            sim.scan(k).scan.to_png_bytes().unwrap()
        })
    });
    let batch = 8;
    g.throughput(Throughput::Elements(batch as u64));
    g.bench_function("batch_parallel_png", |b| {
        b.iter(|| {
            k = (k + batch) % (sim.len() - batch);
            sim.scans_parallel(k..k + batch)
                .into_iter()
                .map(|s| s.scan.to_png_bytes().unwrap().len())
                .sum::<usize>()
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = scan
}
criterion_main!(benches);
