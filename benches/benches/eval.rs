//! Benchmarks of the evaluation engineer's pieces on real data: Fourier-Mellin registration
//! of two tiny Oxford scans (0.25 m / 501 px and 0.4 m / 251 px), motion-compensated polar ->
//! Cartesian conversion (0.4 m / 251 px, the dense matcher's grid, 10 m/s and 0.5 rad/s), and
//! the whole radar-eval report on the full_seq_1 ground truth (8865 poses, 9 km).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use radar_eval::{evaluate, match_to_ground_truth, EvalOptions};
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::se2::{pose_from_xyyaw, pose_to_xyyaw};
use radar_io::test_data::oxford_root;
use radar_io::{PolarScan, RelativePose};
use radar_odom::fourier_mellin::{FourierMellin, FourierMellinConfig};
use radar_odom::motion::{MotionCompensatedGrid, MotionCompensationConfig, Velocity};

const EARLIER: &str = "tiny/radar/1547131046353776.png";
const LATER: &str = "tiny/radar/1547131046606586.png";

fn fourier_mellin(c: &mut Criterion) {
    let Some(root) = oxford_root() else { return };
    let a_scan = PolarScan::read_png(root.join(EARLIER)).unwrap();
    let b_scan = PolarScan::read_png(root.join(LATER)).unwrap();
    let mut g = c.benchmark_group("fourier_mellin");
    g.throughput(Throughput::Elements(1));
    g.sample_size(10);
    for (res, width) in [(0.25, 501), (0.4, 251)] {
        let config = CartesianConfig {
            resolution_m: res,
            width_px: width,
            interpolate_crossover: true,
            slant_height_m: 0.0,
        };
        let grid = CartesianGrid::for_scan(config, &a_scan).unwrap();
        let (a, b) = (grid.convert(&a_scan), grid.convert(&b_scan));
        let fm = FourierMellin::new(FourierMellinConfig::default(), width).unwrap();
        g.bench_function(format!("register_{width}px"), |bench| {
            bench.iter(|| fm.register(&a, &b, res).unwrap())
        });
    }
    g.finish();
}

fn motion_compensation(c: &mut Criterion) {
    let Some(root) = oxford_root() else { return };
    let scan = PolarScan::read_png(root.join(LATER)).unwrap();
    let config = CartesianConfig {
        resolution_m: 0.4,
        width_px: 251,
        interpolate_crossover: true,
        slant_height_m: 0.0,
    };
    let grid = MotionCompensatedGrid::new(config, MotionCompensationConfig::default()).unwrap();
    let velocity = Velocity {
        vx: 10.0,
        vy: 0.0,
        yaw_rate: 0.5,
    };
    let mut g = c.benchmark_group("motion_compensation");
    g.throughput(Throughput::Elements(1));
    g.bench_function("convert_251px_moving", |b| {
        b.iter(|| grid.convert(&scan, &velocity).unwrap())
    });
    let plain = CartesianGrid::for_scan(config, &scan).unwrap();
    g.bench_function("sdk_grid_251px_static", |b| b.iter(|| plain.convert(&scan)));
    g.finish();
}

fn evaluation(c: &mut Criterion) {
    let Some(root) = oxford_root() else { return };
    let gt =
        radar_io::gt::read_odometry_csv(root.join("full_seq_1/gt/radar_odometry.csv")).unwrap();
    let est: Vec<RelativePose> = gt
        .iter()
        .map(|r| {
            let [x, y, yaw] = pose_to_xyyaw(&r.pose);
            RelativePose {
                pose: pose_from_xyyaw(1.01 * x, y, yaw + 1e-4),
                ..*r
            }
        })
        .collect();
    let mut g = c.benchmark_group("eval");
    g.sample_size(10);
    g.bench_function("full_seq_1_report", |b| {
        b.iter(|| {
            let m = match_to_ground_truth(&gt, &est);
            evaluate(&m.sequences, &EvalOptions::default()).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, fourier_mellin, motion_compensation, evaluation);
criterion_main!(benches);
