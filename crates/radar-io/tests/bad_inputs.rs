//! Every bad input named in the issue, each made by the test itself: the error (or reported
//! problem) must name the file and say what is wrong, and nothing may panic.

mod common;

use std::path::Path;

use common::{gt_row, scan_times, synthetic_scan, write_dataset, GT_HEADER};
use radar_io::dataset::{Dataset, Severity, StreamOptions};
use radar_io::{IoError, PolarScan};

fn png_bytes(width: u32, height: u32, color: png::ColorType, depth: png::BitDepth) -> Vec<u8> {
    let samples = match color {
        png::ColorType::Rgb => 3,
        png::ColorType::GrayscaleAlpha => 2,
        _ => 1,
    };
    let bits = match depth {
        png::BitDepth::One => 1,
        png::BitDepth::Two => 2,
        png::BitDepth::Four => 4,
        png::BitDepth::Eight => 8,
        png::BitDepth::Sixteen => 16,
    };
    let row_bytes = (width as usize * samples * bits).div_ceil(8);
    let data = vec![7u8; row_bytes * height as usize];
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&data).unwrap();
    }
    out
}

fn read_err(dir: &Path, name: &str, bytes: &[u8]) -> IoError {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    let err = PolarScan::read_png(&p).unwrap_err();
    assert!(
        err.to_string().contains(name),
        "error does not name the file: {err}"
    );
    err
}

#[test]
fn not_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let err = read_err(dir.path(), "text.png", b"this is not an image\n");
    assert!(matches!(err, IoError::Png { .. }), "{err}");
    let err = read_err(dir.path(), "empty.png", b"");
    assert!(matches!(err, IoError::Png { .. }), "{err}");
}

#[test]
fn truncated_png() {
    let dir = tempfile::tempdir().unwrap();
    let good = synthetic_scan(1_000_000, 40, 30).to_png_bytes().unwrap();
    for cut in [good.len() / 2, good.len() - 13, 40] {
        let err = read_err(dir.path(), "cut.png", &good[..cut]);
        assert!(matches!(err, IoError::Png { .. }), "cut at {cut}: {err}");
    }
}

#[test]
fn wrong_colour_type_or_bit_depth() {
    let dir = tempfile::tempdir().unwrap();
    for (color, depth) in [
        (png::ColorType::Rgb, png::BitDepth::Eight),
        (png::ColorType::Grayscale, png::BitDepth::Sixteen),
        (png::ColorType::Grayscale, png::BitDepth::Four),
        (png::ColorType::GrayscaleAlpha, png::BitDepth::Eight),
    ] {
        let err = read_err(dir.path(), "colour.png", &png_bytes(40, 8, color, depth));
        let msg = err.to_string();
        assert!(
            matches!(err, IoError::BadScan { .. }) && msg.contains("8-bit greyscale"),
            "{color:?} {depth:?}: {msg}"
        );
    }
}

#[test]
fn width_too_small_for_the_metadata() {
    let dir = tempfile::tempdir().unwrap();
    for w in [1, 8, 11] {
        let bytes = png_bytes(w, 4, png::ColorType::Grayscale, png::BitDepth::Eight);
        let err = read_err(dir.path(), "narrow.png", &bytes);
        assert!(
            matches!(err, IoError::BadScan { .. }) && err.to_string().contains("columns"),
            "{err}"
        );
    }
    // 12 columns: one bin, decodable
    let bytes = png_bytes(12, 4, png::ColorType::Grayscale, png::BitDepth::Eight);
    let p = dir.path().join("one_bin.png");
    std::fs::write(&p, bytes).unwrap();
    // the constant 7s give encoder 0x0707 = 1799 (in range) and equal timestamps
    assert_eq!(PolarScan::read_png(&p).unwrap().bins, 1);
}

#[test]
fn encoder_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let mut scan = synthetic_scan(1_000_000, 40, 30);
    scan.encoders[17] = 5600;
    let err = read_err(dir.path(), "enc.png", &scan.to_png_bytes().unwrap());
    let msg = err.to_string();
    assert!(msg.contains("row 17") && msg.contains("5600"), "{msg}");
}

#[test]
fn timestamps_backwards_within_a_scan() {
    let dir = tempfile::tempdir().unwrap();
    let mut scan = synthetic_scan(1_000_000, 40, 30);
    scan.timestamps[30] = scan.timestamps[29] - 5;
    let err = read_err(dir.path(), "back.png", &scan.to_png_bytes().unwrap());
    let msg = err.to_string();
    assert!(msg.contains("row 30") && msg.contains("backwards"), "{msg}");
}

