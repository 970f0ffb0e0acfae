//! `radar-slam demo`: simulate a short urban drive, run SLAM on it, evaluate and show the outputs.

/// Arguments of `radar-slam demo`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam demo`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam demo` is not available yet")
}
