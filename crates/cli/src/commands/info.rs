//! `radar-slam info`: summarise a dataset folder: scans, time span, geometry, gt coverage, problems.

/// Arguments of `radar-slam info`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam info`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam info` is not available yet")
}
