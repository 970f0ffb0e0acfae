//! The tiny Oxford dataset: listing, gt lookup, trajectory, streaming, and bit-exact
//! agreement with the SDK's `load_radar` (golden/rows/*.csv, golden/scans_summary.csv).

use radar_io::dataset::{Dataset, Severity, StreamOptions};
use radar_io::se2::{path_length, pose_to_xyyaw};
use radar_io::test_data::oxford_tiny;
use radar_io::PolarScan;

#[test]
fn tiny_dataset_lists_11_scans_with_10_gt_pairs() {
    let Some(tiny) = oxford_tiny() else { return };
    let ds = Dataset::open(&tiny).unwrap();
    assert_eq!(ds.len(), 11);
    assert!(ds
        .scans()
        .windows(2)
        .all(|w| w[0].radar_timestamp < w[1].radar_timestamp));
    assert_eq!(ds.scans()[0].radar_timestamp, 1547131046353776);
    assert_eq!(ds.ground_truth().unwrap().len(), 2249);
    let pairs = ds.gt_pairs_present();
    assert_eq!(pairs.len(), 10);
    let covered: f64 = pairs.iter().map(|r| r.pose.translation.vector.norm()).sum();
    assert!((covered - 19.41).abs() < 0.005, "{covered}");
    let row = ds.gt_for_source(1547131046606586).unwrap();
    assert_eq!(row.destination_radar_timestamp, 1547131046353776);
    assert!((pose_to_xyyaw(&row.pose)[0] - 2.40255).abs() < 1e-12);
    assert!(ds.gt_for_source(1547131046353776).is_some()); // the gt covers the scan before
    assert_eq!(ds.index_of(1547131046606586), Some(1));

    let traj = ds.gt_trajectory();
    assert_eq!(traj.len(), 11);
    assert_eq!(traj[0].radar_timestamp, 1547131046353776);
    assert_eq!(traj[0].timestamp, 1547131046480034);
    assert_eq!(traj[0].pose, radar_io::Pose2::identity());
    let poses: Vec<_> = traj.iter().map(|s| s.pose).collect();
    assert!((path_length(&poses) - 19.41).abs() < 0.005);
    let [x, y, _] = pose_to_xyyaw(&poses[10]);
    assert!((x - 19.39).abs() < 0.005 && (y + 0.71).abs() < 0.005);

    // the gt covers far more than the 11 scans: a note, not a warning; 12 rows touch them
    // (10 pairs, the row into the first scan and the row out of the last)
    let problems = ds.problems();
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert_eq!(problems[0].severity, Severity::Note);
    assert!(
        problems[0].message.contains("2237 of 2249"),
        "{}",
        problems[0]
    );
}

#[test]
fn stream_yields_every_scan_in_order_like_read_scan() {
    let Some(tiny) = oxford_tiny() else { return };
    let ds = Dataset::open(&tiny).unwrap();
    for opts in [
        StreamOptions::default(),
        StreamOptions {
            threads: 3,
            lookahead: 0,
            start: 2,
            end: Some(9),
        },
    ] {
        let got: Vec<_> = ds.stream(opts).collect();
        let want: Vec<usize> = (opts.start..opts.end.unwrap_or(11)).collect();
        assert_eq!(got.iter().map(|(i, _)| *i).collect::<Vec<_>>(), want);
        for (i, scan) in got {
            let scan = scan.unwrap();
            assert_eq!(scan.first_timestamp(), ds.scans()[i].radar_timestamp);
            assert_eq!(scan, ds.read_scan(i).unwrap());
        }
    }
    // dropping a stream early stops its workers
    let mut s = ds.stream(StreamOptions::default());
    assert!(s.next().unwrap().1.is_ok());
    drop(s);
    assert!(ds.read_scan(11).is_err());
}

