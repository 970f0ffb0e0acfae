//! Live input (issue 8, item 3): scans split into the radar's azimuth packets and assembled
//! again by `radar_io::ScanAssembler` are the folder's scans byte for byte, and the SLAM
//! pipeline fed with them gives exactly the poses it gives on the folder. Lost packets become
//! rows filled as the driver (and radar-sim) fills them; bad packets are rejected with typed
//! errors while the stream carries on.

use std::path::Path;

use radar_io::assembler::FILLED_VALID_BYTE;
use radar_io::{
    packets, pose_to_xyyaw, AssemblerConfig, AssemblyError, AzimuthPacket, Dataset, PolarScan,
    ScanAssembler,
};
use radar_slam::{Slam, SlamConfig};

fn read_all(dataset: &Dataset) -> Vec<PolarScan> {
    (0..dataset.len())
        .map(|i| dataset.read_scan(i).unwrap())
        .collect()
}

/// Pushes `stream`, then flushes; returns the scans and every error in order.
fn assemble<'a>(
    config: AssemblerConfig,
    stream: impl IntoIterator<Item = AzimuthPacket<'a>>,
) -> (Vec<PolarScan>, Vec<AssemblyError>) {
    let mut assembler = ScanAssembler::new(config).unwrap();
    let (mut scans, mut errors) = (Vec::new(), Vec::new());
    for packet in stream {
        match assembler.push(packet) {
            Ok(scan) => scans.extend(scan),
            Err(e) => errors.push(e),
        }
    }
    match assembler.flush() {
        Ok(scan) => scans.extend(scan),
        Err(e) => errors.push(e),
    }
    (scans, errors)
}

/// Per scan: (radar timestamp, optimised pose, dead-reckoned pose), then the final trajectory.
type Poses = (Vec<(i64, [f64; 3], [f64; 3])>, Vec<(i64, [f64; 3])>);

fn slam_poses(scans: Vec<PolarScan>) -> Poses {
    let mut slam = Slam::new(SlamConfig::default()).unwrap();
    let updates = scans
        .into_iter()
        .map(|scan| {
            let u = slam.process(scan).unwrap();
            (
                u.radar_timestamp,
                pose_to_xyyaw(&u.pose),
                pose_to_xyyaw(&u.odometry_pose),
            )
        })
        .collect();
    let result = slam.finish().unwrap();
    let trajectory = result
        .trajectory
        .iter()
        .map(|p| (p.radar_timestamp, pose_to_xyyaw(&p.pose)))
        .collect();
    (updates, trajectory)
}

fn assert_round_trip_and_same_poses(scans: &[PolarScan]) {
    let stream: Vec<AzimuthPacket<'_>> = scans.iter().flat_map(packets).collect();
    let (assembled, errors) = assemble(AssemblerConfig::matching(&scans[0]), stream);
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(assembled.len(), scans.len());
    for (a, b) in assembled.iter().zip(scans) {
        assert_eq!(a.to_pixels(), b.to_pixels(), "scan {}", b.first_timestamp());
        assert_eq!(a.range_resolution, b.range_resolution);
    }
    let live = slam_poses(assembled);
    let folder = slam_poses(scans.to_vec());
    assert_eq!(live.0.len(), scans.len());
    assert_eq!(live, folder, "poses differ bit for bit");
    let moved = folder.0.last().unwrap().2;
    eprintln!(
        "{} scans through packets: same poses; last odometry pose x {:.2} m y {:.2} m",
        scans.len(),
        moved[0],
        moved[1]
    );
}

#[test]
fn oxford_scans_through_packets_are_byte_identical_and_give_the_same_poses() {
    let Some(tiny) = radar_io::test_data::oxford_tiny() else {
        return;
    };
    let scans = read_all(&Dataset::open(tiny).unwrap());
    // the CTS350-X defaults describe the real sensor
    assert_eq!(
        AssemblerConfig::matching(&scans[0]).bins,
        AssemblerConfig::default().bins
    );
    assert_eq!(
        AssemblerConfig::matching(&scans[0]).azimuths_per_rotation,
        AssemblerConfig::default().azimuths_per_rotation
    );
    assert_round_trip_and_same_poses(&scans);
}

/// A short simulated drive (radar-sim) with `dropped` rows marked and filled by the simulator.
fn simulated(dir: &Path, dropped: f64) -> Vec<PolarScan> {
    let mut config = radar_sim::SimConfig::quick(2.5, 3, 2.0);
    config.sensor.bins = 1200;
    config.artefacts.dropped_row_probability = dropped;
    radar_sim::simulate(&config, dir).unwrap();
    read_all(&Dataset::open(dir).unwrap())
}

