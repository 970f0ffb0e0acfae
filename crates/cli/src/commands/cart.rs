//! `radar-slam cart`: convert one polar scan to a Cartesian image (16-bit PNG or f32 .npy).
//!
//! The conversion follows the official SDK (`radar_polar_to_cartesian`; see
//! `radar_io::cartesian`). A `.png` output holds `round(power * 65535)` as 16-bit grey, a
//! `.npy` output the float32 image itself (power / 255 in [0, 1]).

use std::path::PathBuf;

use anyhow::Context as _;
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::raster::{write_npy_f32, write_png16};
use radar_io::PolarScan;

/// Arguments of `radar-slam cart`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The polar scan (Oxford radar PNG).
    pub scan: PathBuf,
    /// Output image: `.png` (16-bit grey) or `.npy` (float32).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Metres per Cartesian pixel.
    #[arg(long, default_value_t = 0.25)]
    pub resolution: f64,
    /// Image width and height, pixels (odd puts the radar on the centre pixel).
    #[arg(long, default_value_t = 501)]
    pub width: usize,
    /// Do not interpolate across the wrap-around between the last and first azimuths.
    #[arg(long)]
    pub no_crossover: bool,
    /// Metres per range bin of the polar scan (the SDK's 0.0432 by default).
    #[arg(long, default_value_t = radar_io::DEFAULT_RANGE_RESOLUTION_M)]
    pub range_resolution: f64,
}

/// The two output formats.
enum Format {
    Png16,
    Npy,
}

/// Runs `radar-slam cart`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ext = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let format = match ext.as_deref() {
        Some("png") => Format::Png16,
        Some("npy") => Format::Npy,
        _ => anyhow::bail!(
            "output {} must end in .png (16-bit) or .npy (float32)",
            args.output.display()
        ),
    };
    let mut scan = PolarScan::read_png(&args.scan)?;
    anyhow::ensure!(
        args.range_resolution.is_finite() && args.range_resolution > 0.0,
        "--range-resolution {} is not a positive number of metres",
        args.range_resolution
    );
    scan.range_resolution = args.range_resolution;
    let config = CartesianConfig {
        resolution_m: args.resolution,
        width_px: args.width,
        interpolate_crossover: !args.no_crossover,
        slant_height_m: 0.0,
    };
    let grid = CartesianGrid::for_scan(config, &scan)
        .with_context(|| format!("cannot make a Cartesian grid for {}", args.scan.display()))?;
    let image = grid.convert(&scan);
    match format {
        Format::Png16 => write_png16(&args.output, &image)?,
        Format::Npy => write_npy_f32(&args.output, &image)?,
    }
    Ok(())
}
