//! The built `radar-slam` binary: `info` and `cart` on the real tiny set and on bad input.

use std::path::Path;
use std::process::{Command, Output};

use radar_io::raster::{read_npy_f32_2d, read_png16};
use radar_io::test_data::oxford_tiny;

fn radar_slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(args)
        .output()
        .expect("the radar-slam binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A failure: non-zero exit and exactly one line on stderr, no panic.
fn assert_one_line_error(out: &Output, want: &str) {
    let err = text(&out.stderr);
    assert!(!out.status.success(), "expected failure, stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.starts_with("error:") && err.contains(want), "{err}");
}

#[test]
fn info_on_tiny_reports_scans_geometry_and_gt_coverage() {
    let Some(tiny) = oxford_tiny() else { return };
    let out = radar_slam(&["info", tiny.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    for want in [
        "scans:              11 (11 readable)",
        "rows x bins:        400 x 3768",
        "interpolated rows:  0",
        "gt rows in file:    2249",
        "gt path covered:    19.4 m by 10 pairs",
    ] {
        assert!(s.contains(want), "missing `{want}` in:\n{s}");
    }
}

#[test]
fn info_json_is_exactly_one_object() {
    let Some(tiny) = oxford_tiny() else { return };
    let out = radar_slam(&["info", tiny.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert_eq!(s.trim_end().lines().count(), 1, "{s}");
    let v: serde_json::Value = serde_json::from_str(&s).unwrap();
    assert_eq!(v["scans"], 11);
    assert_eq!(v["rows"], 400);
    assert_eq!(v["bins"], 3768);
    assert_eq!(v["interpolated_rows"], 0);
    assert_eq!(v["gt_rows"], 2249);
    assert_eq!(v["gt_pairs_present"], 10);
    let len = v["gt_path_length_m"].as_f64().unwrap();
    assert!((len - 19.41).abs() < 0.005, "{len}");
    assert_eq!(v["first_timestamp_us"], 1547131046353776i64);
    assert_eq!(v["format"], "oxford");
    assert_eq!(v["format_source"], "detected");
    assert_eq!(v["range_resolution_m"], 0.0432);
}

#[test]
fn info_names_the_format_and_reports_a_missing_pose_file() {
    let Some(tiny) = oxford_tiny() else { return };
    let t = tiny.to_str().unwrap();
    let out = radar_slam(&["info", t]);
    let s = text(&out.stdout);
    assert!(
        s.contains("format:             oxford (detected; 0.0432 m bins"),
        "{s}"
    );
    // the tiny set read as Boreas: its scans are there but not its pose file
    assert_one_line_error(
        &radar_slam(&["info", t, "--format", "boreas"]),
        "applanix/radar_poses.csv",
    );
    let out = radar_slam(&["info", t, "--format", "kitti"]);
    assert!(!out.status.success() && text(&out.stderr).contains("unknown dataset format `kitti`"));
    // a folder with MulRan's scan folder but no global_pose.csv
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("sensor_data/radar/polar")).unwrap();
    assert_one_line_error(
        &radar_slam(&["info", dir.path().to_str().unwrap()]),
        "global_pose.csv",
    );
}

#[test]
fn info_fails_cleanly_on_a_missing_or_empty_folder() {
    let dir = tempfile::tempdir().unwrap();
    assert_one_line_error(
        &radar_slam(&["info", dir.path().to_str().unwrap()]),
        "radar/",
    );
    let gone = dir.path().join("gone");
    assert_one_line_error(
        &radar_slam(&["info", gone.to_str().unwrap(), "--json"]),
        "not a folder",
    );
}

#[test]
fn info_lists_an_unreadable_scan_and_still_succeeds() {
    let Some(tiny) = oxford_tiny() else { return };
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("radar")).unwrap();
    let names = ["1547131046353776", "1547131046606586"];
    for n in names {
        let src = tiny.join(format!("radar/{n}.png"));
        std::fs::copy(src, dir.path().join(format!("radar/{n}.png"))).unwrap();
    }
    std::fs::write(dir.path().join("radar/1547131046700000.png"), b"junk").unwrap();
    let out = radar_slam(&["info", dir.path().to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["scans"], 3);
    assert_eq!(v["readable_scans"], 2);
    let problems = v["problems"].as_array().unwrap();
    assert!(problems.iter().any(|p| p["severity"] == "error"
        && p["message"].as_str().unwrap().contains("junk")
        || p["message"]
            .as_str()
            .unwrap()
            .contains("1547131046700000.png")));
}

#[test]
fn cart_matches_the_golden_images() {
    let Some(tiny) = oxford_tiny() else { return };
    let dir = tempfile::tempdir().unwrap();
    let scan = tiny.join("radar/1547131046353776.png");
    let golden = tiny.join("golden/cart_opencv5");
    for (res, extra, name) in [
        ("0.25", None, "1547131046353776_cart_res0.25_w501"),
        ("0.5", None, "1547131046353776_cart_res0.5_w501"),
        (
            "0.25",
            Some("--no-crossover"),
            "1547131046353776_cart_res0.25_w501_nocrossover",
        ),
    ] {
        for ext in ["npy", "png"] {
            let out_path = dir.path().join(format!("{name}.{ext}"));
            let mut args = vec![
                "cart",
                scan.to_str().unwrap(),
                "-o",
                out_path.to_str().unwrap(),
                "--resolution",
                res,
                "--width",
                "501",
            ];
            args.extend(extra);
            let out = radar_slam(&args);
            assert!(out.status.success(), "{}", text(&out.stderr));
            assert!(out.stdout.is_empty());
            let want = golden.join(format!("{name}.{ext}"));
            if ext == "npy" {
                let (a, b) = (
                    read_npy_f32_2d(&out_path).unwrap(),
                    read_npy_f32_2d(&want).unwrap(),
                );
                assert_eq!(a.dim(), (501, 501));
                let worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f32::max);
                assert!(worst <= 1e-5, "{name}: {worst}");
            } else {
                let (a, b) = (read_png16(&out_path).unwrap(), read_png16(&want).unwrap());
                assert_eq!(a.dim(), (501, 501));
                let worst = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
                assert!(worst <= 1, "{name}: 16-bit values differ by {worst}");
            }
        }
    }
}

#[test]
fn cart_fails_cleanly_on_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    let out_png = dir.path().join("o.png");
    let (j, o) = (junk.to_str().unwrap(), out_png.to_str().unwrap());
    assert_one_line_error(&radar_slam(&["cart", j, "-o", o]), "not a valid PNG");
    assert!(!Path::new(o).exists());
    let Some(tiny) = oxford_tiny() else { return };
    let scan = tiny.join("radar/1547131046353776.png");
    let s = scan.to_str().unwrap();
    assert_one_line_error(&radar_slam(&["cart", s, "-o", "x.jpg"]), ".png");
    assert_one_line_error(&radar_slam(&["cart", s, "-o", o, "--width", "0"]), "width");
    assert_one_line_error(
        &radar_slam(&["cart", s, "-o", o, "--resolution=-1"]),
        "resolution",
    );
    let missing_dir = dir.path().join("no/such/dir/o.npy");
    assert_one_line_error(
        &radar_slam(&["cart", s, "-o", missing_dir.to_str().unwrap()]),
        "o.npy",
    );
}
