//! radar-io benchmarks on the real tiny Oxford scans: PNG decode, polar -> Cartesian
//! (0.25 m / 501 px and 0.4 m / 251 px, sample map reused), and a whole-folder stream.
//! Targets (issue 2): decode <= 4 ms, Cartesian <= 2 ms per scan in release on 2 cores.
//! Compare with `benches/sdk_timing.py` (the official SDK approach in Python + OpenCV).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::test_data::oxford_tiny;
use radar_io::PolarScan;

const SCAN: &str = "radar/1547131046353776.png";

fn decode(c: &mut Criterion) {
    let Some(tiny) = oxford_tiny() else { return };
    let path = tiny.join(SCAN);
    let bytes = std::fs::read(&path).unwrap();
    let mut g = c.benchmark_group("decode");
    g.throughput(Throughput::Elements(1));
    g.bench_function("from_png_bytes", |b| {
        b.iter(|| PolarScan::from_png_bytes(&bytes, &path).unwrap())
    });
    g.bench_function("read_png", |b| {
        b.iter(|| PolarScan::read_png(&path).unwrap())
    });
    // the floor: the png crate alone inflating and unfiltering into a reused buffer
    let mut buf = vec![0u8; 3779 * 400];
    g.bench_function("png_crate_only", |b| {
        b.iter(|| {
            let mut reader = png::Decoder::new(std::io::Cursor::new(&bytes))
                .read_info()
                .unwrap();
            reader.next_frame(&mut buf).unwrap();
        })
    });
    g.finish();
}

fn cartesian(c: &mut Criterion) {
    let Some(tiny) = oxford_tiny() else { return };
    let scan = PolarScan::read_png(tiny.join(SCAN)).unwrap();
    let mut g = c.benchmark_group("cartesian");
    g.throughput(Throughput::Elements(1));
    for (res, width) in [(0.25, 501), (0.4, 251)] {
        let config = CartesianConfig {
            resolution_m: res,
            width_px: width,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        };
        let grid = CartesianGrid::for_scan(config, &scan).unwrap();
        let mut out = ndarray::Array2::zeros((width, width));
        g.bench_function(format!("convert_{res}m_{width}px"), |b| {
            b.iter(|| grid.convert_into(&scan.power, &mut out))
        });
        g.bench_function(format!("build_map_{res}m_{width}px"), |b| {
            b.iter(|| CartesianGrid::for_scan(config, &scan).unwrap())
        });
    }
    g.finish();
}

fn stream_folder(c: &mut Criterion) {
    let Some(tiny) = oxford_tiny() else { return };
    let ds = Dataset::open(&tiny).unwrap();
    let mut g = c.benchmark_group("dataset");
    g.throughput(Throughput::Elements(ds.len() as u64));
    g.sample_size(10);
    g.bench_function("stream_tiny_11_scans", |b| {
        b.iter(|| {
            let n = ds
                .stream(StreamOptions::default())
                .filter(|(_, r)| r.is_ok())
                .count();
            assert_eq!(n, 11);
        })
    });
    g.finish();
}

criterion_group!(benches, decode, cartesian, stream_folder);
criterion_main!(benches);
