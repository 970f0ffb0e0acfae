//! `radar-slam pgo`: optimise a 2D pose graph (g2o format).

/// Arguments of `radar-slam pgo`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam pgo`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam pgo` is not available yet")
}
