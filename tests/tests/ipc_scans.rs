//! Scan input over shared memory (issue 8): a dataset folder replayed through a scan service
//! arrives scan for scan identical to reading the folder, at 10x real time with nothing
//! dropped, and a slow consumer slows the replay down instead of losing scans; a live-like
//! source (`Overflow::DropOldest`) keeps time instead and the consumer counts what it lost.

use std::path::Path;
use std::time::Duration;

use radar_io::{Dataset, PolarScan};
use radar_ipc::replay::{replay_dataset, ReplayOptions, ReplayReport};
use radar_ipc::{
    Overflow, ScanPublisher, ScanStream, ScanStreamConfig, ScanSubscriber, StreamEnd, SCAN_BUFFER,
};

fn unique_service(test: &str) -> String {
    radar_ipc::unique_service_name(&format!("radar_slam/test/scans/{test}"))
}

/// Writes `n` synthetic 4 Hz scans (400 rows x 600 bins) in the Oxford layout.
fn synthetic_dataset(dir: &Path, n: usize) -> Dataset {
    std::fs::create_dir_all(dir.join("radar")).unwrap();
    let mut stamps = Vec::new();
    for k in 0..n {
        let t0 = 1_547_131_046_000_000 + 250_000 * k as i64;
        let rows = 400;
        let bins = 600;
        let scan = PolarScan {
            timestamps: (0..rows).map(|i| t0 + 625 * i as i64).collect(),
            encoders: (0..rows).map(|i| (i * 14) as u16).collect(),
            valid_bytes: vec![255; rows],
            power: (0..rows * bins)
                .map(|i| ((i * 31 + k * 7919) % 251) as u8)
                .collect(),
            bins,
            range_resolution: 0.0432,
        };
        scan.write_png(dir.join(format!("radar/{t0}.png"))).unwrap();
        stamps.push(t0);
    }
    radar_io::dataset::write_radar_timestamps(&dir.join("radar.timestamps"), &stamps).unwrap();
    Dataset::open(dir).unwrap()
}

/// Replays `dataset` at `speed` while this thread receives; the consumer spends `work` per
/// scan. Returns the report and what arrived.
fn replay_and_receive(
    dataset: &Dataset,
    speed: f64,
    work: Duration,
) -> (ReplayReport, Vec<(u64, PolarScan)>) {
    let service = unique_service("replay");
    let mut publisher = ScanPublisher::new(&service, Overflow::Block).unwrap();
    let subscriber = ScanSubscriber::new(&service).unwrap();
    std::thread::scope(|s| {
        let replay = s.spawn(|| {
            let options = ReplayOptions {
                speed,
                ..ReplayOptions::default()
            };
            replay_dataset(dataset, &mut publisher, &options).unwrap()
        });
        let mut received = Vec::new();
        while received.len() < dataset.len() {
            let next = subscriber.recv_timeout(Duration::from_secs(20)).unwrap();
            received.push(next.expect("a scan within 20 s"));
            std::thread::sleep(work);
        }
        (replay.join().unwrap(), received)
    })
}

fn assert_same_as_folder(dataset: &Dataset, received: &[(u64, PolarScan)]) {
    assert_eq!(received.len(), dataset.len());
    for (i, (sequence, scan)) in received.iter().enumerate() {
        assert_eq!(*sequence, i as u64, "scan {i} dropped or reordered");
        assert!(
            scan == &dataset.read_scan(i).unwrap(),
            "scan {i} differs from the folder"
        );
    }
}

#[test]
fn replay_at_10x_real_time_delivers_every_scan_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = synthetic_dataset(dir.path(), 12);
    let (report, received) = replay_and_receive(&dataset, 10.0, Duration::ZERO);
    assert_same_as_folder(&dataset, &received);
    // Paced to absolute due times: only the last scan's delay counts against the speed, so a
    // momentary stall on a loaded machine does not fail this (it shows up in `late`).
    assert!(report.speed() > 8.0 && report.speed() < 10.5, "{report:?}");
    eprintln!("{report:?}");
}

#[test]
fn a_slow_consumer_slows_the_replay_instead_of_losing_scans() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = synthetic_dataset(dir.path(), 12);
    let work = Duration::from_millis(40);
    let (report, received) = replay_and_receive(&dataset, f64::INFINITY, work);
    assert_same_as_folder(&dataset, &received);
    // 12 scans at 40 ms each, minus the consumer's buffer that fills at once.
    assert!(
        report.wall_s > 0.2,
        "replay did not wait for the consumer: {report:?}"
    );
    assert_eq!(report.late, 0, "nothing is late at the consumer's pace");
}

#[test]
fn real_oxford_scans_replay_unchanged() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let dataset = Dataset::open(tiny).unwrap();
    let (report, received) = replay_and_receive(&dataset, 10.0, Duration::ZERO);
    assert_same_as_folder(&dataset, &received);
    eprintln!(
        "oxford tiny: {} scans in {:.3} s = {:.1}x real time, {} late",
        report.scans,
        report.wall_s,
        report.speed(),
        report.late
    );
}

#[test]
fn a_live_source_keeps_time_and_a_slow_consumer_counts_the_scans_it_lost() {
    let dir = tempfile::tempdir().unwrap();
    let n = 16;
    let dataset = synthetic_dataset(dir.path(), n);
    let service = unique_service("live");
    let mut publisher = ScanPublisher::new(&service, Overflow::DropOldest).unwrap();
    let config = ScanStreamConfig {
        connect_timeout: Some(Duration::from_secs(10)),
        idle_timeout: Some(Duration::from_secs(20)),
        ..ScanStreamConfig::default()
    };
    let mut stream = ScanStream::new(&service, config).unwrap();
    stream.connect_now().unwrap();
    // 40x real time: a scan every 6.25 ms; the consumer needs 30 ms per scan.
    let (report, received) = std::thread::scope(|s| {
        let replay = s.spawn(|| {
            let options = ReplayOptions {
                speed: 40.0,
                ..ReplayOptions::default()
            };
            replay_dataset(&dataset, &mut publisher, &options).unwrap()
        });
        let mut received = Vec::new();
        for r in stream.by_ref() {
            received.push(r.unwrap());
            std::thread::sleep(Duration::from_millis(30));
        }
        (replay.join().unwrap(), received)
    });
    assert_eq!(
        stream.end(),
        Some(StreamEnd::EndOfStream {
            published: n as u64
        })
    );
    assert_eq!(stream.received() as usize, received.len());
    assert_eq!(stream.received() + stream.dropped(), n as u64);
    // The consumer alone would take n x 30 ms = 480 ms; it fell behind by far more than its
    // buffer, so scans were lost (at least n - the scans it read during the replay - buffer).
    assert!(stream.dropped() > 0, "{report:?}");
    assert!(received.len() >= SCAN_BUFFER);
    // The replay kept (about) its own pace instead of waiting for the consumer.
    assert!(report.wall_s < 0.4, "the live source waited: {report:?}");
    // What did arrive is in order and intact.
    for pair in received.windows(2) {
        assert!(pair[0].sequence < pair[1].sequence);
    }
    for r in &received {
        assert!(r.scan == dataset.read_scan(r.sequence as usize).unwrap());
    }
    eprintln!(
        "{report:?}: {} received, {} dropped",
        stream.received(),
        stream.dropped()
    );
}
