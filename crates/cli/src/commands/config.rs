//! `radar-slam config`: print or check the pipeline configuration.

/// Arguments of `radar-slam config`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam config`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam config` is not available yet")
}
