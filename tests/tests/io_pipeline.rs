//! radar-io end to end on the tiny Oxford set: stream every scan, convert each with one
//! reused Cartesian grid, write the gt pairs as an odometry CSV with covariances through the
//! incremental writer, read it back and compose the trajectory.

use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::dataset::{Dataset, StreamOptions};
use radar_io::gt::{read_odometry_csv, OdometryCsvWriter};
use radar_io::se2::{compose, path_length, pose_to_xyyaw};
use radar_tests::oxford_tiny;

#[test]
fn stream_convert_write_read_compose() {
    let Some(tiny) = oxford_tiny() else { return };
    let ds = Dataset::open(&tiny).unwrap();
    let config = CartesianConfig {
        resolution_m: 0.4,
        width_px: 251,
        interpolate_crossover: true,
        slant_height_m: 0.0,
    };
    let mut grid: Option<CartesianGrid> = None;
    let mut image = ndarray::Array2::zeros((1, 1));
    let mut means = vec![];
    for (i, scan) in ds.stream(StreamOptions::default()) {
        let scan = scan.unwrap();
        if !grid.as_ref().is_some_and(|g| g.fits(&scan)) {
            assert_eq!(i, 0, "all tiny scans share one azimuth layout");
            grid = Some(CartesianGrid::for_scan(config, &scan).unwrap());
        }
        grid.as_ref().unwrap().convert_into(&scan.power, &mut image);
        means.push(image.mean().unwrap());
    }
    assert_eq!(means.len(), 11);
    assert!(means.iter().all(|&m| m > 0.01 && m < 0.2), "{means:?}");

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("odometry.csv");
    let mut writer = OdometryCsvWriter::create(&out, true).unwrap();
    let mut pairs = ds.gt_pairs_present();
    for (k, p) in pairs.iter_mut().enumerate() {
        p.covariance = Some(nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
            1e-4 * (k + 1) as f64,
            2e-4,
            1e-6,
        )));
        writer.write(p).unwrap();
    }
    writer.finish().unwrap();
    let back = read_odometry_csv(&out).unwrap();
    assert_eq!(back.len(), 10);
    assert_eq!(back[3].covariance.unwrap()[(0, 0)], 4e-4);
    let poses = compose(&back);
    assert!((path_length(&poses) - 19.41).abs() < 0.005);
    let [x, y, yaw] = pose_to_xyyaw(&poses[10]);
    let want = pose_to_xyyaw(&ds.gt_trajectory()[10].pose);
    assert!(
        (x - want[0]).abs() < 1e-9 && (y - want[1]).abs() < 1e-9 && (yaw - want[2]).abs() < 1e-9
    );
}
