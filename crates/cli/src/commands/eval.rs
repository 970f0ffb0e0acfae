//! `radar-slam eval`: evaluate poses against ground truth: KITTI drift, ATE, per-frame errors.

/// Arguments of `radar-slam eval`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam eval`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam eval` is not available yet")
}