#[test]
fn simulated_scans_through_packets_give_the_same_poses() {
    let dir = tempfile::tempdir().unwrap();
    let scans = simulated(dir.path(), 0.001);
    assert!(scans.len() >= 8, "{} scans", scans.len());
    assert_round_trip_and_same_poses(&scans);
}

#[test]
fn lost_packets_are_filled_as_the_simulator_fills_its_dropped_rows() {
    let dir = tempfile::tempdir().unwrap();
    let scans = simulated(dir.path(), 0.01);
    // the simulator marked some rows as dropped and interpolated them; a live sensor would
    // not have sent those azimuths at all
    let stream: Vec<AzimuthPacket<'_>> = scans
        .iter()
        .flat_map(packets)
        .filter(|p| p.is_valid())
        .collect();
    let (assembled, errors) = assemble(AssemblerConfig::matching(&scans[0]), stream);
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(assembled.len(), scans.len());
    let mut compared = 0;
    for (got, want) in assembled.iter().zip(&scans) {
        got.validate(Path::new("assembled")).unwrap();
        assert_eq!(got.interpolated_rows(), want.interpolated_rows());
        let n = want.rows();
        for i in 0..n {
            if want.is_valid(i) {
                assert_eq!(got.row(i), want.row(i));
                assert_eq!(got.timestamps[i], want.timestamps[i]);
                continue;
            }
            assert_eq!(
                got.valid_bytes[i], FILLED_VALID_BYTE,
                "marked as interpolated"
            );
            assert_eq!(
                got.encoders[i],
                want.encoders[i],
                "scan {} row {i}",
                want.first_timestamp()
            );
            let (before, after) = ((i + n - 1) % n, (i + 1) % n);
            // the filled time lies between the neighbours' (or extrapolates at the ends)
            if i > 0 && i + 1 < n {
                assert!(
                    want.timestamps[before] <= got.timestamps[i]
                        && got.timestamps[i] <= want.timestamps[after]
                );
            }
            if want.is_valid(before) && want.is_valid(after) {
                assert_eq!(
                    got.row(i),
                    want.row(i),
                    "an isolated lost row, as the simulator fills it"
                );
                compared += 1;
            }
        }
    }
    assert!(
        compared >= 5,
        "only {compared} isolated dropped rows compared"
    );
    eprintln!("{compared} lost rows filled exactly as the simulator fills them");
}

#[test]
fn bad_packets_are_rejected_with_what_is_wrong_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scans = simulated(dir.path(), 0.0);
    let good: Vec<AzimuthPacket<'_>> = scans.iter().flat_map(packets).collect();
    let n = scans[0].rows();
    let short = vec![0u8; scans[0].bins - 1];
    let at = |i: usize| good[i];
    // (insert before packet index, packet, what the error must say)
    let garbage: Vec<(usize, AzimuthPacket<'_>, &str)> = vec![
        (
            n + 10,
            AzimuthPacket {
                power: &short,
                ..at(n + 10)
            },
            "1199 range bins, expected 1200",
        ),
        (
            n + 20,
            AzimuthPacket {
                encoder: 5600,
                ..at(n + 20)
            },
            "encoder 5600 out of range 0..5600",
        ),
        (
            2 * n + 5,
            AzimuthPacket {
                timestamp: at(2 * n + 4).timestamp - 10_000,
                ..at(2 * n + 5)
            },
            "goes backwards in time",
        ),
        (2 * n + 6, at(2 * n + 5), "repeats encoder"),
        // just after a wrap: a replay of the previous rotation's last azimuth
        (3 * n + 1, at(3 * n - 1), "goes backwards in time"),
    ];
    let mut stream = good.clone();
    for (i, packet, _) in garbage.iter().rev() {
        stream.insert(*i, *packet);
    }
    let (assembled, errors) = assemble(AssemblerConfig::matching(&scans[0]), stream);
    assert_eq!(assembled, scans, "bad packets change nothing");
    assert_eq!(errors.len(), garbage.len(), "{errors:?}");
    for (error, (_, _, what)) in errors.iter().zip(&garbage) {
        assert!(error.rejected_packet(), "{error}");
        assert!(error.to_string().contains(what), "{error} lacks {what:?}");
    }
}
