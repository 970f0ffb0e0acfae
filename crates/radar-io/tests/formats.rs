//! Boreas and MulRan layouts: sign and frame conventions on hand-built pose sequences, the
//! round trip through `write_layout`, format detection and bad input.

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use radar_io::formats::{self, DatasetFormat};
use radar_io::gt::write_odometry_csv;
use radar_io::se2::{pose_from_xyyaw, pose_to_xyyaw, RelativePose};
use radar_io::{write_layout, Dataset, IoError, LayoutOptions, PolarScan, StreamOptions};

const ROWS: usize = 400;
const BINS: usize = 64;
const SWEEP_US: i64 = 250_000;

/// A scan of `ROWS` azimuths starting at `t0` (us), power varying with `seed`.
fn scan(t0: i64, seed: usize, range_resolution: f64) -> PolarScan {
    PolarScan {
        timestamps: (0..ROWS as i64)
            .map(|i| t0 + i * SWEEP_US / ROWS as i64)
            .collect(),
        encoders: (0..ROWS).map(|i| (i * 14) as u16).collect(),
        valid_bytes: vec![255; ROWS],
        power: (0..ROWS * BINS)
            .map(|k| ((k * 7 + seed * 13) % 251) as u8)
            .collect(),
        bins: BINS,
        range_resolution,
    }
}

/// Boreas' name of a scan: the time of row `floor(M / 2) - 1`.
fn boreas_name(s: &PolarScan) -> i64 {
    s.timestamps[ROWS / 2 - 1]
}

fn write_boreas_scans(root: &Path, starts: &[i64]) -> Vec<PolarScan> {
    std::fs::create_dir_all(root.join("radar")).unwrap();
    std::fs::create_dir_all(root.join("applanix")).unwrap();
    starts
        .iter()
        .enumerate()
        .map(|(k, &t0)| {
            let s = scan(t0, k, 0.0596);
            s.write_png(root.join(format!("radar/{}.png", boreas_name(&s))))
                .unwrap();
            s
        })
        .collect()
}

const T0: i64 = 1_600_000_000_000_000; // 2020-09-13, before Boreas' radar upgrade

/// A car heading north (ENU), 2 m forward, then 2 m along a right-hand arc turning 0.2 rad.
/// `roll_pi`: the radar's z axis down (roll pi, the Boreas radar frame); otherwise z up with
/// the yaw negated so that the x axis points the same way.
fn boreas_drive(root: &Path, roll_pi: bool) -> Vec<PolarScan> {
    let scans = write_boreas_scans(root, &[T0, T0 + SWEEP_US, T0 + 2 * SWEEP_US]);
    // headings counter-clockwise from East
    let h = [FRAC_PI_2, FRAC_PI_2, FRAC_PI_2 - 0.2];
    let p1 = [350.0, -120.0 + 2.0];
    let p2 = [
        p1[0] + 2.0 * (FRAC_PI_2 - 0.1).cos(),
        p1[1] + 2.0 * (FRAC_PI_2 - 0.1).sin(),
    ];
    let pos = [[350.0, -120.0], p1, p2];
    let mut text = String::from(formats::BOREAS_POSES_HEADER);
    text.push('\n');
    for k in 0..3 {
        let (roll, yaw) = if roll_pi { (PI, h[k]) } else { (0.0, -h[k]) };
        text.push_str(&format!(
            "{},{},{},76.5,0,0,0,{roll},0,{yaw},0,0,0\n",
            boreas_name(&scans[k]),
            pos[k][0],
            pos[k][1]
        ));
    }
    std::fs::write(root.join(formats::BOREAS_POSES_FILE), text).unwrap();
    scans
}

fn assert_xyyaw(r: &RelativePose, want: [f64; 3], tol: f64) {
    let got = pose_to_xyyaw(&r.pose);
    for k in 0..3 {
        assert!((got[k] - want[k]).abs() < tol, "got {got:?}, want {want:?}");
    }
}

