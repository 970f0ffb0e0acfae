//! `radar-slam cart`: convert one polar scan to a Cartesian image (16-bit PNG or f32 .npy).

/// Arguments of `radar-slam cart`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam cart`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam cart` is not available yet")
}
