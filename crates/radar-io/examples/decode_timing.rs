//! Times the Oxford polar PNG decode through the `png` crate (what [`PolarScan::read_png`]
//! uses) against the `image` crate, on the same files held in memory.
//!
//! `cargo run --release -p radar-io --example decode_timing -- [DATASET] [REPEATS]`
//! (default: the real tiny set in `../shared/data/oxford/tiny`, 5 repeats).

use std::path::{Path, PathBuf};
use std::time::Instant;

use radar_io::{Dataset, PolarScan};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let root = args
        .next()
        .map(PathBuf::from)
        .or_else(radar_io::test_data::oxford_tiny)
        .ok_or("no dataset given and the tiny set is absent")?;
    let repeats: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(5);
    let ds = Dataset::open(&root)?;
    let files: Vec<(PathBuf, Vec<u8>)> = ds
        .scans()
        .iter()
        .map(|s| Ok((s.path.clone(), std::fs::read(&s.path)?)))
        .collect::<std::io::Result<_>>()?;
    let time = |name: &str, decode: &dyn Fn(&[u8], &Path) -> PolarScan| {
        let start = Instant::now();
        let mut check = 0u64;
        for _ in 0..repeats {
            for (path, bytes) in &files {
                check += decode(bytes, path).power[1000] as u64;
            }
        }
        let per = start.elapsed().as_secs_f64() * 1e3 / (repeats * files.len()) as f64;
        println!(
            "{name:>6}: {per:.2} ms per scan ({} scans x {repeats}, check {check})",
            files.len()
        );
    };
    time("png", &|b, p| {
        PolarScan::from_png_bytes(b, p).expect("png decodes")
    });
    time("image", &|b, p| {
        let img = image::load_from_memory_with_format(b, image::ImageFormat::Png)
            .expect("image decodes")
            .into_luma8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        PolarScan::from_pixels(img.as_raw(), w, h, p).expect("valid scan")
    });
    Ok(())
}