#[test]
fn boreas_forward_then_right_turn_gives_positive_x_and_positive_yaw() {
    for roll_pi in [true, false] {
        let dir = tempfile::tempdir().unwrap();
        let scans = boreas_drive(dir.path(), roll_pi);
        let ds = Dataset::open(dir.path()).unwrap();
        assert_eq!(ds.format(), DatasetFormat::Boreas);
        assert_eq!(ds.range_resolution(), 0.0596);
        // keyed by row 0 although the files are named by the middle row
        assert_eq!(ds.scans()[0].radar_timestamp, T0);
        let gt = ds.gt_pairs_present();
        assert_eq!(gt.len(), 2);
        assert_eq!(gt[1].source_radar_timestamp, T0 + 2 * SWEEP_US);
        assert_eq!(gt[1].source_timestamp, boreas_name(&scans[2]));
        assert_xyyaw(&gt[0], [2.0, 0.0, 0.0], 1e-9);
        // the arc ends 2 cos(0.1) ahead and 2 sin(0.1) to the right, turned 0.2 right
        assert_xyyaw(&gt[1], [2.0 * 0.1f64.cos(), 2.0 * 0.1f64.sin(), 0.2], 1e-9);
        let back = ds.read_scan(1).unwrap();
        assert_eq!(back.range_resolution, 0.0596);
        assert_eq!(back.power, scans[1].power);
        assert_eq!(back.timestamps, scans[1].timestamps);
    }
}

#[test]
fn boreas_resolution_follows_the_upgrade_date() {
    let f = DatasetFormat::Boreas;
    assert_eq!(f.range_resolution(T0), 0.0596);
    assert_eq!(f.range_resolution(1_640_000_000_000_000), 0.04381);
}

/// MulRan `global_pose.csv` row of a base_link pose (x, y, heading ccw, y-left world).
fn mulran_row(t_ns: i64, x: f64, y: f64, h: f64) -> String {
    let (s, c) = h.sin_cos();
    format!("{t_ns},{c},{},0,{x},{s},{c},0,{y},0,0,1,12.5\n", -s)
}

fn write_mulran_scans(root: &Path, names_ns: &[i64], rows: usize) {
    let dir = root.join(formats::MULRAN_RADAR_DIR);
    std::fs::create_dir_all(&dir).unwrap();
    for (k, n) in names_ns.iter().enumerate() {
        let img = image::GrayImage::from_fn(BINS as u32, rows as u32, |x, y| {
            image::Luma([((x as usize * 3 + y as usize + k) % 256) as u8])
        });
        img.save(dir.join(format!("{n}.png"))).unwrap();
    }
}

#[test]
fn mulran_forward_then_right_turn_gives_positive_x_and_positive_yaw() {
    let dir = tempfile::tempdir().unwrap();
    let names: Vec<i64> = (0..3).map(|k| (T0 + k * SWEEP_US) * 1000).collect();
    write_mulran_scans(dir.path(), &names, ROWS);
    // base_link heading west (pi), 3 m forward, then turning 0.3 rad right (clockwise)
    let mids: Vec<i64> = names
        .iter()
        .map(|&n| formats::mulran_mid_timestamp(n, ROWS, SWEEP_US) * 1000)
        .collect();
    let base = [(10.0, 5.0, PI), (7.0, 5.0, PI), (4.0, 5.5, PI - 0.3)];
    // pose rows around the scans (before, at the mids, after) so interpolation is exercised
    let mut text = mulran_row(mids[0] - 1000, 10.1, 5.0, PI);
    text.push_str(&mulran_row(mids[0], base[0].0, base[0].1, base[0].2));
    text.push_str(&mulran_row(mids[1], base[1].0, base[1].1, base[1].2));
    // between scan 1 and 2 halfway, and scan 2 given by interpolation of two rows
    let half = (mids[2] - 2_000_000, mids[2] + 2_000_000);
    text.push_str(&mulran_row(half.0, 4.0, 5.5, PI - 0.3));
    text.push_str(&mulran_row(half.1, 4.0, 5.5, PI - 0.3));
    std::fs::write(dir.path().join(formats::MULRAN_POSES_FILE), text).unwrap();

    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(ds.format(), DatasetFormat::Mulran);
    assert_eq!(ds.range_resolution(), 0.0596);
    assert_eq!(ds.scans()[0].radar_timestamp, T0);
    let gt = ds.gt_pairs_present();
    assert_eq!(gt.len(), 2);
    // expected: radar = base * extrinsic, relative in the y-left frame, then (x, -y, -yaw)
    let e = formats::MULRAN_BASE_TO_RADAR;
    let ext = pose_from_xyyaw(e[0], e[1], e[2]);
    let radar = |b: (f64, f64, f64)| pose_from_xyyaw(b.0, b.1, b.2) * ext;
    for (k, r) in gt.iter().enumerate() {
        let [x, y, yaw] = pose_to_xyyaw(&(radar(base[k]).inverse() * radar(base[k + 1])));
        assert_xyyaw(r, [x, -y, -yaw], 1e-9);
    }
    let [x0, _, yaw0] = pose_to_xyyaw(&gt[0].pose);
    assert!(
        x0 > 2.99 && yaw0.abs() < 1e-12,
        "{:?}",
        pose_to_xyyaw(&gt[0].pose)
    );
    let [x1, _, yaw1] = pose_to_xyyaw(&gt[1].pose);
    assert!(x1 > 2.9 && (yaw1 - 0.3).abs() < 1e-12, "right turn: {yaw1}");

    let s = ds.read_scan(2).unwrap();
    assert_eq!((s.rows(), s.bins), (ROWS, BINS));
    assert_eq!(s.first_timestamp(), T0 + 2 * SWEEP_US);
    assert_eq!(s.timestamps[1] - s.timestamps[0], SWEEP_US / ROWS as i64);
    assert_eq!(s.encoders[100], 1400);
    // pixel (x = 2, y = 3) of image k = 2: (x * 3 + y + k) % 256
    assert_eq!(s.row(3)[2], 11);
}

