//! radar-keypoints benchmarks: classical keypoint odometry per frame (Cartesian conversion,
//! detector, descriptor, matching, robust SVD), the front end alone, and the place
//! embedding. Uses the real tiny Oxford scans when present, else a simulated drive.
use criterion::{criterion_group, criterion_main, Criterion};
use radar_io::{PolarScan, Pose2};
use radar_keypoints::{
    place_embedding, register, KeypointOdometry, KeypointOdometryConfig, RegistrationConfig,
    RingSectorConfig,
};

fn scans() -> Vec<PolarScan> {
    if let Some(tiny) = radar_io::test_data::oxford_tiny() {
        let mut paths: Vec<_> = std::fs::read_dir(tiny.join("radar"))
            .expect("tiny radar folder")
            .map(|e| e.expect("entry").path())
            .collect();
        paths.sort();
        return paths
            .iter()
            .map(|p| PolarScan::read_png(p).expect("scan"))
            .collect();
    }
    let sim = radar_sim::Simulator::new(radar_sim::SimConfig::quick(3.0, 1, 2.0)).expect("sim");
    sim.iter().map(|s| s.scan).collect()
}

fn keypoint_odometry(c: &mut Criterion) {
    let scans = scans();
    let mut odo = KeypointOdometry::new(KeypointOdometryConfig::default()).expect("odometry");
    // Ping-pong through the scans so consecutive frames always overlap.
    let order: Vec<usize> = (0..scans.len()).chain((1..scans.len() - 1).rev()).collect();
    let mut k = 0;
    c.bench_function("keypoints/odometry_frame_classical", |b| {
        b.iter(|| {
            let r = odo
                .process(&scans[order[k % order.len()]])
                .expect("process");
            k += 1;
            r
        })
    });
    let mut front = KeypointOdometry::new(KeypointOdometryConfig::default()).expect("odometry");
    let frame0 = front.frame(&scans[0]).expect("frame");
    c.bench_function("keypoints/front_end_classical", |b| {
        b.iter(|| front.frame(&scans[0]).expect("frame"))
    });
    let a = front.frame(&scans[1]).expect("frame");
    let reg = RegistrationConfig::default();
    c.bench_function("keypoints/registration_classical", |b| {
        b.iter(|| register(&a, &frame0, &Pose2::identity(), &reg).expect("register"))
    });
    let cfg = RingSectorConfig::default();
    c.bench_function("keypoints/place_embedding_ring_sector", |b| {
        b.iter(|| place_embedding(&scans[0], &cfg).expect("embedding"))
    });
}

criterion_group!(benches, keypoint_odometry);
criterion_main!(benches);