#[test]
fn timestamps_backwards_between_scans() {
    // in the listing: an error naming the line
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 3);
    let t = scan_times(3);
    let listing = format!("{} 1\n{} 1\n{} 1\n", t[0], t[2], t[1]);
    std::fs::write(dir.path().join("radar.timestamps"), listing).unwrap();
    let msg = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        msg.contains("radar.timestamps:3") && msg.contains("backwards"),
        "{msg}"
    );

    // in the data: scan 2 starts before scan 1 ended; that scan fails, the stream goes on
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 4);
    let t = scan_times(4);
    let mut overlapping = synthetic_scan(t[2], 40, 30);
    overlapping.timestamps = (0..40).map(|i| t[2] + i).collect();
    overlapping.timestamps[0] = t[2];
    // make scan 1 end after scan 2 starts
    let mut long = synthetic_scan(t[1], 40, 30);
    long.timestamps = (0..40).map(|i| t[1] + i * 10_000).collect(); // ends at t1 + 390 ms
    long.write_png(dir.path().join(format!("radar/{}.png", t[1])))
        .unwrap();
    let items: Vec<_> = Dataset::open(dir.path())
        .unwrap()
        .stream(StreamOptions::default())
        .collect();
    assert_eq!(items.len(), 4);
    assert!(items[0].1.is_ok() && items[1].1.is_ok() && items[3].1.is_ok());
    let msg = items[2].1.as_ref().unwrap_err().to_string();
    assert!(msg.contains("backwards between scans"), "{msg}");
    assert!(msg.contains(&format!("{}.png", t[2])), "{msg}");
}

#[test]
fn a_sensor_restart_in_the_listing_keeps_the_recording_order() {
    // scans 0-2, then the clock resets to an hour earlier and counts up again (scans 3-5)
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("radar")).unwrap();
    let t = scan_times(3);
    let restarted: Vec<i64> = scan_times(3).iter().map(|t| t - 3_600_000_000).collect();
    let order: Vec<i64> = t.iter().chain(&restarted).copied().collect();
    for &ts in &order {
        synthetic_scan(ts, 40, 30)
            .write_png(dir.path().join(format!("radar/{ts}.png")))
            .unwrap();
    }
    let listing: String = order.iter().map(|t| format!("{t} 1\n")).collect();
    std::fs::write(dir.path().join("radar.timestamps"), &listing).unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let names: Vec<i64> = ds.scans().iter().map(|s| s.radar_timestamp).collect();
    assert_eq!(names, order, "listing order, not time order");
    let warned = ds
        .problems()
        .iter()
        .any(|p| p.severity == Severity::Warning && p.message.contains("sensor restart"));
    assert!(warned, "{:?}", ds.problems());
    // every scan decodes: the first after the restart is not "going backwards"
    let items: Vec<_> = ds.stream(StreamOptions::default()).collect();
    assert!(items.iter().all(|(_, r)| r.is_ok()), "{items:?}");

    // after the restart the clock must not run into the span before it (names would repeat)
    let bad = format!("{listing}{} 1\n", t[0]);
    std::fs::write(dir.path().join("radar.timestamps"), bad).unwrap();
    let msg = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        msg.contains("radar.timestamps:7") && msg.contains("restart"),
        "{msg}"
    );
}

#[test]
fn scan_listed_but_missing_is_reported_and_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let paths = write_dataset(dir.path(), 5);
    std::fs::remove_file(&paths[2]).unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(ds.len(), 4);
    let p = &ds.problems()[0];
    assert_eq!(p.severity, Severity::Warning);
    assert!(p.message.contains("missing") && p.message.contains(&scan_times(5)[2].to_string()));
    assert!(ds.stream(StreamOptions::default()).all(|(_, r)| r.is_ok()));
}

#[test]
fn gt_row_referring_to_a_missing_scan_is_a_warning_not_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 3);
    let t = scan_times(3);
    let ghost = t[1] + 100_000; // between scans 1 and 2, no PNG
    let before = t[0] - 250_000; // before the dataset: normal, the gt covers more
    let mut csv = String::from(GT_HEADER);
    csv += &gt_row(t[0], before, 1.0);
    csv += &gt_row(t[1], t[0], 1.0);
    csv += &gt_row(ghost, t[1], 1.0);
    csv += &gt_row(t[2], ghost, 1.0);
    std::fs::create_dir_all(dir.path().join("gt")).unwrap();
    std::fs::write(dir.path().join("gt/radar_odometry.csv"), csv).unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let warnings: Vec<_> = ds
        .problems()
        .iter()
        .filter(|p| p.severity == Severity::Warning)
        .collect();
    assert_eq!(warnings.len(), 1, "{:?}", ds.problems());
    assert!(
        warnings[0].message.contains(&ghost.to_string()),
        "{}",
        warnings[0]
    );
    // the trajectory bridges the absent scan through the gt chain: 3 m to scan 2
    let traj = ds.gt_trajectory();
    assert_eq!(traj.len(), 3);
    assert!((traj[2].pose.translation.vector.norm() - 3.0).abs() < 0.01);
    assert_eq!(ds.gt_pairs_present().len(), 1);
}