/// A curvy Oxford-layout drive with gt: scans every 250 ms, a right and a left turn.
fn oxford_drive(
    root: &Path,
    n: usize,
    range_resolution: f64,
) -> (Vec<PolarScan>, Vec<RelativePose>) {
    std::fs::create_dir_all(root.join("radar")).unwrap();
    std::fs::create_dir_all(root.join("gt")).unwrap();
    let scans: Vec<PolarScan> = (0..n)
        .map(|k| {
            let s = scan(T0 + k as i64 * SWEEP_US, k, range_resolution);
            s.write_png(root.join(format!("radar/{}.png", s.first_timestamp())))
                .unwrap();
            s
        })
        .collect();
    let gt: Vec<RelativePose> = (1..n)
        .map(|k| {
            let yaw = 0.08 * ((k as f64) * 0.7).sin();
            RelativePose {
                source_timestamp: scans[k].mid_timestamp(),
                destination_timestamp: scans[k - 1].mid_timestamp(),
                source_radar_timestamp: scans[k].first_timestamp(),
                destination_radar_timestamp: scans[k - 1].first_timestamp(),
                pose: pose_from_xyyaw(2.0 + 0.1 * k as f64, 0.05 * yaw, yaw),
                covariance: None,
            }
        })
        .collect();
    write_odometry_csv(root.join("gt/radar_odometry.csv"), &gt, false).unwrap();
    let ts: Vec<i64> = scans.iter().map(|s| s.first_timestamp()).collect();
    radar_io::dataset::write_radar_timestamps(&root.join("radar.timestamps"), &ts).unwrap();
    (scans, gt)
}

fn assert_same_chain(got: &[RelativePose], want: &[RelativePose]) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.source_radar_timestamp, w.source_radar_timestamp);
        assert_eq!(g.destination_radar_timestamp, w.destination_radar_timestamp);
        let (a, b) = (pose_to_xyyaw(&g.pose), pose_to_xyyaw(&w.pose));
        assert!(
            (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
            "{a:?} {b:?}"
        );
        assert!((a[2] - b[2]).abs() < 1e-9, "{a:?} {b:?}");
    }
}

#[test]
fn write_layout_round_trips_the_gt_and_the_scans() {
    let src = tempfile::tempdir().unwrap();
    let (scans, gt) = oxford_drive(src.path(), 12, 0.0596);
    let options = LayoutOptions {
        east_m: 6.3e5,
        north_m: 4.8e6,
        heading_rad: 2.5,
        source_range_resolution_m: Some(0.0596),
    };
    for format in [DatasetFormat::Boreas, DatasetFormat::Mulran] {
        let dst = tempfile::tempdir().unwrap();
        let summary = write_layout(src.path(), dst.path(), format, &options).unwrap();
        assert_eq!((summary.scans, summary.poses), (12, 12));
        assert!(!summary.resampled);
        let ds = Dataset::open(dst.path()).unwrap();
        assert_eq!(ds.format(), format);
        assert!(ds.problems().is_empty(), "{:?}", ds.problems());
        assert_same_chain(&ds.gt_pairs_present(), &gt);
        for (i, s) in ds.stream(StreamOptions::default()) {
            let s = s.unwrap();
            assert_eq!(s.power, scans[i].power, "{format} scan {i}");
            assert_eq!(s.first_timestamp(), scans[i].first_timestamp());
            if format == DatasetFormat::Boreas {
                assert_eq!(s, scans[i], "Boreas keeps the whole scan");
            }
        }
    }
}

