//! `radar-slam run`: run the full SLAM pipeline on a dataset and write every output.

/// Arguments of `radar-slam run`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam run`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam run` is not available yet")
}