#[test]
fn all_11_scans_agree_bit_exactly_with_the_sdk() {
    let Some(tiny) = oxford_tiny() else { return };
    let summary = std::fs::read_to_string(tiny.join("golden/scans_summary.csv")).unwrap();
    let mut checked = 0;
    for line in summary.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let name = f[0];
        let scan = PolarScan::read_png(tiny.join("radar").join(name)).unwrap();
        let n: usize = f[1].parse().unwrap();
        assert_eq!(scan.rows(), n);
        assert_eq!(scan.bins, f[2].parse::<usize>().unwrap());
        assert_eq!(
            scan.rows() - scan.interpolated_rows(),
            f[3].parse::<usize>().unwrap()
        );
        assert_eq!(scan.first_timestamp(), f[4].parse::<i64>().unwrap());
        assert_eq!(scan.last_timestamp(), f[5].parse::<i64>().unwrap());
        assert_eq!(scan.mid_timestamp(), f[6].parse::<i64>().unwrap());
        let raw: u64 = scan.power.iter().map(|&p| p as u64).sum();
        assert_eq!(raw, f[10].parse::<u64>().unwrap());
        assert_eq!(
            *scan.power.iter().max().unwrap(),
            f[11].parse::<u8>().unwrap()
        );
        // SDK fft_data = float32(power) / 255 in float32, summed in f64 (exact at these sizes)
        let sdk_sum: f64 = scan.power.iter().map(|&p| (p as f32 / 255.0) as f64).sum();
        assert_eq!(sdk_sum, f[12].parse::<f64>().unwrap(), "{name}");

        let stem = name.trim_end_matches(".png");
        let rows = std::fs::read_to_string(tiny.join(format!("golden/rows/{stem}.csv"))).unwrap();
        let az = scan.azimuths();
        let mut count = 0;
        for (i, r) in rows.lines().skip(1).enumerate() {
            let c: Vec<&str> = r.split(',').collect();
            assert_eq!(c[0].parse::<usize>().unwrap(), i);
            assert_eq!(scan.timestamps[i], c[1].parse::<i64>().unwrap());
            assert_eq!(scan.encoders[i], c[2].parse::<u16>().unwrap());
            assert_eq!(az[i], c[3].parse::<f64>().unwrap(), "{name} row {i} f64");
            assert_eq!(
                az[i] as f32 as f64,
                c[4].parse::<f64>().unwrap(),
                "{name} row {i} f32"
            );
            assert_eq!(scan.is_valid(i), c[5] == "1");
            assert_eq!(scan.valid_bytes[i], c[6].parse::<u8>().unwrap());
            count += 1;
        }
        assert_eq!(count, n);
        checked += 1;
    }
    assert_eq!(checked, 11);
}

#[test]
fn real_scans_round_trip_losslessly() {
    let Some(tiny) = oxford_tiny() else { return };
    let path = tiny.join("radar/1547131046353776.png");
    let scan = PolarScan::read_png(&path).unwrap();
    let bytes = scan.to_png_bytes().unwrap();
    let back = PolarScan::from_png_bytes(&bytes, &path).unwrap();
    assert_eq!(back, scan);
}

mod common;

#[test]
fn stream_decodes_only_a_bounded_number_of_scans_ahead() {
    let dir = tempfile::tempdir().unwrap();
    let paths = common::write_dataset(dir.path(), 60);
    let ds = Dataset::open(dir.path()).unwrap();
    let opts = StreamOptions {
        threads: 2,
        lookahead: 2,
        ..StreamOptions::default()
    };
    let mut stream = ds.stream(opts);
    assert!(stream.next().unwrap().1.is_ok());
    std::thread::sleep(std::time::Duration::from_millis(500)); // let the workers run ahead
    for p in &paths {
        std::fs::remove_file(p).unwrap();
    }
    // whatever was decoded before the files vanished is bounded by threads * (lookahead + 1)
    let rest: Vec<_> = stream.collect();
    assert_eq!(rest.len(), 59);
    let decoded_ahead = rest.iter().take_while(|(_, r)| r.is_ok()).count();
    assert!((1..=6).contains(&decoded_ahead), "{decoded_ahead}");
    // per-scan errors do not stop the stream, and they name the file
    let err = rest.last().unwrap().1.as_ref().unwrap_err().to_string();
    assert!(err.contains(".png"), "{err}");
}