#[test]
fn write_layout_resamples_other_bin_sizes_keeping_metres() {
    let src = tempfile::tempdir().unwrap();
    let (mut scans, _) = oxford_drive(src.path(), 3, 0.0432);
    // a bright return 2.0 m away in every azimuth of scan 0
    let k = (2.0f64 / 0.0432 - 0.5).round() as usize;
    for i in 0..ROWS {
        for j in 0..BINS {
            scans[0].power[i * BINS + j] = if j == k { 250 } else { 0 };
        }
    }
    scans[0]
        .write_png(src.path().join(format!("radar/{}.png", T0)))
        .unwrap();
    let dst = tempfile::tempdir().unwrap();
    let summary = write_layout(
        src.path(),
        dst.path(),
        DatasetFormat::Boreas,
        &LayoutOptions::default(),
    )
    .unwrap();
    assert!(summary.resampled);
    let s = Dataset::open(dst.path()).unwrap().read_scan(0).unwrap();
    assert_eq!(s.bins, (BINS as f64 * 0.0432 / 0.0596).floor() as usize);
    let peak = (0..s.bins).max_by_key(|&j| s.row(7)[j]).unwrap();
    assert!(
        (s.bin_range(peak) - 2.0).abs() < 0.0596,
        "{}",
        s.bin_range(peak)
    );
}

#[test]
fn missing_pose_files_are_errors_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    write_boreas_scans(dir.path(), &[T0]);
    let err = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("applanix/radar_poses.csv") && err.contains("missing"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    write_mulran_scans(dir.path(), &[T0 * 1000], ROWS);
    let err = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("global_pose.csv") && err.contains("mulran"),
        "{err}"
    );
}

#[test]
fn bad_mulran_images_names_and_pose_rows_are_reported_with_the_file() {
    let dir = tempfile::tempdir().unwrap();
    write_mulran_scans(dir.path(), &[T0 * 1000], 300);
    let radar = dir.path().join(formats::MULRAN_RADAR_DIR);
    std::fs::write(radar.join("scan_one.png"), b"x").unwrap();
    std::fs::write(
        dir.path().join(formats::MULRAN_POSES_FILE),
        mulran_row(T0 * 1000, 0.0, 0.0, 0.0),
    )
    .unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let note = ds
        .problems()
        .iter()
        .find(|p| p.path.ends_with("scan_one.png"));
    assert!(note.is_some(), "{:?}", ds.problems());
    let err = ds.read_scan(0).unwrap_err();
    assert!(matches!(err, IoError::BadScan { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains(&format!("{}.png", T0 * 1000)) && msg.contains("400"),
        "{msg}"
    );

    let mut rows = mulran_row(T0 * 1000, 0.0, 0.0, 0.0);
    rows.push_str("123,1,0,0\n");
    std::fs::write(dir.path().join(formats::MULRAN_POSES_FILE), rows).unwrap();
    let err = Dataset::open(dir.path()).unwrap_err();
    assert!(
        matches!(&err, IoError::Parse { line: 2, path, .. } if path.ends_with("global_pose.csv")),
        "{err}"
    );
}

#[test]
fn boreas_name_outside_the_scan_and_bad_pose_rows_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let scans = boreas_drive(dir.path(), true);
    // rename scan 1 to a time after its last row
    let bad = dir.path().join("radar/1600000000999999.png");
    std::fs::rename(
        dir.path()
            .join(format!("radar/{}.png", boreas_name(&scans[1]))),
        &bad,
    )
    .unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let msg = ds.read_scan(1).unwrap_err().to_string();
    assert!(
        msg.contains("1600000000999999.png") && msg.contains("middle"),
        "{msg}"
    );
    assert!(
        ds.problems().iter().any(|p| p.message.contains("no pose")),
        "{:?}",
        ds.problems()
    );

    let poses = dir.path().join(formats::BOREAS_POSES_FILE);
    let mut text = std::fs::read_to_string(&poses).unwrap();
    text.push_str("1600000001000000,1,2,3,0,0,0,pi,0,0,0,0,0\n");
    std::fs::write(&poses, text).unwrap();
    let msg = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        msg.contains("radar_poses.csv:5") && msg.contains("`pi`"),
        "{msg}"
    );
}

#[test]
fn format_detection_and_names() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(DatasetFormat::detect(dir.path()), DatasetFormat::Oxford);
    for f in DatasetFormat::ALL {
        assert_eq!(f.name().parse::<DatasetFormat>().unwrap(), f);
    }
    assert!("kitti".parse::<DatasetFormat>().is_err());
    // an Oxford folder opened as Oxford keeps the SDK's bin size
    let (_, gt) = oxford_drive(dir.path(), 3, 0.0432);
    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(ds.format(), DatasetFormat::Oxford);
    assert_eq!(ds.range_resolution(), 0.0432);
    assert_same_chain(&ds.gt_pairs_present(), &gt);
}
