//! Pose-graph benchmarks: batch optimisation of the benchmark files, the incremental update
//! after one new loop closure on city10000, and PlaceIndex queries up to 100k places.
//!
//! `cargo bench -p radar-benches --bench pose_graph -- --warm-up-time 1 --measurement-time 3`
//! (the GTSAM comparison table comes from `benches/gtsam_bench.py`).

use std::time::{Duration, Instant};

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use radar_pose_graph::{g2o, EdgeKind, Initialisation, OptimizerConfig, PlaceIndex};

fn batch(c: &mut Criterion) {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        eprintln!("skipping pose-graph file benches: data not found");
        return;
    };
    let mut group = c.benchmark_group("pgo_batch");
    group.sample_size(10);
    for (file, init) in [
        ("CSAIL.g2o", Initialisation::Current),
        ("M3500.g2o", Initialisation::Current),
        ("M3500c.g2o", Initialisation::Chordal),
        ("city10000.g2o", Initialisation::Current),
    ] {
        let graph = g2o::read(root.join(file)).expect("benchmark file");
        let config = OptimizerConfig {
            initialisation: init,
            ..Default::default()
        };
        group.bench_function(format!("{file} {init:?}"), |b| {
            b.iter_batched(
                || graph.clone(),
                |mut g| black_box(g.optimise(&config).expect("optimise")),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

fn incremental(c: &mut Criterion) {
    let Some(root) = radar_io::test_data::posegraph_root() else {
        return;
    };
    let mut graph = g2o::read(root.join("city10000.g2o")).expect("city10000");
    let (last, edge) = graph
        .edges()
        .filter(|(_, e)| e.kind == EdgeKind::LoopClosure)
        .last()
        .map(|(id, e)| (id, e.clone()))
        .expect("a loop closure");
    graph.remove_edge(last).expect("edge");
    let config = OptimizerConfig::default();
    graph.optimise(&config).expect("optimise");
    let mut group = c.benchmark_group("pgo_incremental");
    group.sample_size(10);
    group.bench_function("city10000 add one loop closure + optimise", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let t0 = Instant::now();
                let id = graph
                    .add_edge(
                        edge.from,
                        edge.to,
                        edge.measurement,
                        edge.information,
                        edge.kind,
                    )
                    .expect("edge");
                black_box(graph.optimise(&config).expect("optimise"));
                total += t0.elapsed();
                // Back to the state without the closure (untimed).
                graph.remove_edge(id).expect("edge");
                graph.optimise(&config).expect("optimise");
            }
            total
        })
    });
    group.finish();
}

fn place_index(c: &mut Criterion) {
    let dim = 256;
    let mut state = 1u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
    };
    let mut group = c.benchmark_group("place_index");
    for n in [10_000usize, 100_000] {
        let mut index = PlaceIndex::new(dim);
        for _ in 0..n {
            let v: Vec<f32> = (0..dim).map(|_| next()).collect();
            index.add(&v);
        }
        let q: Vec<f32> = (0..dim).map(|_| next()).collect();
        group.bench_function(format!("query top-5 of {n} x {dim}"), |b| {
            b.iter(|| black_box(index.query(black_box(&q), 100, 5)))
        });
    }
    group.finish();
}

criterion_group!(benches, place_index, incremental, batch);
criterion_main!(benches);
