//! `radar-slam calibrate`: tune the softmax temperature so covariances are calibrated against gt.

/// Arguments of `radar-slam calibrate`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam calibrate`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam calibrate` is not available yet")
}
