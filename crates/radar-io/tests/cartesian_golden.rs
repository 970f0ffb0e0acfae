//! Polar -> Cartesian against the official SDK's golden outputs (OpenCV 5, exact bilinear).

use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::raster::{read_npy_f32, read_npy_f32_2d};
use radar_io::test_data::oxford_tiny;
use radar_io::PolarScan;

const SCANS: [&str; 2] = ["1547131046353776", "1547131046606586"];

fn config(res: f64, crossover: bool) -> CartesianConfig {
    CartesianConfig {
        resolution_m: res,
        width_px: 501,
        interpolate_crossover: crossover,
        slant_height_m: 0.0,
    }
}

#[test]
fn sample_map_matches_the_sdk_float32_grid() {
    let Some(tiny) = oxford_tiny() else { return };
    let scan = PolarScan::read_png(tiny.join(format!("radar/{}.png", SCANS[0]))).unwrap();
    for res in ["0.25", "0.5"] {
        let golden =
            read_npy_f32(tiny.join(format!("golden/sample_map_res{res}_w501_crossover.npy")))
                .unwrap();
        assert_eq!(golden.shape(), &[501, 501, 2]);
        let grid = CartesianGrid::for_scan(config(res.parse().unwrap(), true), &scan).unwrap();
        let mut worst = (0.0f32, 0.0f32);
        let mut differ = 0;
        for i in 0..501 {
            for j in 0..501 {
                let (u, v) = grid.sample_uv(i, j);
                let (gu, gv) = (golden[[i, j, 0]], golden[[i, j, 1]]);
                if u != gu || v != gv {
                    differ += 1;
                }
                worst.0 = worst.0.max((u - gu).abs());
                worst.1 = worst.1.max((v - gv).abs());
            }
        }
        // float32 as the SDK; u is bit-identical, v within 2 ulp (NumPy's SIMD arctan2)
        assert_eq!(worst.0, 0.0, "res {res}: u differs by {}", worst.0);
        assert!(worst.1 <= 6.2e-5, "res {res}: v differs by {}", worst.1);
        println!("res {res}: {differ} of 251001 samples differ from the SDK map, worst {worst:?}");
    }
}

#[test]
fn cartesian_images_match_opencv5_golden_to_1e5_at_every_pixel() {
    let Some(tiny) = oxford_tiny() else { return };
    let mut cases = vec![];
    for ts in SCANS {
        for res in ["0.25", "0.5"] {
            cases.push((ts, res, true, format!("{ts}_cart_res{res}_w501.npy")));
        }
    }
    cases.push((
        SCANS[0],
        "0.25",
        false,
        format!("{}_cart_res0.25_w501_nocrossover.npy", SCANS[0]),
    ));
    for (ts, res, crossover, file) in cases {
        let scan = PolarScan::read_png(tiny.join(format!("radar/{ts}.png"))).unwrap();
        let golden = read_npy_f32_2d(tiny.join("golden/cart_opencv5").join(&file)).unwrap();
        let grid = CartesianGrid::for_scan(config(res.parse().unwrap(), crossover), &scan).unwrap();
        assert!(grid.fits(&scan));
        let cart = grid.convert(&scan);
        assert_eq!(cart.dim(), golden.dim());
        let mut worst = 0.0f32;
        for (a, b) in cart.iter().zip(golden.iter()) {
            worst = worst.max((a - b).abs());
        }
        assert!(worst <= 1e-5, "{file}: max difference {worst}");
        let zeros = |a: &ndarray::Array2<f32>| a.iter().filter(|&&v| v == 0.0).count();
        // a 1-ulp angle difference can turn an exact zero into a tiny value or back
        let (zc, zg) = (zeros(&cart), zeros(&golden));
        assert!(
            zc.abs_diff(zg) <= 100,
            "{file}: {zc} zero pixels, golden {zg}"
        );
        println!(
            "{file}: max |diff| {worst:e}, centre {} (golden {}), zeros {zc} (golden {zg})",
            cart[(250, 250)],
            golden[(250, 250)]
        );
    }
}

#[test]
fn the_grid_is_reused_across_scans_with_the_same_layout() {
    let Some(tiny) = oxford_tiny() else { return };
    let a = PolarScan::read_png(tiny.join(format!("radar/{}.png", SCANS[0]))).unwrap();
    let b = PolarScan::read_png(tiny.join(format!("radar/{}.png", SCANS[1]))).unwrap();
    let grid = CartesianGrid::for_scan(config(0.25, true), &a).unwrap();
    assert!(grid.fits(&b));
    let fresh = CartesianGrid::for_scan(config(0.25, true), &b).unwrap();
    assert_eq!(grid.convert(&b), fresh.convert(&b));
    let mut other = b.clone();
    other.encoders[1] += 1;
    assert!(!grid.fits(&other));
}
