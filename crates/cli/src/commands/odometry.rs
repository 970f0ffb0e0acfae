//! `radar-slam odometry`: radar odometry over a dataset, written as a gt-format CSV with covariances.

/// Arguments of `radar-slam odometry`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam odometry`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam odometry` is not available yet")
}
