//! Fuzz the Oxford polar PNG decoder: any bytes must give a scan or a typed error, never a
//! panic; a decoded scan must re-encode losslessly and convert to a small Cartesian image.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::PolarScan;

fuzz_target!(|data: &[u8]| {
    let source = Path::new("fuzz.png");
    let Ok(scan) = PolarScan::from_png_bytes(data, source) else {
        return;
    };
    let bytes = scan.to_png_bytes().expect("a valid scan encodes");
    let back = PolarScan::from_png_bytes(&bytes, source).expect("its encoding decodes");
    assert_eq!(back, scan);
    let _ = (scan.azimuths(), scan.mid_timestamp(), scan.interpolated_rows());
    let config = CartesianConfig {
        resolution_m: 0.5,
        width_px: 33,
        interpolate_crossover: data.len() % 2 == 0,
    };
    if let Ok(grid) = CartesianGrid::for_scan(config, &scan) {
        assert!(grid.fits(&scan));
        let image = grid.convert(&scan);
        assert!(image.iter().all(|v| v.is_finite() && *v >= 0.0 && *v <= 1.0));
    }
});