#[test]
fn gt_with_missing_column_non_number_or_nan_is_an_error_naming_file_and_line() {
    let t = scan_times(2);
    let good = gt_row(t[1], t[0], 1.0);
    let cases = [
        (
            GT_HEADER.replace(",pitch", ""),
            good.clone(),
            "missing column `pitch`",
            1,
        ),
        (
            GT_HEADER.to_string(),
            good.replace("1,0.0", "one,0.0"),
            "`x`",
            2,
        ),
        (
            GT_HEADER.to_string(),
            good.replace("1,0.0", "NaN,0.0"),
            "finite",
            2,
        ),
        (
            GT_HEADER.to_string(),
            good.replace(",0.001,", ",,"),
            "`yaw`",
            2,
        ),
    ];
    for (header, row, want, line) in cases {
        let dir = tempfile::tempdir().unwrap();
        write_dataset(dir.path(), 2);
        std::fs::create_dir_all(dir.path().join("gt")).unwrap();
        std::fs::write(dir.path().join("gt/radar_odometry.csv"), header + &row).unwrap();
        let msg = Dataset::open(dir.path()).unwrap_err().to_string();
        assert!(
            msg.contains(&format!("radar_odometry.csv:{line}:")) && msg.contains(want),
            "{want}: {msg}"
        );
    }
}

#[test]
fn empty_folders_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let msg = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(msg.contains("radar/"), "{msg}");
    std::fs::create_dir(dir.path().join("radar")).unwrap();
    let msg = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(msg.contains("no scans"), "{msg}");
    let missing = dir.path().join("nowhere");
    assert!(Dataset::open(&missing).is_err());
}

#[test]
fn invalid_rows_are_kept_and_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let mut scan = synthetic_scan(1_000_000, 40, 30);
    scan.valid_bytes[5] = 0;
    scan.valid_bytes[6] = 1; // "nonzero" is not valid: only 255 is
    let p = dir.path().join("interp.png");
    scan.write_png(&p).unwrap();
    let back = PolarScan::read_png(&p).unwrap();
    assert_eq!(back.rows(), 40);
    assert_eq!(back.interpolated_rows(), 2);
    assert!(!back.is_valid(5) && !back.is_valid(6) && back.is_valid(7));
    assert_eq!(back.row(5), scan.row(5));
}

#[test]
fn file_name_not_matching_row_0_is_an_error_of_that_scan() {
    let dir = tempfile::tempdir().unwrap();
    let paths = write_dataset(dir.path(), 3);
    synthetic_scan(scan_times(3)[1] + 1, 40, 30)
        .write_png(&paths[1])
        .unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let msg = ds.read_scan(1).unwrap_err().to_string();
    assert!(msg.contains("row 0") && msg.contains("file name"), "{msg}");
    assert!(ds.read_scan(2).is_ok());
}

#[test]
fn unlisted_and_invalid_listed_scans_are_warnings_and_other_files_notes() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 3);
    let t = scan_times(3);
    std::fs::write(
        dir.path().join("radar.timestamps"),
        format!("{} 1\n{} 0\n", t[0], t[1]),
    )
    .unwrap();
    std::fs::write(dir.path().join("radar/notes.txt"), "x").unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(ds.len(), 3);
    let text: Vec<String> = ds.problems().iter().map(|p| p.to_string()).collect();
    assert!(
        text.iter()
            .any(|m| m.starts_with("warning") && m.contains("not listed")),
        "{text:?}"
    );
    assert!(
        text.iter()
            .any(|m| m.starts_with("warning") && m.contains("valid = 0")),
        "{text:?}"
    );
    assert!(
        text.iter()
            .any(|m| m.starts_with("note") && m.contains("ignored")),
        "{text:?}"
    );
    std::fs::write(dir.path().join("radar.timestamps"), "123 maybe\n").unwrap();
    let msg = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(msg.contains("radar.timestamps:1"), "{msg}");
}

#[test]
fn header_declaring_more_pixels_than_the_file_holds_is_truncated_without_allocating() {
    let dir = tempfile::tempdir().unwrap();
    // a 3779 x 20000 all-zero scan compresses to ~75 kB; keep only its first 300 bytes
    let full = png_bytes(3779, 20000, png::ColorType::Grayscale, png::BitDepth::Eight);
    let err = read_err(dir.path(), "huge.png", &full[..300]);
    let msg = err.to_string();
    assert!(
        matches!(err, IoError::Png { .. }) && msg.contains("truncated"),
        "{msg}"
    );
    assert!(msg.contains("3779 x 20000"), "{msg}");
}
